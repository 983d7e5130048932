"""How close the learner runs to this machine's matrix rate: FLOPs and achieved GFLOP/s of one
update of each method, one prior-fitting step and one acting step, beside an sgemm measured in
the same process (`make perf`, key "roofline").

FLOPs are those of matrix products and convolutions, forward and backward, as
`torch.utils.flop_counter.FlopCounterMode` counts them; element-wise work is not counted, so the
achieved rate is a lower bound on what the arithmetic units do, and the gap to the sgemm rate is
what small matrices, many small ops and Python overhead cost.
"""
from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from dgmrl_sumo.agents.prior import ExpertPrior, PriorConfig
from dgmrl_sumo.agents.sac_kl import SACKL, SACKLConfig
from dgmrl_sumo.core.config import available_algos, load_config
from dgmrl_sumo.core.device import resolve_device
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.models import EncoderConfig
from dgmrl_sumo.perf.update import DEFAULT_SPACE, best_seconds, random_batch, sync_of

METHODS = ("dgmrl", "eprl", "sac_lstm", "dgmrl_gcn", "dgmrl_gcn_gru", "dgmrl_concat")


def _flops(fn: Callable[[], Any]) -> int:
    with FlopCounterMode(display=False) as counter:
        fn()
    return int(counter.get_total_flops())


def _figures(prefix: str, fn: Callable[[], Any], calls: int, repeats: int, sync) -> dict[str, float]:
    flops = _flops(fn)
    seconds = best_seconds(fn, calls, repeats, sync)
    return {f"{prefix}_gflop": round(flops / 1e9, 4), f"{prefix}_ms": round(seconds * 1e3, 3),
            f"{prefix}_gflops_achieved": round(flops / seconds / 1e9, 2)}


def sgemm_gflops(n: int = 1024, device: str = "cpu", repeats: int = 5) -> float:
    """GFLOP/s of an n x n fp32 matrix product (2 n^3 FLOPs) on `device`, best of `repeats`."""
    dev = resolve_device(device)
    a, b = torch.randn(n, n, device=dev), torch.randn(n, n, device=dev)
    seconds = best_seconds(lambda: a @ b, calls=5, repeats=repeats, sync=sync_of(dev))
    return round(2 * n**3 / seconds / 1e9, 1)


def method_agent(method: str, device: torch.device, batch_size: int, prior_members: int):
    """A SACKL agent of a method's encoder and `sac:` settings (prior on a cached batch) and a batch."""
    config = load_config(method)
    encoder = EncoderConfig.from_dict(config["encoder"])
    cfg = SACKLConfig.from_dict({**config["sac"], "batch_size": batch_size})
    spec = DEFAULT_SPACE
    rng = np.random.default_rng(0)
    prior = (ExpertPrior(spec, 2, EncoderConfig.from_dict(config["prior"]["encoder"]),
                         PriorConfig(members=prior_members), device) if cfg.use_prior else None)
    agent = SACKL(spec, 2, encoder, cfg, prior, device)
    return agent, random_batch(spec, batch_size, rng, device, prior)


def roofline(methods: tuple[str, ...] = METHODS, device: str = "cpu", batch_size: int = 32,
             prior_members: int = 5, calls: int = 10, repeats: int = 3) -> dict[str, Any]:
    """Per method: update FLOPs, time and achieved rate (and each as a fraction of the sgemm rate);
    the same for one prior-fitting step (batch 64, one member) and one acting step (batch 1) of
    DGMRL's policy and of its K-member prior."""
    dev = resolve_device(device)
    sync = sync_of(dev)
    peak = sgemm_gflops(device=str(dev))
    out: dict[str, Any] = {"device": str(dev), "threads": torch.get_num_threads(), "batch_size": batch_size,
                           "sgemm_gflops": peak, "methods": {}}
    for method in methods:
        agent, batch = method_agent(method, dev, batch_size, prior_members)
        row = _figures("update", lambda agent=agent, batch=batch: agent.update(batch), calls, repeats, sync)
        row["update_fraction_of_sgemm"] = round(row["update_gflops_achieved"] / peak, 3)
        out["methods"][method] = row
    agent, batch = method_agent("dgmrl", dev, 64, prior_members)
    prior = agent.prior
    member = prior.members[0].train().requires_grad_(True)  # SACKL froze the prior
    opt = torch.optim.Adam(member.parameters(), lr=prior.cfg.lr)
    obs = {k: batch.obs[k] for k in prior.obs_keys}
    actions, noise = batch.actions, torch.zeros_like(batch.actions)
    out["prior_fit_step"] = _figures("step", lambda: prior.fit_step(member, opt, obs, actions, noise),
                                     calls, repeats, sync)
    one = {k: v[:1].cpu().numpy() for k, v in batch.obs.items()}
    agent.eval()
    prior.eval()
    out["act_policy"] = _figures("act", lambda: agent.act(one, deterministic=True), calls, repeats, sync)
    out["act_prior"] = _figures("act", lambda: prior.act(one, deterministic=True), calls, repeats, sync)
    return out


def main_roofline(args) -> int:
    torch.set_num_threads(args.threads)
    methods = tuple(args.methods or METHODS)
    for method in methods:
        if method not in available_algos():
            raise UserInputError(f"--methods {method}: unknown method (choose from {', '.join(available_algos())})")
        if load_config(method)["family"] != "sac_kl":
            raise UserInputError(f"--methods {method}: not a sac_kl-family method (ppo and gail update on rollouts)")
    print(json.dumps(roofline(methods, device=args.device, batch_size=args.batch_size)))
    return 0
