"""A run folder's lock: held for the life of a training (`train`, a campaign run), so that no two
processes write into one folder.

The lock is an flock on <run folder>/.run.lock; the kernel drops it when its process ends, kill -9
included, so a killed training never blocks the next `--resume`. The holder writes its pid, host
and command into the file, which a refused process names in its one-line error. `is_held` only
looks (a shared lock tried and dropped at once), so `campaign status` changes nothing.
"""
from __future__ import annotations

import fcntl
import json
import os
import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import display

LOCK_FILE = ".run.lock"
# a reader (is_held) holds a shared lock for an instant; a taker waits this long before it gives up
TAKE_TRIES = 10
TAKE_PAUSE_S = 0.05

_held_here: dict[Path, int] = {}  # run folders this process holds, and how deep


class RunFolderBusy(UserInputError):
    """Another live process holds the run folder's lock."""


def _try_lock(fd: int, kind: int) -> bool:
    try:
        fcntl.flock(fd, kind | fcntl.LOCK_NB)
        return True
    except BlockingIOError:
        return False


def holder(run_dir: str | os.PathLike) -> dict:
    """What the lock file says of its last holder ({} when absent or unreadable)."""
    try:
        data = json.loads((Path(run_dir) / LOCK_FILE).read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def describe_holder(run_dir: str | os.PathLike) -> str:
    """'pid 123 on host (`train ...`, since ...)', or 'another process' before the holder has written."""
    info = holder(run_dir)
    if not info.get("pid"):
        return "another process"
    details = [f"`{info['command']}`"] if info.get("command") else []
    details += [f"since {info['since']}"] if info.get("since") else []
    return f"pid {info['pid']} on {info.get('host', '?')}" + (f" ({', '.join(details)})" if details else "")


def busy_error(run_dir: str | os.PathLike) -> RunFolderBusy:
    return RunFolderBusy(f"{display(Path(run_dir))}: in use by {describe_holder(run_dir)}, which trains there; "
                         "wait for it to end, or use another folder")


def is_held(run_dir: str | os.PathLike) -> bool:
    """Whether some process holds the folder's lock now; writes nothing."""
    path = Path(run_dir) / LOCK_FILE
    if Path(run_dir).resolve() in _held_here:
        return True
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # no lock file, or no folder there: nobody trains in it (the write check says why not)
        return False
    try:
        return not _try_lock(fd, fcntl.LOCK_SH)
    finally:
        os.close(fd)  # drops the shared lock, if taken


def refuse_if_held(run_dir: str | os.PathLike) -> None:
    """RunFolderBusy if another process holds the folder (a check before any work; hold_run_folder decides)."""
    if Path(run_dir).resolve() not in _held_here and is_held(run_dir):
        raise busy_error(run_dir)


@contextmanager
def hold_run_folder(run_dir: str | os.PathLike, command: str) -> Iterator[None]:
    """Hold the folder's lock for the block (creating the folder); RunFolderBusy if another process
    holds it. Re-entrant within one process: a block inside a block of the same folder just runs."""
    key = Path(run_dir).resolve()
    if key in _held_here:
        _held_here[key] += 1
        try:
            yield
        finally:
            _held_here[key] -= 1
        return
    key.mkdir(parents=True, exist_ok=True)
    fd = os.open(key / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        for _ in range(TAKE_TRIES):
            if _try_lock(fd, fcntl.LOCK_EX):
                break
            time.sleep(TAKE_PAUSE_S)
        else:
            raise busy_error(run_dir)
        me = {"pid": os.getpid(), "host": socket.gethostname(), "command": command,
              "since": time.strftime("%Y-%m-%d %H:%M:%S")}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(me).encode(), 0)
        _held_here[key] = 1
        try:
            yield
        finally:
            del _held_here[key]
    finally:
        os.close(fd)
