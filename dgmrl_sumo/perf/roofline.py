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

from dgmrl_sumo.agents.factory import family_of
from dgmrl_sumo.agents.sac_kl import SACKL
from dgmrl_sumo.core.config import available_algos, load_config
from dgmrl_sumo.core.device import resolve_device
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.perf.update import DEFAULT_SPACE, best_seconds, config_agent, random_batch, sync_of
from dgmrl_sumo.training.prior_pipeline import prior_config


def sac_kl_methods() -> tuple[str, ...]:
    """The methods whose agent is SACKL (DGMRL, EPRL, SAC-LSTM, the ablations): those the roofline times."""
    return tuple(m for m in available_algos() if family_of(load_config(m)).agent_class is SACKL)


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
    """The SACKL agent and prior of a method's resolved config (`prior_members` members), and a
    random batch of `batch_size` with the prior's outputs cached."""
    config = load_config(method, {"sac": {"batch_size": batch_size}})
    agent = config_agent(config, DEFAULT_SPACE, device, prior_members)
    return agent, random_batch(DEFAULT_SPACE, batch_size, np.random.default_rng(0), device, agent.prior)


def roofline(methods: tuple[str, ...] | None = None, device: str = "cpu", batch_size: int = 32,
             prior_members: int = 5, calls: int = 10, repeats: int = 3) -> dict[str, Any]:
    """Per method: update FLOPs, time and achieved rate (and each as a fraction of the sgemm rate);
    the same for one prior-fitting step (one member, on a batch of `prior.batch_size`) and one
    acting step (batch 1) of DGMRL's policy and of its K-member prior."""
    dev = resolve_device(device)
    sync = sync_of(dev)
    peak = sgemm_gflops(device=str(dev))
    out: dict[str, Any] = {"device": str(dev), "threads": torch.get_num_threads(), "batch_size": batch_size,
                           "sgemm_gflops": peak, "methods": {}}
    for method in methods or sac_kl_methods():
        agent, batch = method_agent(method, dev, batch_size, prior_members)
        row = _figures("update", lambda agent=agent, batch=batch: agent.update(batch), calls, repeats, sync)
        row["update_fraction_of_sgemm"] = round(row["update_gflops_achieved"] / peak, 3)
        out["methods"][method] = row
    agent, batch = method_agent("dgmrl", dev, prior_config(load_config("dgmrl")).batch_size, prior_members)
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
    methods = tuple(args.methods or sac_kl_methods())
    for method in methods:
        if method not in available_algos():
            raise UserInputError(f"--methods {method}: unknown method (choose from {', '.join(available_algos())})")
        if family_of(load_config(method)).agent_class is not SACKL:
            raise UserInputError(f"--methods {method}: not a sac_kl-family method (ppo and gail update on rollouts)")
    print(json.dumps(roofline(methods, device=args.device, batch_size=args.batch_size,
                              prior_members=args.prior_members, calls=args.calls, repeats=args.repeats)))
    return 0
