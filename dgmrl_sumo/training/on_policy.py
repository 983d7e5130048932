"""The on-policy trainer (family "ppo"): PPO, and GAIL when `gail.enabled` is true.

It shares the run machinery of training.base.BaseTrainer (run folder, seeding, vector env,
training_log.csv, TensorBoard, best.pt by the mean return of the last window episodes, checkpoints
with counters, RNGs and the env replay state) and adds its loop: collect `ppo.rollout_steps`
steps per env with the current policy, then one PPO update (GAIL: first the discriminator update,
then its rewards replace the env's; see dgmrl_sumo.agents.gail).

Rewards. PPO learns from the env reward plus the speed bonus (env.speed_bonus x speed / 10 m/s, added
by the env workers: envs.wrappers.SpeedBonus); GAIL from r_D + speed bonus + gail.env_reward_coef x
env reward (coef 0: pure imitation). training_log.csv always records the env reward plus the speed
bonus, as for every method.

Checkpoints. The periodic last.pt is written right after an update (the rollout is empty then);
the final last.pt also holds the rollout in progress, so a resumed run continues mid-rollout exactly.
GAIL runs copy their demonstrations into the run folder (demos_expert.npz), as sac_kl runs copy
their prior, so a resumed run trains against the same expert pairs.
"""
from __future__ import annotations

import shutil
from typing import Any

import numpy as np
import torch

from dgmrl_sumo.agents.common import obs_spec
from dgmrl_sumo.agents.factory import build_agent
from dgmrl_sumo.agents.gail import GAILConfig, GAILDiscriminator
from dgmrl_sumo.buffers.demos import load_demos
from dgmrl_sumo.buffers.ppo_rollout import RolloutBuffer, compute_gae
from dgmrl_sumo.envs.spec import ACTION_DIM, env_kwargs_of
from dgmrl_sumo.models import EncoderConfig
from dgmrl_sumo.training import prior_pipeline
from dgmrl_sumo.training.base import BaseTrainer

DEMOS_FILE = "demos_expert.npz"


class PPOTrainer(BaseTrainer):
    """One training run of the ppo family (PPO, GAIL)."""

    RESUME_KEY = "rollout"

    def _build(self) -> None:
        c = self.config
        space = self.venv.single_observation_space
        self.agent = build_agent(c, space, None, self.device)
        gail_cfg = GAILConfig.from_dict(c["gail"], seed=int(c["seed"]))
        self.gail = self._build_gail(space, gail_cfg) if gail_cfg.enabled else None
        keys = set(self.agent.obs_keys) | (set(self.gail.obs_keys) if self.gail else set())
        self.rollout = RolloutBuffer(self.agent.cfg.rollout_steps, c["n_envs"], obs_spec(space),
                                     tuple(sorted(keys)), ACTION_DIM)

    def _build_gail(self, space, cfg: GAILConfig):
        c = self.config
        run_demos = self.run_dir / DEMOS_FILE
        if not run_demos.is_file():
            with prior_pipeline.scenario_lock(c["scenario"]):
                path = prior_pipeline.ensure_demos(c["scenario"], cfg.demo_episodes, env_kwargs_of(c),
                                                   seed=c["seed"], progress=self.progress)
            shutil.copyfile(path, run_demos)
        disc = GAILDiscriminator(space, ACTION_DIM, EncoderConfig.from_dict(c["encoder"]), cfg, device=self.device)
        data = load_demos(run_demos, episodes=cfg.demo_episodes)
        disc.set_expert({k: data[k] for k in (*disc.obs_keys, "actions")})
        return disc

    def _train_state(self, full: bool) -> dict[str, Any]:
        state: dict[str, Any] = {"agent": self.agent.state_dict()}
        if self.gail is not None:
            state["discriminator"] = self.gail.state_dict()
        if full:
            state["rollout"] = self.rollout.state_dict()
        return state

    def _load_train_state(self, ck: dict) -> None:
        self.agent.load_state_dict(ck["agent"])
        if self.gail is not None:
            self.gail.load_state_dict(ck["discriminator"])
        self.rollout.load_state_dict(ck["rollout"])

    def _loop(self, total: int, bar) -> None:
        n = self.config["n_envs"]
        # Acting on n_envs observations is tiny: on one thread it costs ~1 ms, on two a busy
        # 2-core CPU spends ~20 ms in thread hand-offs per forward. Updates use torch_threads.
        torch.set_num_threads(1)
        while self.step < total:
            raw, log_probs, values = self.agent.sample(self.obs)
            actions = np.clip(raw, -1.0, 1.0)
            self.venv.step_async(actions)
            next_obs, rewards, terms, truncs, infos = self.venv.step_wait()
            env_rewards = task_rewards(rewards, infos)
            final_values = np.zeros(n, np.float32)
            cut = truncs & ~terms
            if cut.any():  # a time-out (or a restarted worker) bootstraps from its last observation
                last = self.final_observations(next_obs, cut, infos)
                final_values[cut] = self.agent.value({k: v[cut] for k, v in last.items()})
            self.rollout.add(self.obs, raw, actions, log_probs, values, rewards, env_rewards, terms, cut,
                             final_values)
            self._record_step(actions, rewards, terms | truncs, infos, next_obs, bar)
            if self.rollout.full:
                torch.set_num_threads(int(self.config["torch_threads"]))
                self._update()
                torch.set_num_threads(1)
                self._maybe_validate()  # the policy changes only here: each evaluation is of an update's result
                self._maybe_checkpoint()
        torch.set_num_threads(int(self.config["torch_threads"]))

    def _update(self) -> None:
        r, cfg = self.rollout, self.agent.cfg
        stats: dict[str, float] = {}
        rewards = r.rewards
        if self.gail is not None:
            obs = {k: r.flat(f"obs:{k}") for k in self.gail.obs_keys}
            actions = r.flat("actions")
            stats.update(self.gail.update(obs, actions, self.rng))
            r_disc = self.gail.reward(obs, actions).reshape(r.rewards.shape)
            stats["gail_reward"] = float(r_disc.mean())
            rewards = r_disc + (r.rewards - r.env_rewards) + self.gail.cfg.env_reward_coef * r.env_rewards
        last_values = self.agent.value(self.obs)
        adv, ret = compute_gae(rewards, r.values, r.next_values(last_values), r.terminated, r.truncated,
                               cfg.gamma, cfg.gae_lambda)
        stats.update(self.agent.update({k: r.flat(f"obs:{k}") for k in self.agent.obs_keys}, r.flat("raw_actions"),
                                       r.flat("log_probs"), adv.reshape(-1), ret.reshape(-1), self.rng))
        stats["value_mean"] = float(r.values.mean())
        for k, v in stats.items():
            self.writer.add_scalar(f"train/{k}", v, self.step)
        r.reset()


def task_rewards(rewards: np.ndarray, infos: dict) -> np.ndarray:
    """The env's own rewards of a vector step: without the speed bonus (SpeedBonus's info["task_reward"])."""
    return np.array([info.get("task_reward", r) for r, info in zip(rewards, infos["infos"])], np.float32)
