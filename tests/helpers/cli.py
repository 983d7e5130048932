"""The CLI in a subprocess, and the one line a user error must be."""
import os
import subprocess
import sys

from dgmrl_sumo.core.paths import PROJECT_ROOT

TIMEOUT_S = 90  # a hanging command would wait forever; a working one answers in seconds


def run_cli(*args, env=None):
    return subprocess.run([sys.executable, "-m", "dgmrl_sumo", *map(str, args)], capture_output=True, text=True,
                          cwd=PROJECT_ROOT, timeout=TIMEOUT_S, env={**os.environ, **(env or {})})


def one_line(proc) -> str:
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    return lines[0]
