"""Load files in SUMO in a child process, so that tests can show which files SUMO itself refuses."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Iterable
from pathlib import Path

from sumo import SUMO_HOME

_PROBE_CODE = r"""
import sys
import libsumo
try:
    libsumo.start(sys.argv[1:])
    libsumo.simulationStep()
    libsumo.close()
except Exception as exc:
    sys.stderr.write("PROBE-EXCEPTION: %s\n" % " ".join(str(exc).split()))
    sys.stderr.flush()
    sys.exit(1)
"""
_PROBE_MARK = "PROBE-EXCEPTION: "


def _signal_name(num: int) -> str:
    try:
        return signal.Signals(num).name
    except ValueError:
        return "unknown signal"


def _sumo_errors(text: str) -> tuple[list[str], str | None]:
    """SUMO's `Error: ...` messages (continuation lines joined) and the child's exception message."""
    errors: list[list[str]] = []
    current: list[str] | None = None
    exception = None
    for raw in text.splitlines():
        if raw.startswith(_PROBE_MARK):
            exception = raw[len(_PROBE_MARK):].strip()
            current = None
        elif raw.startswith("Error:"):
            current = [raw.strip()]
            errors.append(current)
        elif current is not None and raw[:1] in (" ", "\t") and raw.strip():
            current.append(raw.strip())
        else:
            current = None
    return [" ".join(e) for e in errors], exception


def probe_load_in_subprocess(net_path: str | os.PathLike, route_paths: Iterable[str | os.PathLike] = (),
                             timeout: float = 60.0, extra_args: Iterable[str] = ()) -> str | None:
    """Load net + routes with libsumo in a child process and run one simulation step.

    Returns None when SUMO loads them, else a one-line reason: SUMO's first ``Error: ...``
    message, "SUMO crashed (signal N, NAME)" or a timeout. A crash never takes this process down.
    """
    cmd = [str(Path(SUMO_HOME) / "bin" / "sumo"), "-n", str(net_path)]
    routes = [str(r) for r in route_paths]
    if routes:
        cmd += ["-r", ",".join(routes)]
    cmd += ["--no-step-log", "--end", "1", *extra_args]
    # like the simulator session: SUMO_HOME set, so SUMO also checks files against its XML schemas
    env = {**os.environ, "SUMO_HOME": SUMO_HOME}
    try:
        proc = subprocess.run([sys.executable, "-c", _PROBE_CODE, *cmd], capture_output=True, text=True,
                              errors="replace", timeout=timeout, env=env, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        return f"SUMO did not load the files within {timeout:g} s"
    errors, exception = _sumo_errors(proc.stderr + "\n" + proc.stdout)
    if exception and exception != "Process Error" and not errors:
        errors = [f"Error: {exception}"]
    if proc.returncode < 0:
        reason = f"SUMO crashed (signal {-proc.returncode}, {_signal_name(-proc.returncode)})"
        return f"{reason} after {errors[0]}" if errors else reason
    if proc.returncode != 0:
        if errors:
            return errors[0]
        lines = [ln.strip() for ln in proc.stderr.splitlines() if ln.strip() and not ln.startswith("Warning")]
        return " ".join(lines[-1].split()) if lines else f"SUMO failed (exit code {proc.returncode})"
    return None
