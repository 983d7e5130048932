"""Update-throughput measurement of SACKL on synthetic observations (for bench-train / perf), of the
agent and prior a method's resolved config builds, as `make train` builds them."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from dgmrl_sumo.agents.common import obs_spec
from dgmrl_sumo.agents.factory import build_agent, family_of
from dgmrl_sumo.agents.prior import ExpertPrior
from dgmrl_sumo.agents.sac_kl import PRIOR_MEAN, PRIOR_STD, SACKL
from dgmrl_sumo.buffers.replay import Batch
from dgmrl_sumo.core.config import load_config
from dgmrl_sumo.core.device import resolve_device
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.envs.spec import ACTION_DIM
from dgmrl_sumo.training.prior_pipeline import prior_config, prior_encoder_config

DEFAULT_SPACE = {
    "bev": ((9, 80, 80), np.uint8),
    "node_features": ((7, 10, 8), np.float32),
    "adjacency": ((7, 10, 10), np.float32),
    "node_mask": ((7, 10), np.float32),
}


def random_obs(spec: Any, n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """A batch of plausible random observations (about 60% real nodes) for ``spec``."""
    spec = obs_spec(spec)
    out = {}
    mask = None
    if "node_mask" in spec:
        mask = (rng.random((n, *spec["node_mask"][0])) < 0.6).astype(np.float32)
        mask[..., 0] = 1.0
        out["node_mask"] = mask
    for k, (shape, dtype) in spec.items():
        if k == "node_mask":
            continue
        if np.dtype(dtype) == np.uint8:
            out[k] = rng.integers(0, 256, (n, *shape), dtype=np.uint8)
        else:
            x = rng.random((n, *shape), dtype=np.float32)
            if mask is not None and k == "node_features":
                x *= mask[..., None]
            if mask is not None and k == "adjacency":
                x *= mask[..., None] * mask[..., None, :]
            out[k] = x.astype(dtype)
    return out


def best_seconds(fn: Callable[[], Any], calls: int, repeats: int, sync: Callable[[], None], warmup: int = 1) -> float:
    """The best of `repeats` windows of `calls` calls, per call, after `warmup` calls (other
    processes only ever slow a window down)."""
    for _ in range(warmup):
        fn()
    sync()
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        sync()
        best = min(best, (time.perf_counter() - t0) / calls)
    return best


def sync_of(dev: torch.device) -> Callable[[], None]:
    """What waits for the device to finish queued work (nothing on the CPU)."""
    return (lambda: torch.cuda.synchronize(dev)) if dev.type == "cuda" else (lambda: None)


def random_batch(spec: Any, batch_size: int, rng: np.random.Generator, device: torch.device,
                 prior: ExpertPrior | None = None) -> Batch:
    """A replay batch of random observations on `device`; with a prior, its outputs cached as the
    trainer's replay buffer caches them."""
    def tensors(d):
        return {k: torch.from_numpy(v).to(device) for k, v in d.items()}

    batch = Batch(obs=tensors(random_obs(spec, batch_size, rng)),
                  actions=torch.rand(batch_size, ACTION_DIM, device=device) * 2 - 1,
                  rewards=torch.zeros(batch_size, device=device),
                  next_obs=tensors(random_obs(spec, batch_size, rng)),
                  dones=torch.zeros(batch_size, device=device))
    if prior is not None:
        mean, std = prior.distribution(batch.obs)
        batch.extras = {PRIOR_MEAN: mean, PRIOR_STD: std}
    return batch


def config_agent(config: dict, spec: Any, device: torch.device, prior_members: int | None = None) -> SACKL:
    """The untrained SACKL agent of a resolved sac_kl config, with a randomly initialised prior of the
    config's `prior:` settings where it uses one (`prior_members`: fewer members than those)."""
    family = family_of(config)
    if family.agent_class is not SACKL:
        raise UserInputError(f"{config['method']}: not a sac_kl-family method (ppo and gail update on rollouts)")
    prior = None
    if family.uses_prior(config):
        settings = prior_config(config)
        if prior_members:
            settings = dataclasses.replace(settings, members=int(prior_members))
        prior = ExpertPrior(spec, ACTION_DIM, prior_encoder_config(config), settings, device)
    return build_agent(config, spec, prior, device)


def benchmark_updates(method: str = "dgmrl", overrides: dict | None = None, obs_space: Any = None,
                      batch_size: int = 32, n_updates: int = 20, prior_members: int | None = None,
                      cache_prior: bool = True, device: str = "cpu", repeats: int = 3, seed: int = 0) -> dict[str, Any]:
    """Updates per second of a sac_kl method (its resolved config, `overrides` on top) on a fixed
    random batch; the prior's outputs cached in the batch as the replay buffer caches them, unless
    ``cache_prior`` is false. The best of ``repeats`` windows of ``n_updates`` is reported (other
    processes on the machine only ever slow a window down)."""
    dev = resolve_device(device)
    spec = obs_spec(obs_space or DEFAULT_SPACE)
    config = load_config(method, {**(overrides or {}), "sac": {**(overrides or {}).get("sac", {}), "batch_size": batch_size}})
    agent = config_agent(config, spec, dev, prior_members)
    batch = random_batch(spec, batch_size, np.random.default_rng(seed), dev, agent.prior if cache_prior else None)
    best = best_seconds(lambda: agent.update(batch), n_updates, repeats, sync_of(dev), warmup=3)
    return {"updates_per_s": 1.0 / best, "ms_per_update": best * 1e3, "batch_size": batch_size,
            "device": str(dev), "threads": torch.get_num_threads(), "method": method,
            "encoder": agent.encoder_cfg.to_dict(), "prior_members": len(agent.prior.members) if agent.prior else None,
            "prior_cached": bool(agent.prior is not None and cache_prior)}
