"""The on-policy rollout of PPO and GAIL: T steps x n envs, and GAE(lambda) over it."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch

from dgmrl_sumo.core.errors import UserInputError


def compute_gae(rewards: np.ndarray, values: np.ndarray, next_values: np.ndarray, terminated: np.ndarray,
                truncated: np.ndarray, gamma: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """GAE(lambda) advantages and returns over a rollout, arrays (T, n_envs).

    ``next_values[t]`` is the value of the state that followed step t in the same episode: V(s_{t+1})
    for a step that did not end its episode (for the rollout's last step, V of the observation after
    it), V(final obs) for a truncated step; it is ignored for a terminated step (no future there).
    The recursion stops at every episode end, terminated or truncated:

        delta_t = r_t + gamma (1 - terminated_t) next_values_t - values_t
        A_t     = delta_t + gamma lam (1 - done_t) A_{t+1}
    """
    rewards, values, next_values = (np.asarray(x, np.float64) for x in (rewards, values, next_values))
    term = np.asarray(terminated, bool)
    done = term | np.asarray(truncated, bool)
    adv = np.zeros_like(rewards)
    last = np.zeros(rewards.shape[1:])
    for t in range(rewards.shape[0] - 1, -1, -1):
        delta = rewards[t] + gamma * np.where(term[t], 0.0, next_values[t]) - values[t]
        last = delta + gamma * lam * np.where(done[t], 0.0, last)
        adv[t] = last
    return adv.astype(np.float32), (adv + values).astype(np.float32)


class RolloutBuffer:
    """One rollout of T steps x n envs: observations (the keys the networks read), raw sampled
    actions, executed (clipped) actions, log-probs, values, shaped rewards, the env's own rewards,
    terminated / truncated flags and V(final obs) of truncated steps. `state_dict` holds the filled
    part, so a run stopped mid-rollout resumes it exactly."""

    def __init__(self, steps: int, n_envs: int, spec: Mapping[str, tuple[tuple[int, ...], np.dtype]],
                 keys: tuple[str, ...], act_dim: int) -> None:
        self.steps, self.n_envs, self.keys, self.act_dim = int(steps), int(n_envs), tuple(keys), int(act_dim)
        shape = (self.steps, self.n_envs)
        self.obs = {k: np.zeros(shape + tuple(spec[k][0]), dtype=spec[k][1]) for k in self.keys}
        self.raw_actions = np.zeros(shape + (act_dim,), np.float32)
        self.actions = np.zeros(shape + (act_dim,), np.float32)
        self.log_probs = np.zeros(shape, np.float32)
        self.values = np.zeros(shape, np.float32)
        self.rewards = np.zeros(shape, np.float32)
        self.env_rewards = np.zeros(shape, np.float32)
        self.terminated = np.zeros(shape, bool)
        self.truncated = np.zeros(shape, bool)
        self.final_values = np.zeros(shape, np.float32)
        self.pos = 0

    _ARRAYS = ("raw_actions", "actions", "log_probs", "values", "rewards", "env_rewards", "terminated",
               "truncated", "final_values")

    @property
    def full(self) -> bool:
        return self.pos >= self.steps

    def add(self, obs: Mapping[str, np.ndarray], raw_actions, actions, log_probs, values, rewards, env_rewards,
            terminated, truncated, final_values) -> None:
        """One vector step (arrays with a leading n_envs axis)."""
        if self.full:
            raise RuntimeError("rollout buffer is full")
        t = self.pos
        for k in self.keys:
            self.obs[k][t] = obs[k]
        for name, value in zip(self._ARRAYS, (raw_actions, actions, log_probs, values, rewards, env_rewards,
                                              terminated, truncated, final_values)):
            getattr(self, name)[t] = value
        self.pos += 1

    def next_values(self, last_values: np.ndarray) -> np.ndarray:
        """V of the state after each step within its episode (see compute_gae)."""
        nxt = np.concatenate([self.values[1:], np.asarray(last_values, np.float32)[None]], axis=0)
        return np.where(self.truncated, self.final_values, nxt)

    def flat(self, name: str) -> np.ndarray:
        """(T * n, ...) view of an array (obs keys as "obs:<key>")."""
        arr = self.obs[name[4:]] if name.startswith("obs:") else getattr(self, name)
        return arr.reshape((-1,) + arr.shape[2:])

    def reset(self) -> None:
        self.pos = 0

    def state_dict(self) -> dict[str, Any]:
        """The filled part as CPU tensors (copies; an empty numpy array would not load under
        weights_only, an empty tensor does)."""
        p = self.pos

        def t(a: np.ndarray) -> torch.Tensor:
            return torch.from_numpy(a[:p].copy())

        return {"pos": p, "obs": {k: t(v) for k, v in self.obs.items()},
                **{name: t(getattr(self, name)) for name in self._ARRAYS}}

    def load_state_dict(self, sd: Mapping[str, Any]) -> None:
        p = int(sd["pos"])
        if p > self.steps or set(sd["obs"]) != set(self.keys):
            raise UserInputError("checkpoint: its rollout does not fit this run's ppo settings")
        for k in self.keys:
            self.obs[k][:p] = np.asarray(sd["obs"][k])
        for name in self._ARRAYS:
            getattr(self, name)[:p] = np.asarray(sd[name])
        self.pos = p
