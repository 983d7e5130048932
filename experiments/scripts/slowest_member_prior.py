"""A prior driving alone by its slowest member's speed (`gate.follow_action: slowest_member`).

This is the untrained cautious gate, which follows its prior everywhere, so the episodes are the
step-0 candidate of a `dgmrl_cautious_gate` / `eprl_cautious_gate` run, on any split:

    .venv/bin/python experiments/scripts/slowest_member_prior.py checkpoints/left_turn/dgmrl_gate/prior.pt \
        --scenario left_turn --split test --episodes 200 --out results/cautious_gate/probes/x_test.csv

Writes the episodes as an eval.csv (reset seeds seed..seed+N-1 of the split) and prints one JSON
line of their summary. Runs in this process, one torch thread, as an evaluation worker does.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from tqdm import tqdm

from dgmrl_sumo.agents.gate import GateAgent, GateConfig
from dgmrl_sumo.agents.prior import ExpertPrior
from dgmrl_sumo.core.config import load_config
from dgmrl_sumo.core.errors import UserInputError, run_script
from dgmrl_sumo.core.paths import display
from dgmrl_sumo.drivers.learned import AgentPolicy
from dgmrl_sumo.envs.driving_env import DrivingEnv
from dgmrl_sumo.evaluation.evaluate import write_eval_csv
from dgmrl_sumo.evaluation.stats import summarise
from dgmrl_sumo.rollout.episodes import run_episode
from dgmrl_sumo.scenarios.catalogue import get_scenario


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("prior", help="a prior.pt")
    p.add_argument("--scenario", required=True, help="a scenario of the catalogue")
    p.add_argument("--split", choices=("test", "val"), default="val")
    p.add_argument("--seed", type=int, default=0, help="first reset seed")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--out", required=True, metavar="CSV", help="where the episodes are written")
    args = p.parse_args()
    prior_file, out = Path(args.prior), Path(args.out)
    if not prior_file.is_file():
        raise UserInputError(f"{display(prior_file)}: no such prior")
    if args.episodes < 1 or args.seed < 0:
        raise UserInputError("--episodes must be >= 1 and --seed >= 0")
    get_scenario(args.scenario).seed_range(args.split)
    torch.set_num_threads(1)
    agent = GateAgent.over(ExpertPrior.load(prior_file), GateConfig(follow_action="slowest_member"))
    policy = AgentPolicy(agent, load_config("dgmrl_cautious_gate", {"scenario": args.scenario}), source=None)
    env = DrivingEnv(args.scenario, split=args.split, **policy.env_kwargs)
    try:
        seeds = range(args.seed, args.seed + args.episodes)
        results = [run_episode(env, policy, seed) for seed in tqdm(seeds, desc="slowest member", unit="ep")]
    finally:
        env.close()
    out.parent.mkdir(parents=True, exist_ok=True)
    write_eval_csv(out, results)
    print(json.dumps({"prior": str(prior_file), "scenario": args.scenario, "split": args.split,
                      "first_seed": args.seed, "episodes": len(results),
                      **{k: round(float(v), 4) for k, v in summarise(results).items() if k != "episodes"}}))


if __name__ == "__main__":
    run_script(main, __file__)
