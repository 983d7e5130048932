"""How much does a SAC-KL run's critic depend on the action where the expert stops and where it cruises?

    .venv/bin/python experiments/scripts/q_spread.py runs/screen/ar5_residual_dkl01

On the expert's stopped and cruising demo states (as imitation_gap.py picks them, the prior's
own demonstrations, data/<scenario>/demos_expert.npz), min(Q1, Q2)(s, a) with the speed action
swept from -1 (stop) to +1 (10 m/s), lane kept, from the run's last.pt (the critics are not in
best.pt exports). Prints one JSON line per run: per kind of state the mean Q at each swept speed,
the mean spread (max - min over the sweep), the mean V, and how often stopping (a0 = -1) has the
highest Q. A critic that tells the actor when to stop has a clear advantage of -1 on stopped states.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from imitation_gap import state_kinds

from dgmrl_sumo.agents.common import load_checkpoint, obs_to_tensors
from dgmrl_sumo.agents.prior import ExpertPrior
from dgmrl_sumo.agents.sac_kl import SACKL
from dgmrl_sumo.buffers.demos import load_demos
from dgmrl_sumo.training.prior_pipeline import demos_path

SPEEDS = np.linspace(-1.0, 1.0, 5)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", help="run folders holding checkpoints/last.pt and prior.pt")
    p.add_argument("--scenario", default="left_turn")
    a = p.parse_args()
    torch.set_num_threads(1)
    data = load_demos(demos_path(a.scenario))
    kinds = {k: v for k, v in state_kinds(data).items() if k != "braking"}
    for text in a.runs:
        run = Path(text)
        ck = load_checkpoint(run / "checkpoints" / "last.pt")
        agent = SACKL.from_state_dict(ck["agent"], prior=ExpertPrior.load(run / "prior.pt")).eval()
        row = {"run": text, "step": int(ck["step"]), "speeds": SPEEDS.round(2).tolist()}
        for kind, idx in kinds.items():
            obs, _ = obs_to_tensors({k: data[k][idx] for k in agent.obs_keys}, agent.obs_keys, agent.spec,
                                    agent.device)
            with torch.no_grad():
                feat = agent.encoder(obs)
                qs = []
                for speed in SPEEDS:
                    act = torch.tensor([[speed, 0.0]], dtype=torch.float32).expand(len(idx), 2)
                    qs.append(torch.min(agent.q1(feat, act), agent.q2(feat, act)))
                q = torch.stack(qs, dim=1).numpy()  # (states, speeds)
                v = agent.v(feat).numpy()
            row[kind] = {"states": len(idx), "q": q.mean(0).round(4).tolist(),
                         "spread": round(float((q.max(1) - q.min(1)).mean()), 4), "v": round(float(v.mean()), 4),
                         "stop_best": round(float((q.argmax(1) == 0).mean()), 3)}
        print(json.dumps(row))


if __name__ == "__main__":
    main()
