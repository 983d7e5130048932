"""Agents from configs and checkpoints: the one place that knows which class a method's config builds."""
from __future__ import annotations

from pathlib import Path

import torch

from dgmrl_sumo.agents.common import plain_to_spec
from dgmrl_sumo.agents.ppo import load_ppo_agent
from dgmrl_sumo.agents.prior import ExpertPrior
from dgmrl_sumo.agents.sac_kl import SACKL, SACKLConfig
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import display
from dgmrl_sumo.envs.spec import OBS_KEYS
from dgmrl_sumo.models import EncoderConfig


def build_agent(config: dict, obs_space, prior, device: str):
    """The SACKL agent of a config (DGMRL, EPRL, SAC-LSTM and the ablations differ only here)."""
    cfg = SACKLConfig.from_dict(config["sac"], seed=int(config["seed"]))
    return SACKL(obs_space, 2, EncoderConfig.from_dict(config["encoder"]), cfg,
                 prior=prior if cfg.use_prior else None, device=device)


def obs_keys_of(config: dict) -> tuple[str, ...]:
    """The observation keys a run of this config reads: its encoder's, its prior's (KL methods) and
    the ego speed for the speed bonus; the env builds only these."""
    keys = set(EncoderConfig.from_dict(config["encoder"]).obs_keys)
    if config["family"] == "sac_kl" and config["sac"]["use_prior"]:
        prior = config["prior"]
        keys |= set(EncoderConfig.from_dict(prior["encoder"]).obs_keys)
        keys |= {"node_features"} if prior.get("mean_head") == "residual" else set()
    if config["env"].get("speed_bonus"):
        keys.add("node_features")
    return tuple(k for k in OBS_KEYS if k in keys)


def load_agent(ck: dict, run_dir: Path, device: str | torch.device = "cpu"):
    """The agent a training checkpoint describes, with its weights, in eval mode."""
    config = ck["config"]
    if config.get("family") == "ppo":
        return load_ppo_agent(ck, device)
    prior_obj = None
    if config["sac"]["use_prior"]:
        prior_file = run_dir / "prior.pt"
        if not prior_file.is_file():
            raise UserInputError(f"{display(prior_file)}: the run's expert prior is missing")
        prior_obj = ExpertPrior.load(prior_file, device=device)
    agent = build_agent(config, plain_to_spec(ck["agent"]["obs_spec"]), prior_obj, device)
    agent.load_state_dict(ck["agent"])
    agent.eval()
    return agent
