"""The off-policy trainer: DGMRL, EPRL and SAC (family sac_kl) on a replay buffer."""
from __future__ import annotations

import shutil
from typing import Any

import numpy as np

from dgmrl_sumo.agents.factory import build_agent
from dgmrl_sumo.agents.prior import ExpertPrior
from dgmrl_sumo.buffers.replay import ReplayBuffer
from dgmrl_sumo.training.artifacts import ensure_prior
from dgmrl_sumo.training.base import BaseTrainer


class Trainer(BaseTrainer):
    """One training run of the sac_kl family."""

    RESUME_KEY = "buffer"

    def learner_acts_from(self) -> int:
        return int(self.config["sac"]["warmup_steps"])

    def _build(self) -> None:
        c = self.config
        prior = None
        if c["sac"]["use_prior"]:
            run_prior = self.run_dir / "prior.pt"
            if run_prior.is_file():
                prior = ExpertPrior.load(run_prior, device=self.device)
            else:
                prior, path, _ = ensure_prior(c, device=self.device, progress=self.progress)
                shutil.copyfile(path, run_prior)
        self.agent = build_agent(c, self.venv.single_observation_space, prior, self.device)
        if c.get("compile", False):  # absent in the config.yaml of runs from before the key
            self.agent.compile()
        extras = self.agent.buffer_extras()
        # the frozen prior's mean/std per frame, computed by the buffer in batched chunks
        self.buffer = ReplayBuffer(c["sac"]["buffer_size"], self.venv.single_observation_space, 2,
                                   n_envs=c["n_envs"], extras=extras,
                                   extras_fn=self.agent.prior_stats if extras else None)

    def _train_state(self, full: bool) -> dict[str, Any]:
        state = {"agent": self.agent.state_dict()}
        if full:
            state["buffer"] = self.buffer.state_dict(as_tensors=True)  # zero copy; never an empty numpy array
        return state

    def _load_train_state(self, ck: dict) -> None:
        self.agent.load_state_dict(ck["agent"])
        self.buffer.load_state_dict(ck["buffer"])

    def _actions(self) -> np.ndarray:
        if self.step < self.config["sac"]["warmup_steps"]:
            return self.rng.uniform(-1.0, 1.0, (self.config["n_envs"], 2)).astype(np.float32)
        return self.agent.act(self.obs, deterministic=False)

    def _learn(self, n_env_steps: int) -> dict[str, float]:
        c = self.config["sac"]
        if self.step < c["warmup_steps"] or len(self.buffer) < c["batch_size"]:
            return {}
        losses: dict[str, float] = {}
        for _ in range(int(c["updates_per_step"]) * n_env_steps):
            losses = self.agent.update(self.buffer.sample(c["batch_size"], self.rng))
        return losses

    def _loop(self, total: int, bar) -> None:
        n = self.config["n_envs"]
        losses: dict[str, float] = {}
        while self.step < total:
            actions = self._actions()
            self.venv.step_async(actions)
            losses = self._learn(n) or losses  # the workers step SUMO meanwhile
            next_obs, rewards, terms, truncs, infos = self.venv.step_wait()
            rewards = self.shaped_rewards(next_obs, rewards)
            done = terms | truncs
            real_next = self.final_observations(next_obs, done, infos)
            self.buffer.add(self.obs, actions, rewards, real_next, terms, truncs)
            self._record_step(actions, rewards, done, infos, next_obs, bar)
            if losses and self.step % 1000 < n:
                for k, v in losses.items():
                    self.writer.add_scalar(f"train/{k}", v, self.step)
            self._maybe_checkpoint()
