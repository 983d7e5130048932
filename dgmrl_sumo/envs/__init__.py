"""Gymnasium environments: `dgmrl_sumo/<scenario>-v0` for every catalogue scenario."""
from __future__ import annotations

import gymnasium as gym

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.scenarios.catalogue import scenario_names

ENTRY_POINT = "dgmrl_sumo.envs.driving_env:DrivingEnv"


def env_id(scenario: str) -> str:
    return f"dgmrl_sumo/{scenario}-v0"


def register_envs() -> list[str]:
    """Register one env id per catalogue scenario (none while the catalogue is unreadable: the
    commands that read it report why)."""
    try:
        names = scenario_names()
    except UserInputError:
        names = []
    ids = []
    for name in names:
        eid = env_id(name)
        if eid not in gym.registry:
            gym.register(id=eid, entry_point=ENTRY_POINT, kwargs={"scenario": name})
        ids.append(eid)
    return ids
