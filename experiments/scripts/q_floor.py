"""Can a SAC-KL run's critic choose between its actor's action and the prior's? (IBRL's floor, driven)

    .venv/bin/python experiments/scripts/q_floor.py runs/screen/k1_priorcopy_dkl01_n30 --episodes 50

Drives validation reset seeds 0..episodes-1 of the run's scenario, deterministically, three ways: the
run's actor alone (last.pt), the run's prior alone (its mixture mean), and the floor: at every step
the one of the two actions with the higher min(Q1, Q2) (as IBRL acts). Prints one JSON line per
driver: success, collisions, timeouts, and for the floor how often it took the prior's action, overall
and where the prior asks for a stop (speed action < -0.9) and the actor does not.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from dgmrl_sumo.agents.common import load_checkpoint, obs_to_tensors
from dgmrl_sumo.agents.prior import ExpertPrior
from dgmrl_sumo.agents.sac_kl import SACKL
from dgmrl_sumo.core.errors import run_script
from dgmrl_sumo.envs.driving_env import DrivingEnv
from dgmrl_sumo.rollout.episodes import run_episode


class Driver:
    """The actor, the prior, or the critic's pick between them (`kind`)."""

    def __init__(self, agent: SACKL, prior: ExpertPrior, kind: str) -> None:
        self.agent, self.prior, self.kind = agent, prior, kind
        self.steps = self.took_prior = self.prior_stops = self.took_prior_stop = 0

    def reset(self, seed: int) -> None:
        pass

    def act(self, obs) -> np.ndarray:
        if self.kind == "actor":
            return self.agent.act(obs, deterministic=True)
        prior = np.asarray(self.prior.act(obs, deterministic=True), dtype=np.float32)
        if self.kind == "prior":
            return prior
        actor = self.agent.act(obs, deterministic=True)
        t, _ = obs_to_tensors(obs, self.agent.obs_keys, self.agent.spec, self.agent.device)
        with torch.no_grad():
            feat = self.agent.encoder(t)
            acts = torch.from_numpy(np.stack([actor, prior]))
            feat2 = feat.expand(2, *feat.shape[1:])
            q = torch.min(self.agent.q1(feat2, acts), self.agent.q2(feat2, acts)).reshape(-1)
        pick_prior = bool(q[1] > q[0])
        self.steps += 1
        self.took_prior += pick_prior
        if prior[0] < -0.9 and actor[0] >= -0.9:
            self.prior_stops += 1
            self.took_prior_stop += pick_prior
        return prior if pick_prior else actor


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", help="a run folder holding checkpoints/last.pt and prior.pt")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--drivers", nargs="+", choices=("actor", "prior", "floor"), default=["actor", "prior", "floor"])
    a = p.parse_args()
    torch.set_num_threads(1)
    run = Path(a.run)
    ck = load_checkpoint(run / "checkpoints" / "last.pt")
    prior = ExpertPrior.load(run / "prior.pt")
    agent = SACKL.from_state_dict(ck["agent"], prior=prior).eval()
    env = DrivingEnv(ck["config"]["scenario"], split="val")
    for kind in a.drivers:
        driver = Driver(agent, prior, kind)
        results = [run_episode(env, driver, seed) for seed in range(a.episodes)]
        row = {"run": a.run, "step": int(ck["step"]), "driver": kind, "episodes": len(results),
               "success": round(float(np.mean([r.success for r in results])), 3),
               "collisions": sum(r.collision for r in results), "timeouts": sum(r.timeout for r in results)}
        if kind == "floor":
            row.update(prior_taken=round(driver.took_prior / max(driver.steps, 1), 3),
                       prior_stop_steps=driver.prior_stops,
                       prior_stop_taken=round(driver.took_prior_stop / max(driver.prior_stops, 1), 3))
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    run_script(main, __file__)
