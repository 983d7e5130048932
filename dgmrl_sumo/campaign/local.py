"""The local backend: each run in a fresh worker process on this machine, `parallel` at a time.

A process per run (spawned, so nothing of the parent's torch or SUMO state is shared) keeps a
crash, a kill or a memory blow-up to the run it hit: it is reported and the other runs go on.
A run that did not finish is not retried here; the next `campaign run` resumes it from last.pt.
"""
from __future__ import annotations

import multiprocessing as mp
import signal
import sys
from collections.abc import Callable
from multiprocessing.connection import wait

from dgmrl_sumo.campaign.spec import RunSpec
from dgmrl_sumo.campaign.worker import one_line, read_state, run_one, write_state


def _child(spec: RunSpec, torch_threads: int) -> None:
    try:
        run_one(spec, torch_threads)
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
    try:
        while pending or active:
            while pending and len(active) < parallel:
                spec, threads = pending.pop(0)
                proc = ctx.Process(target=_child, args=(spec, threads), name=f"campaign {spec.name}")
                proc.start()
                active[proc.sentinel] = (proc, spec)
            for sentinel in wait(list(active)):
                proc, spec = active.pop(sentinel)
                proc.join()
                report(spec, exit_reason(spec, proc.exitcode, proc.pid))
    finally:
        for proc, _ in active.values():  # interrupted: stop the runs still going (they resume later)
            proc.terminate()
            proc.join()
