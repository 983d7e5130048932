"""How well does the prior drive, as its mixture and as each member alone, at a given decision interval?

    .venv/bin/python experiments/scripts/prior_drivers.py left_turn --drivers mix 0 1 2 3 4 --seed 50 --episodes 150
    .venv/bin/python experiments/scripts/prior_drivers.py left_turn --drivers mix 0 --action-repeat 5 --episodes 50

Deterministic episodes on the validation traffic (reset seeds seed..seed+episodes-1) of
checkpoints/<scenario>/prior.pt: `mix` acts by the moment-matched mixture mean (as the prior always
drives), a number by that member's mean alone. Prints one JSON line per driver.
"""
from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from dgmrl_sumo.agents.common import obs_to_tensors
from dgmrl_sumo.agents.prior import ExpertPrior
from dgmrl_sumo.core.paths import CHECKPOINTS_DIR
from dgmrl_sumo.envs.driving_env import DrivingEnv
from dgmrl_sumo.rollout.episodes import run_episode


class PriorDriver:
    """The prior's mixture mean (member None) or one member's mean, clipped to the action box."""

    def __init__(self, prior: ExpertPrior, member: int | None) -> None:
        self.prior, self.member = prior, member

    def reset(self, seed: int) -> None:
        pass

    def act(self, obs):
        if self.member is None:
            return self.prior.act(obs, deterministic=True)
        t, unbatched = obs_to_tensors(obs, self.prior.obs_keys, self.prior.spec, self.prior.device)
        with torch.no_grad():
            mean, _ = self.prior.members[self.member](t)
        a = mean.clamp(-1.0, 1.0).cpu().numpy()
        return a[0] if unbatched else a


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario")
    p.add_argument("--drivers", nargs="+", default=["mix"], help="mix and/or member indices")
    p.add_argument("--seed", type=int, default=0, help="first validation reset seed")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--action-repeat", type=int, default=1)
    a = p.parse_args()
    torch.set_num_threads(1)
    prior = ExpertPrior.load(CHECKPOINTS_DIR / a.scenario / "prior.pt")
    env = DrivingEnv(a.scenario, split="val", obs_keys=prior.obs_keys, action_repeat=a.action_repeat)
    for name in a.drivers:
        driver = PriorDriver(prior, None if name == "mix" else int(name))
        results = [run_episode(env, driver, s) for s in range(a.seed, a.seed + a.episodes)]
        print(json.dumps({"scenario": a.scenario, "driver": name, "action_repeat": a.action_repeat,
                          "val_seeds": [a.seed, a.seed + a.episodes - 1],
                          "success": round(float(np.mean([r.success for r in results])), 4)}))


if __name__ == "__main__":
    main()
