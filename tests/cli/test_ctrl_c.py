"""Ctrl-C of `campaign run` and `bench`: the one line "interrupted" and exit code 130, nothing else on
stderr (no worker traceback, no resource_tracker warning of leaked semaphores), and no worker left.

A terminal's Ctrl-C signals the whole foreground process group; so does the test (killpg).
"""
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import FAULTS
from helpers.campaign import alive, tiny_campaign, wait_for

from dgmrl_sumo.campaign.spec import load_campaign
from dgmrl_sumo.campaign.status import campaign_status
from dgmrl_sumo.campaign.worker import read_state

pytestmark = pytest.mark.slow


def descendants(pid: int) -> set[int]:
    """The live processes below `pid` (Linux /proc)."""
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        children.setdefault(ppid, []).append(int(stat.parent.name))
    found, todo = set(), [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.add(child)
            todo.append(child)
    return found


def sigint_default() -> None:
    """SIGINT as in a terminal's foreground job: a suite started in the background (`cmd &` in a
    script) ignores SIGINT, and a command started with it ignored would ignore the Ctrl-C too."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def ctrl_c(argv: list[str], env: dict, ready) -> tuple[int, str, set[int]]:
    """Start the command in its own process group, Ctrl-C it once ready(pid) holds: (exit code,
    stderr, the processes below it that outlive it by a minute)."""
    proc = subprocess.Popen([sys.executable, "-m", "dgmrl_sumo", *argv], env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, preexec_fn=sigint_default)
    try:
        assert wait_for(lambda: proc.poll() is None and ready(proc.pid), 300), "never ready for the Ctrl-C"
        below = descendants(proc.pid)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    wait_for(lambda: not any(alive(p) for p in below), 60)
    return proc.returncode, err, {p for p in below if alive(p)}


def test_ctrl_c_of_bench_while_its_episode_workers_start(tmp_path):
    (tmp_path / "no_runs").mkdir()
    starting = tmp_path / "starting"
    starting.mkdir()
    env = {**os.environ, "DGMRL_CACHE": str(tmp_path / "cache"), "DGMRL_TEST_INIT_MARKER": str(starting),
           "PYTHONPATH": os.pathsep.join(filter(None, [str(FAULTS), os.environ.get("PYTHONPATH")]))}
    argv = ["bench", "--episodes", "20", "--workers", "2", "--runs", str(tmp_path / "no_runs"),
            "--out", str(tmp_path / "out"), "--quiet"]
    code, err, left = ctrl_c(argv, env, lambda pid: len(list(starting.iterdir())) == 2)  # in their initializer
    assert (code, err.strip(), left) == (130, "interrupted", set()), err


def test_ctrl_c_of_campaign_run_stops_its_runs_as_interrupted(tmp_path):
    path = tiny_campaign(tmp_path, steps=5000,
                         grid=[{"methods": ["ppo"], "scenarios": ["left_turn"], "seeds": [0, 1]}])
    trace, gate = tmp_path / "trace.jsonl", tmp_path / "gate"
    gate.touch()  # both trainers wait there, at their first step, for the Ctrl-C
    env = {**os.environ, "DGMRL_CACHE": str(tmp_path / "cache"), "DGMRL_TEST_TRACE": str(trace),
           "DGMRL_TEST_GATE": str(gate), "DGMRL_TEST_GATE_AT": "0", "DGMRL_TEST_GATE_MATCH": "/ppo/",
           "PYTHONPATH": os.pathsep.join(filter(None, [str(FAULTS), os.environ.get("PYTHONPATH")]))}

    def both_waiting(pid):
        return trace.is_file() and trace.read_text().count('"gate"') == 2

    code, err, left = ctrl_c(["campaign", "run", str(path), "--parallel", "2"], env, both_waiting)
    assert (code, err.strip(), left) == (130, "interrupted", set()), err
    campaign = load_campaign(path)
    assert [read_state(r.run_dir)["state"] for r in campaign.runs] == ["interrupted", "interrupted"]
    assert [s.state for s in campaign_status(campaign)] == ["pending", "pending"]  # the next run starts them
