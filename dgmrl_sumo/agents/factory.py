"""The method families, registered once: which agent class a config builds, with which settings
block, whether it learns off-policy and whether it reads the expert prior.

A method is a file experiments/<method>.yaml whose `family:` names an entry of FAMILIES; the
trainer of each family is registered beside it in training.launch.TRAINERS (trainers sit in a
higher layer). Everything else asks this module: build_agent, obs_keys_of, load_agent.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import torch

from dgmrl_sumo.agents.gate import FOLLOW_ACTIONS, FOLLOW_AUTO, GateAgent, GateConfig, check_gate_run
from dgmrl_sumo.agents.ppo import PPOAgent, PPOConfig
from dgmrl_sumo.agents.sac_kl import SACKL, SACKLConfig
from dgmrl_sumo.core.config_section import ConfigSection
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.envs.spec import ACTION_DIM, OBS_KEYS
from dgmrl_sumo.models import EncoderConfig
from dgmrl_sumo.scenarios.catalogue import get_scenario


@dataclass(frozen=True)
class Family:
    """One training family: its agent class, its settings block (``settings.SECTION``), how a
    config builds the agent (``build(config, obs_space, prior, device)``) and whether a config of it
    uses the expert prior, and whether its policy acts on that prior (so that acting needs the
    run's prior.pt). ``off_policy``: a replay buffer, filled by `warmup_steps` of warm-up actions
    before the first update."""

    agent_class: type
    settings: type[ConfigSection]
    build: Callable[[dict, Any, Any, Any], Any]
    uses_prior: Callable[[dict], bool]
    off_policy: bool
    acts_on_prior: Callable[[dict], bool] = lambda config: False
    check_run: Callable[[dict], None] = lambda config: None  # run settings outside its block it cannot honour

    def settings_of(self, config: dict) -> ConfigSection:
        """The config's settings block of this family, checked (the run's seed filled in), and the
        run settings outside it that the family cannot honour."""
        self.check_run(config)
        return self.settings.from_dict(config[self.settings.SECTION], seed=int(config["seed"]))


def _build_sac_kl(config: dict, obs_space, prior, device):
    cfg = SACKLConfig.from_dict(config["sac"], seed=int(config["seed"]))
    return SACKL(obs_space, ACTION_DIM, EncoderConfig.from_dict(config["encoder"]), cfg,
                 prior=prior if cfg.use_prior else None, device=device)


def _build_ppo(config: dict, obs_space, prior, device):
    return PPOAgent(obs_space, ACTION_DIM, EncoderConfig.from_dict(config["encoder"]),
                    PPOConfig.from_dict(config["ppo"], seed=int(config["seed"])), device)


def _build_gate(config: dict, obs_space, prior, device):
    """The untrained gate over `prior` (it follows the prior everywhere; with `gate.follow_action:
    auto`, which a training run resolves on validation traffic, by the mixture mean until then)."""
    if prior is None:
        raise UserInputError("gate: acts on the scenario's expert prior; build it with one")
    cfg = GateConfig.from_dict(config["gate"], seed=int(config["seed"]))
    if cfg.follow_action == FOLLOW_AUTO:
        cfg = replace(cfg, follow_action=FOLLOW_ACTIONS[0])
    return GateAgent.over(prior, cfg, episode_steps_of(config))


FAMILIES: dict[str, Family] = {
    # DGMRL, EPRL, SAC-LSTM and the ablations: SAC with a KL to the expert prior (or entropy)
    "sac_kl": Family(SACKL, SACKLConfig, _build_sac_kl, lambda c: bool(c["sac"]["use_prior"]), off_policy=True,
                     acts_on_prior=lambda c: bool(c["sac"]["use_prior"]) and bool(c["sac"].get("residual"))),
    # PPO, and GAIL (its discriminator: training.on_policy, when gail.enabled)
    "ppo": Family(PPOAgent, PPOConfig, _build_ppo, lambda c: False, off_policy=False),
    # a gate over the expert prior: every gate.hold steps follow it or override it (agents.gate)
    "gate": Family(GateAgent, GateConfig, _build_gate, lambda c: True, off_policy=True, acts_on_prior=lambda c: True,
                   check_run=check_gate_run),
}


def episode_steps_of(config: dict) -> int:
    """The step cap of a config's training episodes: env.max_steps, else the scenario's."""
    return int(config.get("env", {}).get("max_steps") or get_scenario(config["scenario"]).max_steps)


def family_of(config: dict) -> Family:
    """The family of a resolved config (its `family:`)."""
    name = config.get("family")
    if name not in FAMILIES:
        raise UserInputError(f"family: unknown value {name!r} (choose from {', '.join(FAMILIES)})")
    return FAMILIES[name]


def build_agent(config: dict, obs_space, prior, device: str | torch.device):
    """The untrained agent of a config (`prior`: the fitted expert prior when the family uses one)."""
    return family_of(config).build(config, obs_space, prior, device)


def obs_keys_of(config: dict) -> tuple[str, ...]:
    """The observation keys a run of this config reads: its encoder's, its prior's (KL methods) and
    the ego speed for the speed bonus; the env builds only these."""
    keys = set(EncoderConfig.from_dict(config["encoder"]).obs_keys)
    if family_of(config).uses_prior(config):
        prior = config["prior"]
        keys |= set(EncoderConfig.from_dict(prior["encoder"]).obs_keys)
        keys |= {"node_features"} if prior.get("mean_head") == "residual" else set()
    if config["env"].get("speed_bonus"):
        keys.add("node_features")
    return tuple(k for k in OBS_KEYS if k in keys)


def acts_on_prior(config: dict) -> bool:
    """Whether a run's policy reads the expert prior when it acts (sac.residual: the prior's action
    plus a learnt correction; a gate: the prior drives wherever it is not overridden), so that
    loading it for acting needs the run's prior.pt."""
    return family_of(config).acts_on_prior(config)


def load_agent(ck: dict, device: str | torch.device = "cpu", prior=None):
    """The agent of a training checkpoint (last.pt, best.pt or a slim export), for acting only: in
    eval mode, without optimisers or critics, and without the expert prior unless it acts on it
    (``prior``: the run's, for a policy that :func:`acts_on_prior`)."""
    agent_class = family_of(ck["config"]).agent_class
    if prior is None:
        return agent_class.from_state_dict(ck["agent"], device=device).eval()
    return agent_class.from_state_dict(ck["agent"], prior=prior, device=device, acting_only=True).eval()
