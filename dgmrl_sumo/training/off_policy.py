"""The off-policy trainer of the sac_kl family (DGMRL, EPRL, SAC-LSTM) on a replay buffer."""
from __future__ import annotations

import shutil
from typing import Any

import numpy as np
from tqdm import tqdm

from dgmrl_sumo.agents.factory import build_agent
from dgmrl_sumo.agents.prior import ExpertPrior
from dgmrl_sumo.agents.sac_kl import SACKLConfig
from dgmrl_sumo.buffers.demos import DemoStates, concat_datasets
from dgmrl_sumo.buffers.replay import ReplayBuffer
from dgmrl_sumo.envs.spec import ACTION_DIM
from dgmrl_sumo.training.base import BaseTrainer
from dgmrl_sumo.training.prior_pipeline import demonstration_datasets, ensure_prior


class SACKLTrainer(BaseTrainer):
    """One training run of the sac_kl family (its `sac:` block is ``self.sac``)."""

    RESUME_KEY = "buffer"

    def __init__(self, config: dict, *args, **kwargs) -> None:
        super().__init__(config, *args, **kwargs)
        self.sac = SACKLConfig.from_dict(config["sac"], seed=int(config["seed"]))

    def learner_acts_from(self) -> int:
        return int(self.sac.warmup_steps)

    def _build(self) -> None:
        c = self.config
        prior = None
        if self.sac.use_prior:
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
        self.buffer = ReplayBuffer(self.sac.buffer_size, self.venv.single_observation_space, ACTION_DIM,
                                   n_envs=c["n_envs"], extras=extras,
                                   extras_fn=self.agent.prior_stats if extras else None,
                                   n_step=int(self.sac.n_step), gamma=self.sac.gamma)
        self.demo_states = self._demo_states() if self.agent.uses_demo_states() else None

    def _demo_states(self) -> DemoStates:
        """The demonstrations the prior learnt from (the expert's clean episodes and, with
        prior.pushed_episodes, the pushed ones whose recovery states matter most off the expert's
        path), with the prior's mean and std per state: for sac.demo_kl and sac.pretrain_states demos."""
        data = concat_datasets(demonstration_datasets(self.config, self.progress))
        chunks = [self.agent.prior_stats({k: data[k][s:s + 256] for k in self.agent.prior.obs_keys})
                  for s in range(0, len(data["actions"]), 256)]
        stats = {k: np.concatenate([ch[k] for ch in chunks]) for k in chunks[0]}
        return DemoStates(data, self.agent.obs_keys, stats)

    def _demo_batch(self, wanted: bool):
        """A batch of demonstration states for the next update, where it reads one (`wanted`)."""
        if not wanted or self.demo_states is None:
            return None
        return self.demo_states.sample(self.sac.batch_size, self.rng)

    def _train_state(self, full: bool) -> dict[str, Any]:
        state = {"agent": self.agent.state_dict()}
        if full:
            state["buffer"] = self.buffer.state_dict(as_tensors=True)  # zero copy; never an empty numpy array
        return state

    def _load_train_state(self, ck: dict) -> None:
        self.agent.load_state_dict(ck["agent"])
        self.buffer.load_state_dict(ck["buffer"])

    def _actions(self) -> np.ndarray:
        """The learner's sampled actions; during the warm-up uniform random ones (EPRL) or, with
        sac.warmup_policy prior, samples of the expert prior (IBRL-style: the buffer starts with
        the prior's driving, its stops included, instead of random crashes)."""
        if self.step < self.sac.warmup_steps:
            if self.sac.warmup_policy == "prior":
                return self.agent.prior.act(self.obs, deterministic=False, generator=self.agent.generator)
            return self.rng.uniform(-1.0, 1.0, (self.config["n_envs"], ACTION_DIM)).astype(np.float32)
        return self.agent.act(self.obs, deterministic=False)

    def _learn(self, n_env_steps: int) -> dict[str, float]:
        sac = self.sac
        if self.step < sac.warmup_steps or len(self.buffer) < sac.batch_size:
            return {}
        losses: dict[str, float] = {}
        if self.agent.n_updates == 0:  # the warm-up's end: start the actor at the prior (sac.pretrain_updates)
            for _ in tqdm(range(int(sac.pretrain_updates)), desc="actor imitates the prior",
                          disable=not self.progress, leave=False):
                losses = self.agent.update(self.buffer.sample(sac.batch_size, self.rng), imitate_prior=True,
                                           demo_states=self._demo_batch(sac.pretrain_states == "demos"))
            if sac.pretrain_updates:
                self.next_eval = min(self.next_eval, self.step)  # validation: the pre-trained actor is a candidate
        for _ in range(int(sac.updates_per_step) * n_env_steps):
            losses = self.agent.update(self.buffer.sample(sac.batch_size, self.rng),
                                       demo_states=self._demo_batch(sac.demo_kl > 0))
        return losses

    def _loop(self, total: int, bar) -> None:
        n = self.config["n_envs"]
        losses: dict[str, float] = {}
        while self.step < total:
            actions = self._actions()
            self.venv.step_async(actions)
            losses = self._learn(n) or losses  # the workers step SUMO meanwhile
            next_obs, rewards, terms, truncs, infos = self.venv.step_wait()
            done = terms | truncs
            real_next = self.final_observations(next_obs, done, infos)  # rewards: shaped by the env (speed bonus)
            self.buffer.add(self.obs, actions, rewards, real_next, terms, truncs)
            self._record_step(actions, rewards, done, infos, next_obs, bar)
            self._maybe_validate()
            if losses and self.step % 1000 < n:
                for k, v in losses.items():
                    self.writer.add_scalar(f"train/{k}", v, self.step)
            self._maybe_checkpoint()
