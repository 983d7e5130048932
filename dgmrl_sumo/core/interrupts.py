"""Ctrl-C reaches the command's own process only; that process stops its workers in order.

A terminal's Ctrl-C sends SIGINT to the whole foreground process group, worker processes included.
A worker interrupted that way dies mid-task (a traceback each) or is killed by its parent before it
cleans up, and Python's resource_tracker then warns of "leaked semaphore objects". Workers started
under `sigint_blocked` never see SIGINT: the parent gets it alone and shuts them down.
"""
from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def sigint_blocked() -> Iterator[None]:
    """Block SIGINT in this thread for the block. Processes started meanwhile inherit the block
    (through fork and exec, and a forkserver started here passes it on to its own children); a
    SIGINT that arrives meanwhile is delivered to this process on leaving the block, not lost."""
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def block_sigint() -> None:
    """Block SIGINT in this process for good (a worker: its parent decides when it stops)."""
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
