"""Errors that reach the user as one line and exit code 2."""
from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path


class UserInputError(Exception):
    """A problem with something the user handed us (a file, an option, a config key).

    The message must already name the file or option and the reason, e.g.
    ``"networks/left_turn.net.xml: line 3: lane 'e1_0' has no shape"``.
    The CLI prints it on one line to stderr and exits with code 2.
    """


class WorkerFailed(RuntimeError):
    """A worker process died (killed, out of memory, a crash in SUMO). The CLI prints it on one
    line and exits with code 1."""


def run_script(main: Callable[[], object], script: str) -> None:
    """Run an experiments/scripts main(): a UserInputError becomes one line on stderr, prefixed with
    the script's file name, and exit code 2, as the CLI reports it."""
    try:
        main()
    except UserInputError as exc:
        print(f"{Path(script).name}: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
