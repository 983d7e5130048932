"""Writing files atomically: readers see the old file or the new one, never half of one."""
from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import display


@contextmanager
def atomic_file(path: str | os.PathLike, mode: str = "wb") -> Iterator[IO]:
    """A temporary file beside `path`, renamed over it when the block succeeds, removed if it fails."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode, **({} if "b" in mode else {"encoding": "utf-8"})) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600 files
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    with atomic_file(path, "w") as fh:
        fh.write(text)


def check_writable(path: str | os.PathLike, option: str, folder: bool = False) -> Path:
    """`path` if a file (or with folder=True, a folder) can be written there; otherwise a
    UserInputError naming `option` and the path. Meant to run before any long work; missing
    folders on the way are left for the writer to create."""
    p = Path(path)
    shown = f"{option} {display(p)}"
    if p.exists() and p.is_dir() != folder:
        raise UserInputError(f"{shown}: {'not a folder' if folder else 'is a folder, give a file name'}")
    existing = p if folder and p.exists() else p.parent
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise UserInputError(f"{shown}: {display(existing)} is a file, not a folder")
    try:
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as exc:
        raise UserInputError(f"{shown}: cannot write in {display(existing)} ({exc.strerror or exc})") from None
    return p
