"""Gymnasium wrappers of DrivingEnv; the trainers' environment workers apply the same ones.

    env = SpeedBonus(gym.make("dgmrl_sumo/left_turn-v0"), bonus=0.01)
"""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.observe.graph import FEATURE_MAX_SPEED, SPEED_FEATURE

SPEED_BONUS_UNIT = 10.0  # m/s: the bonus is per 10 m/s of ego speed


class SpeedBonus(gym.Wrapper):
    """The reward shaping of the EPRL code's baselines (`env.speed_bonus`: PPO, GAIL, SAC-LSTM):
    each step's reward plus `bonus` x ego speed / 10 m/s, the speed that of the observation the
    step ended in (the newest graph snapshot's ego row). ``info["task_reward"]`` keeps the
    env's own reward. Needs the `node_features` observation key."""

    def __init__(self, env: gym.Env, bonus: float) -> None:
        super().__init__(env)
        if "node_features" not in getattr(env.observation_space, "spaces", {}):
            raise UserInputError("env.speed_bonus: needs the node_features observation key")
        self.bonus = float(bonus)

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = dict(info, task_reward=reward)
        return obs, float(shaped_reward(reward, obs["node_features"], self.bonus)), terminated, truncated, info


def shaped_reward(reward: float, node_features: np.ndarray, bonus: float) -> np.float32:
    """reward + bonus x ego speed / 10 m/s of one observation's node features (T, N, F), in float32
    as the trainers' rewards are."""
    speed = np.float32(node_features[-1, 0, SPEED_FEATURE]) * np.float32(FEATURE_MAX_SPEED)
    return np.float32(reward) + np.float32(bonus) * speed / np.float32(SPEED_BONUS_UNIT)
