"""Drive and inspect gates over the expert prior: runs of `train --algo prior_gate` and the screening's runs

    .venv/bin/python experiments/scripts/gate_prior.py evaluate runs/left_turn/prior_gate/seed0 --split val --seed 50 --episodes 150 --against-prior
    .venv/bin/python experiments/scripts/gate_prior.py evaluate results/screen/sel100_vote3_s0 --split test --seed 0 --episodes 200 --against-prior
    .venv/bin/python experiments/scripts/gate_prior.py trace runs/left_turn/prior_gate/seed0 --seeds 54 60
    .venv/bin/python experiments/scripts/gate_prior.py q-spread runs/left_turn/prior_gate/seed0   # needs make demos

A gate (agents.gate) picks one option every few simulation steps over the scenario's prior and keeps
it: `follow` (the prior drives), `stop` or `go`; `train --algo prior_gate` trains one
(training.gate, docs/training.md). This script takes a gate run folder of either layout: the one
every method's runs have (config.yaml, prior.pt, checkpoints/best.pt), or the one of the recipe
screening's runs (rounds 9-17 of docs/notebook/2026-12-18-recipe-screening.md, trained by this
script's former `train` command up to commit 07898b4: config.json and best.pt at the top, the
committed checkpoints/<scenario>/prior.pt unless config.json names another; results/screen/ keeps
them).

`evaluate` drives a run's best.pt greedily on a split (val or test) and prints one JSON line: success,
collisions, timeouts, and the share of decisions that overrode the prior; with `--against-prior`, also
the run's prior alone on the same episodes (`--against-prior FILE`: that prior instead) and the exact
McNemar p-value of the pairing. `trace` prints a run's best.pt decision by decision (option, edge,
position, speed) on chosen reset seeds. `q-spread` prints, per run, the gate's value of each option
on the expert's stopped, braking and cruising demo states (data/<scenario>/demos_expert.npz, `make
demos`): a gate that has learnt when to wait values `stop` above `follow` where the expert stops.
"""
from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np
import torch

from dgmrl_sumo.agents.common import load_checkpoint
from dgmrl_sumo.agents.gate import Gate, GateAgent, GateConfig, build_gate
from dgmrl_sumo.agents.prior import ExpertPrior
from dgmrl_sumo.core.errors import UserInputError, run_script
from dgmrl_sumo.core.paths import CHECKPOINTS_DIR
from dgmrl_sumo.envs.driving_env import DrivingEnv
from dgmrl_sumo.evaluation.evaluate import evaluate_prior
from dgmrl_sumo.evaluation.stats import mcnemar_exact_p
from dgmrl_sumo.scenarios.catalogue import load_catalogue


def validate(gate: Gate, scenario: str, seeds: list[int], split: str = "val", rows_out: list | None = None) -> dict:
    """The greedy gate on the split's episodes of these reset seeds: success, collisions, timeouts, override share."""
    env = DrivingEnv(scenario, split=split)
    rows = [gate.episode(env, s) for s in seeds]
    env.close()
    if rows_out is not None:
        rows_out.extend(rows)
    n_dec = sum(r["decisions"] for r in rows)
    return {"episodes": len(rows), "success": round(float(np.mean([r["success"] for r in rows])), 3),
            "collisions": sum(r["collision"] for r in rows), "timeouts": sum(r["timeout"] for r in rows),
            "override_share": round(sum(r["overrides"] for r in rows) / max(n_dec, 1), 3)}


def prior_path(config: dict) -> Path:
    """The prior a screening run gates: its --prior, else (and in runs from before --prior) the committed one."""
    return Path(config.get("prior") or CHECKPOINTS_DIR / config["scenario"] / "prior.pt")


def load_gate(run: str, weights: str | None = None) -> tuple[Gate, dict]:
    """A gate run folder's best.pt (or another of its gate files: `weights`, relative to the run
    folder) as a greedy gate, with what the commands need of the run: scenario, the step of the
    weights, and the prior the gate acts on."""
    folder = Path(run)
    if (folder / "config.yaml").is_file():  # a run of train --algo prior_gate
        path = folder / (weights or "checkpoints/best.pt")
        ck = load_checkpoint(path)
        if "agent" not in ck or "config" not in ck:
            raise UserInputError(f"{path}: not a training checkpoint")
        prior = folder / "prior.pt"
        gate = GateAgent.from_state_dict(ck["agent"], prior=ExpertPrior.load(prior)).gate
        return gate, {"scenario": ck["config"]["scenario"], "best_sim_steps": ck["step"], "prior": prior}
    if not (folder / "config.json").is_file():
        raise UserInputError(f"{folder}: not a gate run folder (no config.yaml, nor a screening run's config.json)")
    path = folder / (weights or "best.pt")
    if not path.is_file():
        raise UserInputError(f"{path}: no such file (a screening run folder holds best.pt)")
    ck = load_checkpoint(path)
    cfg = ck["config"]
    prior = prior_path(cfg)
    if not prior.is_file():
        raise UserInputError(f"{prior}: no such prior for {cfg['scenario']}")
    settings = GateConfig(options=tuple(cfg["options"]), hold=cfg["hold"], heads=cfg.get("heads", 1),
                          gamma=cfg["gamma"], time_aware=cfg.get("time_aware", False))
    gate = build_gate(ExpertPrior.load(prior), settings, load_catalogue()[cfg["scenario"]].max_steps, ck["q"])
    return gate, {"scenario": cfg["scenario"], "best_sim_steps": ck["sim_steps"], "prior": prior}


