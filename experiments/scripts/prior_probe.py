"""The prior probes of docs/notebook/2026-12-15-expert-prior.md: which demonstrations make a prior drive well.

    # one row: expert demos (+ pushed-expert episodes) -> prior -> DAgger rounds, each scored closed-loop
    .venv/bin/python experiments/scripts/prior_probe.py probe --scenario left_turn --out runs/probes/G \
        --pushed 40 --rounds 0 --eval-episodes 80          # --radius / --n-nodes: other graph settings
    # a fitted prior on training traffic (reset seeds 100000+, driven without the labeller)
    .venv/bin/python experiments/scripts/prior_probe.py measure data/left_turn/prior_<key>.pt --episodes 40

Every probe row prints one JSON line per round (also appended to OUT/log.jsonl): samples, fit time,
held-out NLL, and success / collision rates on training traffic (reset seeds 50000+) and on the
test split (episodes 0..). A benchmark, not a test: minutes to an hour per row on 2 cores.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from dgmrl_sumo.agents.prior import ExpertPrior, PriorConfig
from dgmrl_sumo.buffers.demos import LABELLED, concat_datasets, episodes_dataset, load_demos
from dgmrl_sumo.drivers.learned import PriorPolicy
from dgmrl_sumo.envs.spec import OBS_DEFAULTS
from dgmrl_sumo.models import EncoderConfig
from dgmrl_sumo.rollout.episodes import drive_episodes, iter_episodes
from dgmrl_sumo.rollout.record import PolicyBehaviour, record_demos, record_labelled, record_pushed
from dgmrl_sumo.training.prior_pipeline import DAGGER_SEED_BASE


def rates(results) -> tuple[float, float]:
    """(success rate, collision rate) of episode results (any iterable, read once)."""
    results = list(results)
    return float(np.mean([r.success for r in results])), float(np.mean([r.collision for r in results]))


def probe(a) -> None:
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()

    def emit(**row) -> None:
        row["t"] = round(time.time() - t0, 1)
        print(json.dumps(row), flush=True)
        with open(out / "log.jsonl", "a") as fh:
            fh.write(json.dumps(row) + "\n")

    obs = observation_settings(a)
    demo_file = out / f"demos_{a.demos}.npz"
    if not demo_file.is_file():
        record_demos(a.scenario, a.demos, demo_file, seed=0, progress=False, env_kwargs=obs)
    datasets = [load_demos(demo_file)]
    if a.pushed:
        episodes, results = record_pushed(a.scenario, a.push_sigma, list(range(40000, 40000 + a.pushed)), obs,
                                          progress=False)
        datasets.append(episodes_dataset(episodes))
        emit(stage="pushed", success=rates(results)[0], steps=sum(len(e["actions"]) for e in episodes))
    modalities, graph_encoder = a.encoder.split(":")
    encoder = EncoderConfig(modalities=modalities, graph_encoder=graph_encoder)
    cfg = PriorConfig(members=a.members, epochs=a.epochs, batch_size=a.batch_size, label_noise=a.label_noise,
                      mean_head=a.mean_head)
    for r in range(a.rounds + 1):
        data = concat_datasets(datasets)
        keep = data[LABELLED]
        fit_data = {k: v[keep] for k, v in data.items() if k not in ("episode_starts", LABELLED)}
        prior = ExpertPrior({k: (v.shape[1:], v.dtype) for k, v in fit_data.items() if k != "actions"}, 2,
                            encoder, cfg)
        start = time.time()
        metrics = prior.fit(fit_data)
        fit_s = time.time() - start
        path = out / f"prior_r{r}.pt"
        prior.save(path)
        n = a.eval_episodes
        train = rates(iter_episodes(a.scenario, {"prior": str(path)}, list(range(50000, 50000 + n)),
                                    env_kwargs={**obs, "split": "train"}))
        test = rates(iter_episodes(a.scenario, {"prior": str(path)}, list(range(n)),
                                   env_kwargs={**obs, "split": "test"}))
        emit(stage="round", round=r, samples=int(keep.sum()), fit_s=round(fit_s, 1),
             val_nll=round(metrics.get("val_nll", float("nan")), 3), train_success=train[0], train_collision=train[1],
             test_success=test[0], test_collision=test[1], episodes=n)
        if r == a.rounds:
            break
        seeds = list(range(30000 + r * 1000, 30000 + r * 1000 + a.dagger_episodes))
        episodes, results = record_labelled(a.scenario, PolicyBehaviour(PriorPolicy(prior)), seeds, obs,
                                            progress=False)
        datasets.append(episodes_dataset(episodes))
        emit(stage="dagger", round=r, rollout_success=rates(results)[0], steps=sum(len(e["actions"]) for e in episodes))


def observation_settings(a) -> dict:
    """DrivingEnv's observation options of the command line (graph size and radius)."""
    return {"n_nodes": a.n_nodes, "radius": a.radius}


def measure(a) -> None:
    prior = ExpertPrior.load(a.prior)
    scenario = a.scenario or Path(a.prior).parent.name
    seeds = list(range(DAGGER_SEED_BASE, DAGGER_SEED_BASE + a.episodes))
    success, collision = rates(drive_episodes(scenario, PriorPolicy(prior), seeds, observation_settings(a), True,
                                              f"prior {scenario}"))
    print(json.dumps({"prior": a.prior, "scenario": scenario, "episodes": a.episodes,
                      "train_traffic_success": success, "train_traffic_collision": collision}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("probe", help="one row of the table")
    p.add_argument("--scenario", default="left_turn")
    p.add_argument("--out", required=True, help="folder for the demos, priors and log.jsonl")
    p.add_argument("--demos", type=int, default=40, help="successful expert episodes")
    p.add_argument("--pushed", type=int, default=0, help="pushed-expert (DART-style) episodes")
    p.add_argument("--push-sigma", type=float, default=2.0, help="m/s")
    p.add_argument("--rounds", type=int, default=0, help="DAgger rounds")
    p.add_argument("--dagger-episodes", type=int, default=20)
    p.add_argument("--members", type=int, default=2)
    p.add_argument("--epochs", type=int, default=8)
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--label-noise", type=float, default=0.02)
    p.add_argument("--mean-head", default="linear")
    p.add_argument("--encoder", default="both:gcn", help="modalities:graph_encoder of the prior")
    p.add_argument("--eval-episodes", type=int, default=60, help="per split")
    p.add_argument("--threads", type=int, default=1)
    p.set_defaults(func=probe)
    m = sub.add_parser("measure", help="a fitted prior on training traffic")
    m.add_argument("prior")
    m.add_argument("--scenario", default=None, help="default: the prior file's folder name")
    m.add_argument("--episodes", type=int, default=40)
    m.add_argument("--threads", type=int, default=1)
    m.set_defaults(func=measure)
    for command in (p, m):
        command.add_argument("--n-nodes", type=int, default=OBS_DEFAULTS["n_nodes"], help="graph node slots")
        command.add_argument("--radius", type=float, default=OBS_DEFAULTS["radius"], help="graph radius, m")
    a = parser.parse_args()
    torch.set_num_threads(a.threads)
    a.func(a)


if __name__ == "__main__":
    main()
