"""Does a policy react to traffic where the expert does? Its lowest speed before the first junction.

    .venv/bin/python experiments/scripts/approach_speeds.py expert checkpoints/left_turn/prior.pt \
        checkpoints/left_turn/eprl/seed0 --scenario left_turn --episodes 60

At the left turn SUMO's driver either keeps its turning speed (~7 m/s) or stops at the line (0 m/s)
and waits for a gap, depending on the oncoming traffic: its lowest speed before the junction is
bimodal. A policy that slows to the same speed whatever the traffic does shows one mode in between.
Episodes: reset seeds 300000+ of the training split (traffic no demo, prior or test saw). Prints
one JSON line per policy: success rate, the share of episodes with a stop (< 0.5 m/s) before the
junction, the share passing at >= 5 m/s, and the lowest speeds rounded to 0.5 m/s with their counts.
"""
from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import numpy as np
import torch

from dgmrl_sumo.envs.driving_env import DrivingEnv
from dgmrl_sumo.rollout.episodes import make_policy

SEED_BASE = 300_000


def policy_spec(text: str):
    """A reference driver's name, a run folder, a run's checkpoint (RUN/checkpoints/*.pt) or a prior file."""
    path = Path(text)
    if path.is_dir():
        return {"run": text}
    if path.suffix == ".pt":
        return {"checkpoint": text} if path.parent.name == "checkpoints" else {"prior": text}
    return text


def lowest_approach_speed(env: DrivingEnv, policy, seed: int) -> tuple[float, bool]:
    """(the ego's lowest speed before it first enters a junction, whether the episode succeeded)."""
    obs, info = env.reset(seed=seed)
    policy.reset(seed)
    lowest, decided = float("inf"), False
    while True:
        road = env.ego_road
        decided = decided or (road is not None and road[0].startswith(":"))  # in the junction: decided
        if road is not None and not decided:
            lowest = min(lowest, float(env.states.kinematics()[0, 3]))
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        if terminated or truncated:
            return lowest, bool(info.get("is_success"))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("policies", nargs="+", help="reference driver names, run folders, checkpoints or prior files")
    p.add_argument("--scenario", default="left_turn")
    p.add_argument("--episodes", type=int, default=60)
    a = p.parse_args()
    torch.set_num_threads(1)
    for text in a.policies:
        policy = make_policy(policy_spec(text))
        env = DrivingEnv(a.scenario, split="train", **getattr(policy, "env_kwargs", {}))
        runs = [lowest_approach_speed(env, policy, SEED_BASE + i) for i in range(a.episodes)]
        env.close()
        lowest = np.array([r[0] for r in runs])
        print(json.dumps({"policy": text, "scenario": a.scenario, "episodes": a.episodes,
                          "success": round(float(np.mean([r[1] for r in runs])), 3),
                          "stops": round(float(np.mean(lowest < 0.5)), 3),
                          "passes_at_5_m_s": round(float(np.mean(lowest >= 5.0)), 3),
                          "lowest_speeds": dict(sorted(Counter((np.round(lowest * 2) / 2).tolist()).items()))}))


if __name__ == "__main__":
    main()
