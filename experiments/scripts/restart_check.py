"""Does a prior set off again after something else has stopped the car? (recipe screening, round 15)

    .venv/bin/python experiments/scripts/restart_check.py left_turn data/left_turn/prior_<key>.pt \
        checkpoints/left_turn/prior.pt --seed 50 --episodes 150

Each prior drives the same validation episodes (reset seeds seed..seed+episodes-1) by its mixture
mean, but once per episode, at a step drawn from --stop-window by the reset seed (the same step for
every prior), the car is made to brake to a standstill for --stop-steps steps, as a gate's `stop`
would; then the prior drives again. Prints one JSON line per prior: success, collisions, timeouts
(the stall), and episodes won and lost against the first prior with the exact McNemar p-value.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from dgmrl_sumo.agents.prior import ExpertPrior
from dgmrl_sumo.core.errors import UserInputError, run_script
from dgmrl_sumo.envs.driving_env import DrivingEnv
from dgmrl_sumo.evaluation.stats import paired_with_baseline
from dgmrl_sumo.rollout.episodes import run_episode

STOP_ACTION = np.array([-1.0, 0.0], np.float32)


class StoppedPrior:
    """The prior's mixture mean, but for `stop_steps` steps from a per-episode step in [low, high)."""

    def __init__(self, prior: ExpertPrior, window: tuple[int, int], stop_steps: int) -> None:
        self.prior, self.window, self.stop_steps = prior, window, stop_steps
        self.step, self.stop_at = 0, 0

    def reset(self, seed: int) -> None:
        self.step = 0
        self.stop_at = int(np.random.default_rng([seed, 15]).integers(*self.window))

    def act(self, obs):
        self.step += 1
        if self.stop_at <= self.step < self.stop_at + self.stop_steps:
            return STOP_ACTION
        return self.prior.act(obs, deterministic=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario")
    p.add_argument("priors", nargs="+", help="prior.pt files; the first is the one the others are paired with")
    p.add_argument("--seed", type=int, default=50, help="first validation reset seed")
    p.add_argument("--episodes", type=int, default=150)
    p.add_argument("--stop-window", type=int, nargs=2, default=[20, 100], metavar=("LOW", "HIGH"),
                   help="simulation steps in which the stop starts (drawn per episode)")
    p.add_argument("--stop-steps", type=int, default=20, help="steps the car is held at the stop action")
    a = p.parse_args()
    if not 0 <= a.stop_window[0] < a.stop_window[1] or a.stop_steps < 1 or a.episodes < 1:
        raise UserInputError("--stop-window LOW HIGH: 0 <= LOW < HIGH; --stop-steps and --episodes: >= 1")
    for path in a.priors:
        if not Path(path).is_file():
            raise UserInputError(f"{path}: no such prior")
    torch.set_num_threads(1)
    first = None
    for path in a.priors:
        prior = ExpertPrior.load(path)
        env = DrivingEnv(a.scenario, split="val", obs_keys=prior.obs_keys)
        driver = StoppedPrior(prior, tuple(a.stop_window), a.stop_steps)
        results = [run_episode(env, driver, s) for s in range(a.seed, a.seed + a.episodes)]
        env.close()
        row = {"scenario": a.scenario, "prior": path, "val_seeds": [a.seed, a.seed + a.episodes - 1],
               "stop_window": a.stop_window, "stop_steps": a.stop_steps,
               "success": round(float(np.mean([r.success for r in results])), 4),
               "collisions": sum(r.collision for r in results), "timeouts": sum(r.timeout for r in results)}
        if first is None:
            first = results
        else:
            paired = paired_with_baseline(path, a.scenario, [results], first)
            row.update(won_against_first=paired.wins, lost_against_first=paired.losses,
                       mcnemar_p=round(paired.p_value, 4))
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    run_script(main, __file__)
