"""The CLI as a user runs it, and the one line a user error must be.

A fresh `python -m dgmrl_sumo` spends about two thirds of a failing command's time importing torch
and the package, and the CLI tests start about a hundred of them. So each command is forked from a
warm server (one per test process) that has made those imports once: every command still has a
process of its own, with its own file descriptors 0-2 (C++ and worker output land in stdout and
stderr too), environment, working directory, exit code, and Python's normal exit (atexit, an
uncaught exception's traceback and exit code 1). `tests/cli/test_help.py` starts real fresh
processes for --version and the Ctrl-C tests do, so a fault that only a cold start shows is caught.
"""
import atexit
import json
import os
import selectors
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from dgmrl_sumo.core.paths import PROJECT_ROOT

TIMEOUT_S = 90  # a hanging command would wait forever; a working one answers in seconds

# The server: one JSON request per line on stdin, two reply lines per request (the command's pid at
# once, then its exit code); a request is {"argv", "module" or "path", "cwd", "env", "stdout", "stderr"}.
_SERVER = r"""
import json, os, runpy, sys
import torch, gymnasium, libsumo  # what a command's start spends its time on
import dgmrl_sumo.cli, dgmrl_sumo.training.launch, dgmrl_sumo.evaluation.evaluate
requests, replies = os.fdopen(os.dup(0), "r"), os.fdopen(os.dup(1), "w")
for line in requests:
    request = json.loads(line)
    pid = os.fork()
    if pid == 0:  # the command: stdio, place and environment of its own, then run as `python -m` would
        os.dup2(os.open(os.devnull, os.O_RDONLY), 0)
        for fd, name in ((1, "stdout"), (2, "stderr")):
            os.dup2(os.open(request[name], os.O_WRONLY | os.O_CREAT | os.O_TRUNC), fd)
        os.chdir(request["cwd"])
        os.environ.clear()
        os.environ.update(request["env"])
        sys.argv = [request.get("path") or request["module"], *request["argv"]]
        sys.path[0] = os.path.dirname(os.path.abspath(request["path"])) if request.get("path") else os.getcwd()
        if request.get("path"):
            runpy.run_path(request["path"], run_name="__main__")
        else:
            runpy.run_module(request["module"], run_name="__main__", alter_sys=True)
        sys.exit(0)
    print(json.dumps({"pid": pid}), file=replies, flush=True)
    print(json.dumps({"rc": os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])}), file=replies, flush=True)
"""


class _WarmServer:
    """The per-process server of forked commands, started on first use."""

    def __init__(self) -> None:
        self.proc: subprocess.Popen | None = None
        self.pending = b""
        self.env = dict(os.environ)  # as at import: a test's monkeypatching does not reach the server's imports

    def _start(self) -> None:
        self.proc = subprocess.Popen([sys.executable, "-c", _SERVER], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     cwd=PROJECT_ROOT, env=self.env, bufsize=0)
        self.pending = b""
        atexit.register(self.proc.kill)

    def _reply(self, deadline: float) -> dict | None:
        """The server's next reply line, or None once the deadline has passed."""
        with selectors.DefaultSelector() as selector:
            selector.register(self.proc.stdout, selectors.EVENT_READ)
            while b"\n" not in self.pending:
                if not selector.select(max(0.0, deadline - time.monotonic())):
                    return None
                chunk = os.read(self.proc.stdout.fileno(), 65536)
                if not chunk:
                    raise RuntimeError("the CLI test server died")
                self.pending += chunk
        line, self.pending = self.pending.split(b"\n", 1)
        return json.loads(line)

    def run(self, argv: list[str], *, module: str | None = None, path: str | None = None, env: dict | None = None,
            timeout: float = TIMEOUT_S) -> subprocess.CompletedProcess:
        """The command run in PROJECT_ROOT, as a fresh process started there would be."""
        if self.proc is None or self.proc.poll() is not None:
            self._start()
        with tempfile.TemporaryDirectory(prefix="cli_") as folder:
            out, err = Path(folder, "stdout"), Path(folder, "stderr")
            request = {"argv": argv, "module": module, "path": path, "cwd": str(PROJECT_ROOT),
                       "env": env if env is not None else dict(os.environ), "stdout": str(out), "stderr": str(err)}
            self.proc.stdin.write((json.dumps(request) + "\n").encode())
            pid = self._reply(time.monotonic() + 60)["pid"]
            done = self._reply(time.monotonic() + timeout)
            if done is None:
                os.kill(pid, signal.SIGKILL)
                self._reply(time.monotonic() + 60)
                raise subprocess.TimeoutExpired([module or path, *argv], timeout, out.read_text(), err.read_text())
            return subprocess.CompletedProcess([module or path, *argv], done["rc"], out.read_text(), err.read_text())


_SERVER_OF_THIS_PROCESS = _WarmServer()


def run_cli(*args, env=None) -> subprocess.CompletedProcess:
    """`python -m dgmrl_sumo ARGS` (forked warm; env: variables added to this process's)."""
    return _SERVER_OF_THIS_PROCESS.run(list(map(str, args)), module="dgmrl_sumo", env={**os.environ, **(env or {})})


def run_script(path, *args, timeout=TIMEOUT_S) -> subprocess.CompletedProcess:
    """`python PATH ARGS` (forked warm)."""
    return _SERVER_OF_THIS_PROCESS.run(list(map(str, args)), path=str(path), timeout=timeout)


def one_line(proc) -> str:
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    return lines[0]
