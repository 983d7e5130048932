"""Do the committed runs act the same from a slim export (the acting networks only) as from their
checkpoint? And how much would slimming them save?

    .venv/bin/python experiments/scripts/check_slim_exports.py
    .venv/bin/python experiments/scripts/check_slim_exports.py --apply   # then slim them in place

Every checkpoints/<scenario>/<method>/seed<k> run is exported (agents.run_files.export_run) into a
temporary folder, and both copies act deterministically on the same observations: those of one
expert episode of the scenario, recorded with the run's observation settings, every 4th step.
One JSON line per run (sizes in MB, whether the actions are bit-identical), then a total. Nothing
in checkpoints/ is written unless --apply is given, and --apply slims only when every run acts the
same: each run is then exported in place, its eval.json re-keyed to the slim checkpoint
(evaluation.evaluate.export_evaluated_run), so `bench` keeps its stored test episodes.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from dgmrl_sumo.agents.run_files import checkpoint_of_run, export_run
from dgmrl_sumo.core.paths import CHECKPOINTS_DIR, display
from dgmrl_sumo.drivers.learned import load_policy
from dgmrl_sumo.envs.driving_env import DrivingEnv
from dgmrl_sumo.envs.spec import ACTION_DIM
from dgmrl_sumo.evaluation.evaluate import export_evaluated_run

EVERY = 4
MB = 1e6


def committed_runs(root: Path) -> list[Path]:
    return sorted(p.parent.parent for p in root.glob("*/*/seed*/checkpoints/best.pt"))


def expert_observations(scenario: str, env_kwargs: dict, seed: int = 0) -> dict[str, np.ndarray]:
    """Every EVERY-th observation of one expert (SUMO-driven) episode, all observation keys."""
    env = DrivingEnv(scenario, ego_driver="sumo", **{k: v for k, v in env_kwargs.items() if k != "obs_keys"})
    obs, _ = env.reset(seed=seed)
    frames, step, done = [], 0, False
    while not done:
        if step % EVERY == 0:
            frames.append(obs)
        obs, _, terminated, truncated, _ = env.step(np.zeros(ACTION_DIM, np.float32))
        done, step = terminated or truncated, step + 1
    return {k: np.stack([f[k] for f in frames]) for k in frames[0]}


def check(run: Path, scratch: Path, recorded: dict) -> dict:
    full = load_policy(run=run)
    key = (full.config["scenario"], json.dumps({k: v for k, v in full.env_kwargs.items() if k != "obs_keys"},
                                               sort_keys=True, default=str))
    if key not in recorded:
        recorded[key] = expert_observations(full.config["scenario"], full.env_kwargs)
    obs = recorded[key]
    source = checkpoint_of_run(run)
    slim_dir = export_run(run, scratch / run.relative_to(run.parents[2]), source.name)
    slim = load_policy(run=slim_dir)
    return {"run": display(run), "observations": len(next(iter(obs.values()))),
            "same_actions": bool(np.array_equal(full.act(obs), slim.act(obs))),
            "checkpoint_mb": round(source.stat().st_size / MB, 2),
            "slim_mb": round((slim_dir / "checkpoints" / source.name).stat().st_size / MB, 2)}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--root", type=Path, default=CHECKPOINTS_DIR, help="the committed runs' folder")
    p.add_argument("--apply", action="store_true", help="slim the runs in place when every one acts the same")
    a = p.parse_args()
    runs, recorded, rows = committed_runs(a.root), {}, []
    with tempfile.TemporaryDirectory(prefix="dgmrl_slim_") as tmp:
        for run in runs:
            rows.append(check(run, Path(tmp), recorded))
            print(json.dumps(rows[-1]), flush=True)
    full, slim = sum(r["checkpoint_mb"] for r in rows), sum(r["slim_mb"] for r in rows)
    same = all(r["same_actions"] for r in rows)
    print(json.dumps({"runs": len(rows), "all_same_actions": same, "checkpoints_mb": round(full, 1),
                      "slim_mb": round(slim, 1), "saved_mb": round(full - slim, 1)}))
    if not same:
        return 1
    if a.apply:
        for run in runs:
            export_evaluated_run(run, run)
        print(f"slimmed {len(runs)} runs in {display(a.root)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
