"""One campaign run, start to finish, in the process that calls `run_one`: train (or resume), evaluate.

The run folder holds, besides what the trainer writes, `campaign_run.json` (the campaign's record:
state, trained steps, wall time, how often it resumed, the last error). While a process works on the
run it holds the run folder's lock (core.runlock, the one `train` takes too): `campaign status` reads
a held lock as "running", and a second process (another `campaign run`, a retried Ray task whose
first try still lives, a `train --resume`) refuses to touch the run. The kernel drops the lock when
its process dies, kill -9 included.
"""
from __future__ import annotations

import json
import os
import shutil
import socket
import time
from pathlib import Path

import yaml

from dgmrl_sumo.campaign.spec import RunSpec
from dgmrl_sumo.core.files import atomic_write_text
from dgmrl_sumo.core.runlock import hold_run_folder

STATE_FILE = "campaign_run.json"


def one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def read_state(run_dir: Path) -> dict:
    """The run's campaign_run.json ({} when absent or unreadable)."""
    try:
        return json.loads((Path(run_dir) / STATE_FILE).read_text())
    except (OSError, ValueError):
        return {}


def write_state(run_dir: Path, **fields) -> dict:
    """Update campaign_run.json with `fields` (and who wrote it, when)."""
    state = {**read_state(run_dir), **fields, "host": socket.gethostname(), "pid": os.getpid(),
             "updated": time.strftime("%Y-%m-%d %H:%M:%S")}
    atomic_write_text(Path(run_dir) / STATE_FILE, json.dumps(state, indent=1))
    return state


def is_trained(run_dir: Path, steps: int) -> bool:
    """Trained to `steps`, or as far as a run can go on that budget (a gate starts no episode that
    could run past it, so it may stop short of it: its trainer says `finished`)."""
    state = read_state(run_dir)
    return int(state.get("trained_steps", 0)) >= steps or state.get("finished_budget") == steps


def _clear_stale(run_dir: Path) -> None:
    """Before a fresh start in a used folder (killed before its first last.pt): drop what the
    earlier try wrote, so that only this run's rows and events remain. prior.pt stays (the same prior)."""
    for name in ("training_log.csv", "checkpoints/best.pt"):
        (run_dir / name).unlink(missing_ok=True)
    shutil.rmtree(run_dir / "tb", ignore_errors=True)


def train(spec: RunSpec, torch_threads: int) -> dict:
    """Train the run to its steps: resume from checkpoints/last.pt when there is one (keeping the
    config the run started with, its config.yaml), else start afresh. The trainer's summary."""
    run_dir = spec.run_dir
    resume = (run_dir / "checkpoints" / "last.pt").is_file()
    saved = run_dir / "config.yaml"
    config = yaml.safe_load(saved.read_text()) if resume and saved.is_file() else dict(spec.config)
    if resume:
        write_state(run_dir, resumes=int(read_state(run_dir).get("resumes", 0)) + 1)
    else:
        _clear_stale(run_dir)
    # steps, threads and device belong to this invocation, not to the run's settings
    config.update(total_steps=spec.steps, device=spec.config["device"], torch_threads=spec.torch_threads(torch_threads))
    from dgmrl_sumo.training.launch import make_trainer  # deferred: torch (campaign status needs none)

    # the trainer itself, not main_train: run_one holds the run folder's lock already
    return make_trainer(config, run_dir, resume=resume, progress=False).run()


def evaluation(run_dir: Path, episodes: int) -> list | None:
    """The run's recorded test episodes 0..episodes-1 of its current checkpoint (None if incomplete)."""
    from dgmrl_sumo.evaluation.evaluate import read_stored, run_eval_key  # deferred: torch

    key, _, _ = run_eval_key(run_dir)
    known = read_stored(run_dir / "eval.csv", run_dir / "eval.json", key)
    return [known[s] for s in range(episodes)] if all(s in known for s in range(episodes)) else None


def evaluate(spec: RunSpec, workers: int) -> list:
    """Evaluate the run (only the episodes the evaluation store lacks) and record the episodes in
    the run folder (eval.csv, eval.json), which every node sees on shared storage."""
    from dgmrl_sumo.evaluation.evaluate import evaluate_run, export_evaluation, run_eval_key  # deferred: torch

    results, _ = evaluate_run(spec.run_dir, episodes=spec.eval_episodes, workers=workers, progress=False)
    export_evaluation(spec.run_dir, run_eval_key(spec.run_dir)[0], spec.run_dir)
    return results


def run_one(spec: RunSpec, torch_threads: int) -> dict:
    """Train the run unless trained, then evaluate it; its campaign_run.json says how it went."""
    spec.run_dir.mkdir(parents=True, exist_ok=True)
    with hold_run_folder(spec.run_dir, f"campaign run {spec.name}"):
        write_state(spec.run_dir, state="running", error=None, total_steps=spec.steps)
        try:
            if not is_trained(spec.run_dir, spec.steps):
                summary = train(spec, torch_threads)
                write_state(spec.run_dir, state="trained", trained_steps=summary["steps"],
                            finished_budget=spec.steps if summary.get("finished") else None,
                            wall_s=round(summary["wall_s"], 1))
            results = evaluation(spec.run_dir, spec.eval_episodes) or evaluate(spec, workers=max(1, torch_threads))
            success = sum(r.success for r in results) / len(results)
            return write_state(spec.run_dir, state="done", test_success=success, test_episodes=len(results))
        except BaseException as exc:
            write_state(spec.run_dir, state="failed", error=one_line(exc))
            raise
