"""Where does a policy's episode go? The ego's edge, lane, position (x, y) and speed, and the policy's action,
every few steps of test episodes, in distribution or under a shift (the probes behind docs/generalisation.md).

    .venv/bin/python experiments/scripts/trace_episode.py left_turn --shift more_lanes --policy prior --seeds 0 1
    .venv/bin/python experiments/scripts/trace_episode.py roundabout_medium --shift more_lanes \
        --policy checkpoints/roundabout_medium/ppo/seed0

`--policy prior` is the scenario's committed prior driving alone (checkpoints/<scenario>/prior.pt);
otherwise a run folder. Prints one JSON line per sampled step and one per episode's end.
"""
from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from dgmrl_sumo.core.errors import UserInputError, run_script
from dgmrl_sumo.core.paths import CHECKPOINTS_DIR
from dgmrl_sumo.drivers.learned import load_policy
from dgmrl_sumo.envs.driving_env import DrivingEnv
from dgmrl_sumo.scenarios.catalogue import load_catalogue
from dgmrl_sumo.scenarios.shifts import load_shifts


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario")
    p.add_argument("--shift", default=None, help="a shift of experiments/shifts.yaml (default: none)")
    p.add_argument("--policy", default="prior", help="'prior' or a run folder")
    p.add_argument("--seeds", type=int, nargs="+", default=[0], help="test reset seeds")
    p.add_argument("--every", type=int, default=25, help="print every N steps")
    a = p.parse_args()
    torch.set_num_threads(1)
    catalogue = load_catalogue()
    if a.scenario not in catalogue:
        raise UserInputError(f"scenario: unknown value {a.scenario!r} (choose from {', '.join(catalogue)})")
    scenario = catalogue[a.scenario]
    if a.shift:
        shifts = load_shifts(catalogue=catalogue).shifts
        if a.shift not in shifts:
            raise UserInputError(f"--shift: unknown value {a.shift!r} (choose from {', '.join(shifts)})")
        scenario = shifts[a.shift].applied(scenario)
        if scenario is None:
            raise UserInputError(f"--shift {a.shift}: does not apply to {a.scenario}")
    policy = (load_policy(prior=CHECKPOINTS_DIR / a.scenario / "prior.pt") if a.policy == "prior"
              else load_policy(run=a.policy))
    env = DrivingEnv(scenario, split="test")
    for seed in a.seeds:
        obs, info = env.reset(seed=seed)
        policy.reset(seed)
        actions, step = [], 0
        while True:
            action = policy.act(obs)
            actions.append(action)
            obs, _, terminated, truncated, info = env.step(action)
            if step % a.every == 0:
                print(json.dumps({"seed": seed, "step": step, **env.ego_summary(),
                                  "action": [round(float(x), 2) for x in action]}))
            step += 1
            if terminated or truncated:
                break
        acts = np.asarray(actions)
        print(json.dumps({"seed": seed, "steps": step, "collision": bool(info.get("collision")),
                          "timeout": bool(info.get("timeout")), "success": bool(info.get("is_success")),
                          "speed_action_mean": round(float(acts[:, 0].mean()), 3),
                          "lane_action_range": [round(float(acts[:, 1].min()), 3), round(float(acts[:, 1].max()), 3)]}))


if __name__ == "__main__":
    run_script(main, __file__)