def trace(a: argparse.Namespace) -> None:
    """One JSON line per decision: the option held, where the ego is and how fast, then the episode's end."""
    gate, cfg = load_gate(a.run)
    env = DrivingEnv(cfg["scenario"], split=a.split)

    def show(steps: int, option: str, env: DrivingEnv) -> None:
        print(json.dumps({"step": steps, "option": option, **env.ego_summary()}))

    for seed in a.seeds:
        print(json.dumps({"seed": seed, **gate.episode(env, seed, on_decision=show)}))
    env.close()


def option_values(gate: Gate, obs) -> np.ndarray:
    """The gate's Q of every option (columns, in the run's order) on a batch of observations."""
    if gate.max_steps is not None:
        raise UserInputError("q-spread: a time-aware gate's input holds the episode's clock, which demo states lack")
    _, feat = gate.features.batch(obs)
    with torch.no_grad():
        return gate.q.values(torch.from_numpy(feat)).numpy()


def q_spread(a: argparse.Namespace) -> None:
    """Per run, on the expert's stopped, braking and cruising demo states: the mean Q of each option,
    its mean advantage over `follow`, and how often each option is the greedy one."""
    from imitation_gap import state_kinds  # experiments/scripts, beside this file

    from dgmrl_sumo.buffers.demos import load_demos
    from dgmrl_sumo.training.prior_pipeline import demos_path

    data: dict[str, dict] = {}
    for text in a.runs:
        gate, cfg = load_gate(text)
        scenario = cfg["scenario"]
        if scenario not in data:
            path = demos_path(scenario)
            if not path.is_file():
                raise UserInputError(f"{path}: no demonstrations (make demos SCEN={scenario})")
            data[scenario] = load_demos(path)
        row = {"run": text, "best_sim_steps": cfg["best_sim_steps"], "options": gate.options}
        for kind, idx in state_kinds(data[scenario]).items():
            if len(idx) == 0:
                continue
            q = option_values(gate, {k: data[scenario][k][idx] for k in gate.features.prior.obs_keys})
            q = q.astype(np.float64)
            greedy = q.argmax(1)  # ties to follow, as the gate drives
            row[kind] = {"states": len(idx), "q": q.mean(0).round(4).tolist(),
                         "advantage_over_follow": (q[:, 1:] - q[:, :1]).mean(0).round(4).tolist(),
                         "greedy_share": [round(float((greedy == i).mean()), 3) for i in range(len(gate.options))]}
        print(json.dumps(row))


def evaluate(a: argparse.Namespace) -> None:
    gate, cfg = load_gate(a.run, a.weights)
    baseline = None
    if a.against_prior is not None:
        baseline = Path(a.against_prior) if a.against_prior else cfg["prior"]
        if not baseline.is_file():
            raise UserInputError(f"--against-prior {baseline}: no such file")
    rows: list[dict] = []
    res = validate(gate, cfg["scenario"], list(range(a.seed, a.seed + a.episodes)), a.split, rows)
    if a.out:
        with open(a.out, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    out = {"run": a.run, "weights": a.weights or "best.pt", "best_sim_steps": cfg["best_sim_steps"], "split": a.split,
           "seed": a.seed, **res}
    if baseline is not None:  # a prior alone on the same episodes, from (or into) the evaluation store
        prior = evaluate_prior(baseline, cfg["scenario"], a.episodes,
                               workers=1, progress=False, split=a.split, seed=a.seed)
        base = {r.seed: bool(r.success) for r in prior}
        wins = sum(r["success"] and not base[r["seed"]] for r in rows)
        losses = sum(base[r["seed"]] and not r["success"] for r in rows)
        out.update(prior=str(baseline), prior_success=round(float(np.mean(list(base.values()))), 3),
                   gate_only=wins, prior_only=losses, mcnemar_p=round(mcnemar_exact_p(wins, losses), 4))
    print(json.dumps(out))


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser("evaluate", help="drive a run's best.pt greedily")
    e.add_argument("run")
    e.add_argument("--split", choices=("val", "test"), default="val")
    e.add_argument("--seed", type=int, default=50, help="first reset seed")
    e.add_argument("--episodes", type=int, default=150)
    e.add_argument("--out", default=None, help="also write one CSV row per episode here")
    e.add_argument("--weights", default=None,
                   help="a gate file in the run folder (default: best.pt; e.g. validated/step_N.pt of a screening run)")
    e.add_argument("--against-prior", nargs="?", const="", default=None, metavar="FILE",
                   help="pair every episode with a prior alone on it (exact McNemar): the run's own, or FILE")
    e.set_defaults(func=evaluate)
    r = sub.add_parser("trace", help="print a run's best.pt decision by decision on chosen episodes")
    r.add_argument("run")
    r.add_argument("--split", choices=("val", "test"), default="val")
    r.add_argument("--seeds", type=int, nargs="+", default=[0], help="reset seeds")
    r.set_defaults(func=trace)
    s = sub.add_parser("q-spread", help="the gates' option values on the expert's stopped and cruising demo states")
    s.add_argument("runs", nargs="+")
    s.set_defaults(func=q_spread)
    return p


def main() -> None:
    a = build_parser().parse_args()
    torch.set_num_threads(1)
    a.func(a)


if __name__ == "__main__":
    run_script(main, __file__)
