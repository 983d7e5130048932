"""Throughput benchmarks: `bench-train` and `make perf` (which also runs `bench-env`)."""
from __future__ import annotations

import contextlib
import json
import tempfile
import time
from pathlib import Path

import torch

from dgmrl_sumo.agents.factory import family_of
from dgmrl_sumo.agents.prior import ExpertPrior
from dgmrl_sumo.core.config import load_config, merge, parse_set
from dgmrl_sumo.core.device import resolve_device
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.envs.driving_env import DrivingEnv
from dgmrl_sumo.envs.spec import ACTION_DIM
from dgmrl_sumo.perf.env import bench_env
from dgmrl_sumo.perf.roofline import roofline
from dgmrl_sumo.training.launch import make_trainer
from dgmrl_sumo.training.prior_pipeline import prior_config, prior_encoder_config


@contextlib.contextmanager
def _timed_updates(cls, stats: dict):
    """Time every call of cls.update while the block runs (stats["update_s"]: their durations)."""
    original = cls.update

    def update(self, *args, **kwargs):
        t = time.perf_counter()
        try:
            return original(self, *args, **kwargs)
        finally:
            done = time.perf_counter()
            stats.setdefault("first_update_done_at", done)
            stats.setdefault("update_s", []).append(done - t)

    cls.update = update
    try:
        yield stats
    finally:
        cls.update = original


def _untrained_prior(config: dict, run_dir: Path) -> None:
    """Place a randomly initialised prior in the run folder: same compute as a fitted one, no demos."""

    env = DrivingEnv(config["scenario"], n_nodes=config["env"]["n_nodes"])
    prior = ExpertPrior(env.observation_space, ACTION_DIM, prior_encoder_config(config), prior_config(config))
    run_dir.mkdir(parents=True, exist_ok=True)
    prior.save(run_dir / "prior.pt")


def bench_train(scenario: str, algo: str = "dgmrl", steps: int = 300, device: str = "cpu", n_envs: int | None = None,
                warmup: int = 64, overrides: dict | None = None) -> dict:
    """End-to-end env steps/s of training with the method's default update schedule.

    Off-policy families (sac_kl): timed from the end of the first update (after `warmup` random
    steps; with `compile: true` the first update and the first action compile) to the end, over
    `steps` - 1 steps. On-policy ones (ppo: PPO, GAIL): the whole run of `steps` steps including worker start-up, so give it at
    least one rollout (ppo.rollout_steps, 1024 by default) to include an update.
    """

    if steps < 1:
        raise UserInputError(f"--steps: must be >= 1, got {steps}")
    config = load_config(algo, {"scenario": scenario, "device": device, **(overrides or {})})
    family = family_of(config)
    off_policy = family.off_policy
    changes = {"log": {"checkpoint_every": 10**9}, "total_steps": steps + (warmup if off_policy else 0),
               **({"n_envs": n_envs} if n_envs else {})}
    if off_policy:
        changes[family.settings.SECTION] = {"warmup_steps": warmup}
    config = merge(config, changes, "bench-train")
    with tempfile.TemporaryDirectory(prefix="dgmrl_bench_") as tmp:
        run_dir = Path(tmp) / "run"
        if family.uses_prior(config):
            _untrained_prior(config, run_dir)
        trainer = make_trainer(config, run_dir, progress=False)
        with _timed_updates(family.agent_class, {}) as stats:
            start = time.perf_counter()
            trainer.run()
            end = time.perf_counter()
    if "update_s" not in stats:
        raise UserInputError(f"bench-train: no update ran in {steps} steps (a PPO rollout is "
                             f"{config['ppo']['rollout_steps']} steps per env)")
    timed_from, timed_steps = (stats["first_update_done_at"], steps - 1) if off_policy else (start, steps)
    # the first off-policy update also compiles (compile: true): left out where there are others
    update_s = stats["update_s"][1:] if off_policy and len(stats["update_s"]) > 1 else stats["update_s"]
    return {
        "scenario": scenario, "algo": algo, "device": str(resolve_device(device)), "n_envs": config["n_envs"],
        "torch_threads": config["torch_threads"], "compile": bool(config["compile"]),
        "steps": steps, "env_steps_per_s": round(timed_steps / (end - timed_from), 2),
        "updates_per_s": round(len(update_s) / sum(update_s), 3),
        "timed": "from the end of the first update" if off_policy else "whole run incl. start-up",
    }


def perf(scenario_env: str = "roundabout_medium", scenario_train: str = "left_turn", env_steps: int = 3000,
         train_steps: int = 300) -> dict:
    """`make perf`: bench-env (1 and 2 workers), bench-train for DGMRL and the learner's roofline
    (perf.roofline), as one JSON object."""
    torch.set_num_threads(2)
    return {"bench_env": bench_env(scenario_env, steps=env_steps, workers=2),
            "bench_train": bench_train(scenario_train, "dgmrl", steps=train_steps),
            "roofline": roofline()}


def main_bench_train(args) -> int:
    result = bench_train(args.scenario, args.algo, steps=args.steps, device=args.device, n_envs=args.n_envs,
                         overrides=parse_set(args.set or []))
    print(json.dumps(result))
    return 0


def main_perf(args) -> int:
    print(json.dumps(perf(env_steps=args.env_steps, train_steps=args.train_steps)))
    return 0
