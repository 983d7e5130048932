"""Does a KL-regularised policy act like its prior where the expert stops, brakes and cruises?

    .venv/bin/python experiments/scripts/imitation_gap.py checkpoints/left_turn/eprl/seed0 \
        runs/kl/left_turn_eprl_actor_separate/checkpoints/best.pt

The states are the expert's own (data/<scenario>/demos_expert.npz, the prior's training data):
stopped (label speed ~0, ego below 0.5 m/s), braking (label below -0.2 at more than 3 m/s) and
cruising (label above 0.3 at more than 6 m/s), at most 400 of each. Prints one JSON line per run:
for each kind the mean speed action (a0, -1 = stop, +1 = 10 m/s) of the labels, of the run's prior
(mixture mean) and of its policy (mean, and its std).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from dgmrl_sumo.agents.common import obs_to_tensors
from dgmrl_sumo.agents.prior import ExpertPrior
from dgmrl_sumo.buffers.demos import load_demos
from dgmrl_sumo.drivers.learned import load_policy
from dgmrl_sumo.observe.graph import FEATURE_MAX_SPEED, SPEED_FEATURE
from dgmrl_sumo.training.prior_pipeline import demos_path


def state_kinds(data: dict) -> dict[str, np.ndarray]:
    """Indices (at most 400 each) of the stopped, braking and cruising states of a demo file."""
    speed = data["node_features"][:, -1, 0, SPEED_FEATURE] * FEATURE_MAX_SPEED
    label = data["actions"][:, 0]
    kinds = {"stopped": (label < -0.9) & (speed < 0.5), "braking": (label < -0.2) & (speed > 3.0),
             "cruising": (label > 0.3) & (speed > 6.0)}
    return {k: np.flatnonzero(m)[:400] for k, m in kinds.items()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", help="run folders or run checkpoints (RUN/checkpoints/*.pt)")
    p.add_argument("--scenario", default="left_turn")
    a = p.parse_args()
    torch.set_num_threads(1)
    data = load_demos(demos_path(a.scenario))
    kinds = state_kinds(data)
    for text in a.runs:
        path = Path(text)
        policy = load_policy(checkpoint=path) if path.suffix == ".pt" else load_policy(run=path)
        run_dir = path.parent.parent if path.suffix == ".pt" else path
        prior, agent = ExpertPrior.load(run_dir / "prior.pt"), policy.agent
        row = {"run": text}
        for kind, idx in kinds.items():
            prior_mean, _ = prior.distribution({k: data[k][idx] for k in prior.obs_keys})
            obs, _ = obs_to_tensors({k: data[k][idx] for k in agent.obs_keys}, agent.obs_keys, agent.spec,
                                    agent.device)
            with torch.no_grad():
                mean, std = agent._policy(obs)
            row[kind] = {"states": len(idx), "label": round(float(data["actions"][idx, 0].mean()), 3),
                         "prior": round(float(prior_mean[:, 0].mean()), 3),
                         "policy": round(float(mean[:, 0].mean()), 3), "policy_std": round(float(std[:, 0].mean()), 3)}
        print(json.dumps(row))


if __name__ == "__main__":
    main()
