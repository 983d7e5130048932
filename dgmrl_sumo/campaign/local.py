"""The local backend: each run in a fresh worker process on this machine, `parallel` at a time.

A process per run (spawned, so nothing of the parent's torch or SUMO state is shared) keeps a
crash, a kill or a memory blow-up to the run it hit: it is reported and the other runs go on.
A run that did not finish is not retried here; the next `campaign run` resumes it from last.pt.
Stopping the campaign (Ctrl-C, SIGTERM, even SIGKILL) stops its workers too: none trains on
unwatched, writing into run folders that a later `campaign run` would then share with it. A Ctrl-C
reaches the campaign process alone (its workers start with SIGINT blocked); it stops each worker with
SIGTERM, which the worker turns into an orderly exit (its env workers, pools and semaphores closed)
that records the run as interrupted, to resume from its last.pt.
"""
from __future__ import annotations

import ctypes
import multiprocessing as mp
import os
import signal
import sys
from collections.abc import Callable
from multiprocessing.connection import wait

from dgmrl_sumo.campaign.spec import RunSpec
from dgmrl_sumo.campaign.worker import one_line, read_state, run_one, write_state
from dgmrl_sumo.core.interrupts import sigint_blocked

PR_SET_PDEATHSIG = 1  # linux/prctl.h
STOP_WAIT_S = 60  # a stopped worker's orderly exit (a running evaluation episode ends first), then SIGKILL


def _stop_with_parent(parent_pid: int) -> None:
    """Have the kernel send this process SIGTERM when the campaign process dies, however it dies
    (Linux; elsewhere only a Ctrl-C or SIGTERM of the campaign stops its workers)."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):
        return
    if os.getppid() != parent_pid:  # it died before prctl took effect
        sys.exit(1)


class Stopped(BaseException):
    """The campaign stopped this worker (SIGTERM): not a failure of the run."""


def _stop(signum, frame):
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # one orderly exit; the parent SIGKILLs one that hangs
    raise Stopped


def _child(spec: RunSpec, torch_threads: int, parent_pid: int) -> None:
    signal.signal(signal.SIGTERM, _stop)
    try:
        _stop_with_parent(parent_pid)
        run_one(spec, torch_threads)
    except Stopped:
        if read_state(spec.run_dir).get("pid") == os.getpid():  # run_one recorded a failure on its way out
            write_state(spec.run_dir, state="interrupted", error=None)
        sys.exit(1)
    except Exception as exc:  # noqa: BLE001 - recorded in campaign_run.json, the parent reports it
        print(f"campaign: {spec.name}: {one_line(exc)}", file=sys.stderr)
        sys.exit(1)


def exit_reason(spec: RunSpec, exitcode: int | None, pid: int | None) -> str | None:
    """None for a run that finished, else why it did not (recorded in its campaign_run.json)."""
    if exitcode == 0:
        return None
    state = read_state(spec.run_dir)
    if exitcode is not None and exitcode < 0:
        error = f"worker process killed by {signal.Signals(-exitcode).name}"
    elif state.get("pid") == pid and state.get("state") == "failed":
        return state.get("error") or "failed"
    else:  # it died before run_one could say why (its traceback is on stderr)
        error = f"worker process exited with code {exitcode}"
    write_state(spec.run_dir, state="failed", error=error)
    return error


def run_local(jobs: list[tuple[RunSpec, int]], parallel: int,
              report: Callable[[RunSpec, str | None], None]) -> None:
    """Run (spec, torch_threads) jobs, `parallel` processes at a time; report(spec, error) as each ends."""
    ctx = mp.get_context("spawn")
    pending = list(jobs)
    active: dict = {}
    previous = signal.signal(signal.SIGTERM, _interrupted)  # so that `finally` stops the workers
    try:
        while pending or active:
            while pending and len(active) < parallel:
                spec, threads = pending.pop(0)
                proc = ctx.Process(target=_child, args=(spec, threads, os.getpid()), name=f"campaign {spec.name}")
                with sigint_blocked():  # a Ctrl-C meanwhile comes once the worker is known to `finally`
                    proc.start()
                    active[proc.sentinel] = (proc, spec)
            for sentinel in wait(list(active)):
                proc, spec = active.pop(sentinel)
                proc.join()
                report(spec, exit_reason(spec, proc.exitcode, proc.pid))
    finally:
        signal.signal(signal.SIGTERM, previous)
        for proc, _ in active.values():  # interrupted: stop the runs still going (they resume later)
            proc.terminate()
        for proc, _ in active.values():
            proc.join(STOP_WAIT_S)
            if proc.exitcode is None:
                proc.kill()
                proc.join()


def _interrupted(signum, frame):
    raise KeyboardInterrupt  # the CLI prints "interrupted" and exits with 130
