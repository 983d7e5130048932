"""Where a DGMRL update's time goes (docs/benchmarks.md): each part timed alone.

    .venv/bin/python experiments/scripts/update_parts.py --threads 1
    .venv/bin/python experiments/scripts/update_parts.py --threads 1 --profile   # the STC-DGNN by op type

Batch 32, full-size random observations, K=5 prior cached in the batch (as the trainer caches it).
One JSON line per part: best of 3 windows of 10 calls, in ms, its GFLOP (matrix products and
convolutions, FlopCounterMode) and GFLOP/s; the first lines are a 1024^3 sgemm and a (2048 x 64) x
(64 x 64) product, the STC-DGNN GRU's size. Pause other work on the machine first.
"""
from __future__ import annotations

import argparse
import json

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from dgmrl_sumo.agents.common import obs_spec
from dgmrl_sumo.core.config import load_config
from dgmrl_sumo.perf.update import DEFAULT_SPACE, best_seconds, config_agent, random_batch


def report(name: str, fn) -> None:
    ms = best_seconds(fn, 10, 3, lambda: None, warmup=2) * 1e3
    with FlopCounterMode(display=False) as counter:
        fn()
    gflop = counter.get_total_flops() / 1e9
    print(json.dumps({"part": name, "ms": round(ms, 2), "gflop": round(gflop, 3),
                      "gflops": round(gflop / ms * 1e3, 1)}), flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--profile", action="store_true", help="also a torch.profiler table of the STC-DGNN")
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    spec = obs_spec(DEFAULT_SPACE)
    agent = config_agent(load_config("dgmrl"), spec, torch.device("cpu"))  # DGMRL as `make train` builds it
    prior = agent.prior
    batch = random_batch(spec, agent.cfg.batch_size, np.random.default_rng(0), torch.device("cpu"), prior)
    obs, encoder = batch.obs, agent.encoder
    graph_in = (obs["node_features"], obs["adjacency"], obs["node_mask"])

    def no_grad(fn):
        def run():
            with torch.no_grad():
                fn()
        return run

    big, rows, weight = torch.randn(1024, 1024), torch.randn(2048, 64), torch.randn(64, 64)
    report("sgemm 1024", lambda: big @ big)
    report("(2048x64)x(64x64)", lambda: rows @ weight)
    report("update", lambda: agent.update(batch))
    report("encoder fwd+bwd", lambda: encoder(obs).sum().backward())
    report("encoder fwd (no grad)", no_grad(lambda: encoder(obs)))
    report("CNN fwd+bwd", lambda: encoder.cnn(obs["bev"]).sum().backward())
    report("STC-DGNN fwd+bwd", lambda: encoder.graph(*graph_in).sum().backward())
    report("STC-DGNN fwd (no grad)", no_grad(lambda: encoder.graph(*graph_in)))
    if a.profile:
        from torch.profiler import ProfilerActivity, profile

        with profile(activities=[ProfilerActivity.CPU]) as prof:
            for _ in range(10):
                encoder.graph(*graph_in).sum().backward()
        print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=22, max_name_column_width=40))


if __name__ == "__main__":
    main()
