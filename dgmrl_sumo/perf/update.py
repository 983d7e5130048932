"""Update-throughput measurement of SACKL on synthetic observations (for bench-train / perf)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from dgmrl_sumo.agents.common import obs_spec
from dgmrl_sumo.agents.prior import ExpertPrior, PriorConfig
from dgmrl_sumo.agents.sac_kl import PRIOR_MEAN, PRIOR_STD, SACKL, SACKLConfig
from dgmrl_sumo.buffers.replay import Batch
from dgmrl_sumo.core.device import resolve_device
from dgmrl_sumo.models import EncoderConfig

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
                  actions=torch.rand(batch_size, 2, device=device) * 2 - 1,
                  rewards=torch.zeros(batch_size, device=device),
                  next_obs=tensors(random_obs(spec, batch_size, rng)),
                  dones=torch.zeros(batch_size, device=device))
    if prior is not None:
        mean, std = prior.distribution(batch.obs)
        batch.extras = {PRIOR_MEAN: mean, PRIOR_STD: std}
    return batch


def benchmark_updates(encoder_cfg: EncoderConfig, obs_space: Any = None, batch_size: int = 32,
                      n_updates: int = 20, prior_k: int | None = 5, cache_prior: bool = True,
                      cfg: SACKLConfig | None = None, device: str = "cpu",
                      repeats: int = 3, seed: int = 0) -> dict[str, Any]:
    """Updates per second of one SACKL configuration on a fixed random batch.

    ``prior_k=None`` measures plain SAC. The best of ``repeats`` windows of ``n_updates`` is
    reported (other processes on the machine only ever slow a window down).
    """
    dev = resolve_device(device)
    spec = obs_spec(obs_space or DEFAULT_SPACE)
    rng = np.random.default_rng(seed)
    prior = (ExpertPrior(spec, 2, encoder_cfg, PriorConfig(members=prior_k), dev)
             if prior_k else None)
    agent = SACKL(spec, 2, encoder_cfg, cfg or SACKLConfig(batch_size=batch_size), prior, dev)
    batch = random_batch(spec, batch_size, rng, dev, prior if cache_prior else None)

    best = best_seconds(lambda: agent.update(batch), n_updates, repeats, sync_of(dev), warmup=3)
    return {"updates_per_s": 1.0 / best, "ms_per_update": best * 1e3, "batch_size": batch_size,
            "device": str(dev), "threads": torch.get_num_threads(),
            "encoder": encoder_cfg.to_dict(), "prior_k": prior_k,
            "prior_cached": bool(prior is not None and cache_prior)}
