"""Trained policies as drivers: load a run's checkpoint and act deterministically."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from dgmrl_sumo.agents.common import load_checkpoint
from dgmrl_sumo.agents.factory import acts_on_prior, load_agent
from dgmrl_sumo.agents.prior import ExpertPrior
from dgmrl_sumo.agents.run_files import checkpoint_of_run
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import display
from dgmrl_sumo.envs.spec import decision_kwargs_of, env_kwargs_of


class AgentPolicy:
    """A learned agent behind the reference-driver interface (deterministic actions)."""

    def __init__(self, agent, config: dict, source: Path) -> None:
        self.agent = agent
        self.config = config
        self.source = source
        # the observation it was trained on: runs of methods that read no BEV drew none
        self.env_kwargs = {**env_kwargs_of(config), **decision_kwargs_of(config), "obs_keys": tuple(agent.spec)}

    def reset(self, seed: int) -> None:
        if hasattr(self.agent, "reset"):  # an agent that keeps state within an episode (the gate's held option)
            self.agent.reset()

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return self.agent.act(obs, deterministic=True)


class PriorPolicy:
    """The expert prior itself driving (its mixture mean)."""

    def __init__(self, prior, env_kwargs: dict | None = None) -> None:
        self.prior = prior
        self.env_kwargs = dict(env_kwargs or {})

    def reset(self, seed: int) -> None:
        pass

    def act(self, obs):
        return np.asarray(self.prior.act(obs, deterministic=True), dtype=np.float32)


def load_policy(run: str | Path | None = None, checkpoint: str | Path | None = None,
                prior: str | Path | None = None, device: str = "cpu"):
    """A policy from a run folder, a checkpoint file, or a prior file."""
    if prior is not None:
        return PriorPolicy(ExpertPrior.load(prior, device=device))
    if checkpoint is None:
        if run is None:
            raise UserInputError("policy: give a run folder or a checkpoint")
        checkpoint = checkpoint_of_run(run)
    checkpoint = Path(checkpoint)
    if not checkpoint.is_file():
        raise UserInputError(f"{display(checkpoint)}: no such checkpoint")
    ck = load_checkpoint(checkpoint)
    if not isinstance(ck, dict) or "config" not in ck or "agent" not in ck:
        raise UserInputError(f"{display(checkpoint)}: not a dgmrl_sumo training checkpoint")
    prior_of_run = None
    if acts_on_prior(ck["config"]):  # run/checkpoints/<name>.pt acts on run/prior.pt
        prior_path = checkpoint.parent.parent / "prior.pt"
        if not prior_path.is_file():
            raise UserInputError(f"{display(prior_path)}: missing; the policy of {display(checkpoint)} acts on its expert prior")
        prior_of_run = ExpertPrior.load(prior_path, device=device)
    try:
        return AgentPolicy(load_agent(ck, device, prior_of_run), ck["config"], checkpoint)
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:  # e.g. weights that do not fit the config
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise UserInputError(f"{display(checkpoint)}: its networks do not match its config ({reason[:160]})") from None


