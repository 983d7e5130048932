"""Reference drivers, as policies with the same interface as learned agents.

`expert` is SUMO's own driver model steering the ego along its route (safe speed, right of way,
strategic lane changes); the env reports each step's behaviour in the action space as
info["expert_action"], which is what demonstrations record. `constant_speed` asks for 10 m/s and
keeps its lane; `random` samples uniform actions.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.drivers.base import Policy
from dgmrl_sumo.envs.spec import ACTION_DIM


class ExpertDriver:
    env_kwargs = {"ego_driver": "sumo"}

    def reset(self, seed: int) -> None:
        pass

    def act(self, obs):
        return np.zeros(2, dtype=np.float32)  # ignored: SUMO drives the ego


class ConstantSpeedDriver:
    env_kwargs: dict[str, Any] = {}

    def reset(self, seed: int) -> None:
        pass

    def act(self, obs):
        return np.array([1.0, 0.0], dtype=np.float32)


class RandomDriver:
    env_kwargs: dict[str, Any] = {}

    def __init__(self) -> None:
        self.rng = np.random.default_rng(0)

    def reset(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, obs):
        return self.rng.uniform(-1.0, 1.0, ACTION_DIM).astype(np.float32)


REFERENCE_DRIVERS = {"expert": ExpertDriver, "constant_speed": ConstantSpeedDriver, "random": RandomDriver}
BENCHMARK_DRIVERS = ("expert", "constant_speed")  # the reference rows of the success table


def make_reference_policy(name: str) -> Policy:
    if name not in REFERENCE_DRIVERS:
        raise UserInputError(f"--policy: unknown value {name!r} (choose from {', '.join(REFERENCE_DRIVERS)})")
    return REFERENCE_DRIVERS[name]()
