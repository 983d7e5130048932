"""Trained policies as drivers: load a run's checkpoint and act deterministically."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import display


def env_kwargs_of(config: dict) -> dict[str, Any]:
    """Env options a policy was trained with (graph size, radius, tau, density)."""
    env = config.get("env", {})
    kwargs = {k: env[k] for k in ("n_nodes", "radius", "tau") if k in env}
    if env.get("density"):
        kwargs["density"] = env["density"]
    return kwargs


class AgentPolicy:
    """A learned agent behind the reference-driver interface (deterministic actions)."""

    def __init__(self, agent, config: dict, source: Path) -> None:
        self.agent = agent
        self.config = config
        self.source = source
        self.env_kwargs = env_kwargs_of(config)

    def reset(self, seed: int) -> None:
        pass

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


def checkpoint_of_run(run: str | Path) -> Path:
    """A run folder's best.pt (last.pt if no best yet)."""
    run = Path(run)
    for name in ("best.pt", "last.pt"):
        path = run / "checkpoints" / name
        if path.is_file():
            return path
    raise UserInputError(f"{display(run)}: no checkpoints/best.pt or last.pt (is it a training run folder?)")


def load_policy(run: str | Path | None = None, checkpoint: str | Path | None = None,
                prior: str | Path | None = None, device: str = "cpu"):
    """A policy from a run folder, a checkpoint file, or a prior file."""
    from dgmrl_sumo.agents.common import load_checkpoint

    if prior is not None:
        from dgmrl_sumo.agents.prior import ExpertPrior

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
    try:
        return AgentPolicy(_agent_of(ck, checkpoint.parent.parent, device), ck["config"], checkpoint)
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:  # e.g. weights that do not fit the config
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise UserInputError(f"{display(checkpoint)}: its networks do not match its config ({reason[:160]})") from None


def _agent_of(ck: dict, run_dir: Path, device: str):
    """The agent a training checkpoint describes, with its weights, in eval mode."""
    config = ck["config"]
    if config.get("family") == "ppo":
        from dgmrl_sumo.agents.ppo import load_ppo_agent

        return load_ppo_agent(ck, device)
    from dgmrl_sumo.agents.common import plain_to_spec
    from dgmrl_sumo.train import build_agent

    prior_obj = None
    if config["sac"]["use_prior"]:
        from dgmrl_sumo.agents.prior import ExpertPrior

        prior_file = run_dir / "prior.pt"
        if not prior_file.is_file():
            raise UserInputError(f"{display(prior_file)}: the run's expert prior is missing")
        prior_obj = ExpertPrior.load(prior_file, device=device)
    agent = build_agent(config, plain_to_spec(ck["agent"]["obs_spec"]), prior_obj, device)
    agent.load_state_dict(ck["agent"])
    agent.eval()
    return agent


def export_run(run: str | Path, out: str | Path, checkpoint: str = "best.pt") -> Path:
    """Copy a run's config, log, prior and a checkpoint to `out`, without optimiser moments.

    The result is a small run folder that `evaluate`, `bench` and `render --run` accept (it cannot be
    resumed: the replay buffer and Adam moments are left out).
    """
    import shutil

    from dgmrl_sumo.agents.common import atomic_torch_save, load_checkpoint

    run, out = Path(run), Path(out)
    source = run / "checkpoints" / checkpoint
    if not source.is_file():
        raise UserInputError(f"{display(source)}: no such checkpoint")
    ck = load_checkpoint(source)
    agent_sd = dict(ck["agent"])
    for key in ("critic_opt", "actor_opt", "alpha_opt"):
        if isinstance(agent_sd.get(key), dict):
            agent_sd[key] = {**agent_sd[key], "state": {}}
    slim = {k: v for k, v in ck.items() if k in ("format", "config", "step", "episodes", "best_score")}
    slim["agent"] = agent_sd
    (out / "checkpoints").mkdir(parents=True, exist_ok=True)
    for name in ("config.yaml", "training_log.csv", "prior.pt"):
        src, dst = run / name, out / name
        if src.is_file() and not (dst.exists() and dst.samefile(src)):  # out may be run itself
            shutil.copyfile(src, dst)
    atomic_torch_save(slim, out / "checkpoints" / checkpoint)
    return out
