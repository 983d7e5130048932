"""What remembering the prior's outputs saves a gate's validation (agents.gate.PriorFeatures).

    .venv/bin/python experiments/scripts/bench_gate_validation.py \
        runs/campaigns/gate/roundabout_hard/dgmrl_gate/seed0 --episodes 8

On the run's validation episodes 0..N-1, as its trainer drives them: the run's best.pt without the
memo, then the untrained gate (its prior) filling the memo, again from it, and best.pt from that
memo, as a validation after the step-0 one would. Prints one JSON line: the seconds of each pass,
the share of steps the memo answered, and whether best.pt's episodes came out the same with and
without it. Compare the seconds of one line only (the machine's load changes between runs).
"""
from __future__ import annotations

import argparse
import json
import time
from contextlib import nullcontext
from pathlib import Path

import torch

from dgmrl_sumo.agents.common import load_checkpoint
from dgmrl_sumo.agents.factory import obs_keys_of
from dgmrl_sumo.agents.gate import GateAgent, GateConfig
from dgmrl_sumo.agents.prior import ExpertPrior
from dgmrl_sumo.core.errors import UserInputError, run_script
from dgmrl_sumo.core.yamlfile import read_yaml
from dgmrl_sumo.drivers.learned import AgentPolicy
from dgmrl_sumo.rollout.episodes import run_episode
from dgmrl_sumo.training.validation import SelectConfig, Validator


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", help="a gate run folder (config.yaml, prior.pt, checkpoints/best.pt)")
    p.add_argument("--episodes", type=int, default=8, help="validation reset seeds 0..N-1")
    a = p.parse_args()
    run = Path(a.run)
    if a.episodes < 1:
        raise UserInputError(f"--episodes: must be >= 1, got {a.episodes}")
    for name in ("config.yaml", "prior.pt", "checkpoints/best.pt"):
        if not (run / name).is_file():
            raise UserInputError(f"{run / name}: missing (is {run} a gate run?)")
    config = read_yaml(run / "config.yaml")
    torch.set_num_threads(int(config["torch_threads"]))
    prior = ExpertPrior.load(run / "prior.pt", device="cpu")
    best = load_checkpoint(run / "checkpoints" / "best.pt")["agent"]
    if best.get("format") != "dgmrl_sumo.gate/1":
        raise UserInputError(f"{run}: its best.pt is not a gate's")
    cfg = GateConfig.from_dict(best["config"])
    untrained = GateAgent.over(prior, cfg, best["max_steps"])
    trained = GateAgent.over(prior, cfg, best["max_steps"], q_state=best["q"])
    trained.gate.features = untrained.gate.features  # one memo, as the trainer's one agent has
    validator = Validator(config, obs_keys_of(config), SelectConfig.from_dict(config.get("select")))
    env = validator.env()  # the env the trainer validates on, with the run's env settings

    def drive(agent: GateAgent, remember: bool) -> tuple[list, dict]:
        policy, features = AgentPolicy(agent, config, source=None), agent.gate.features
        start = time.perf_counter()
        with features.remembering() if remember else nullcontext() as memo:
            results = [run_episode(env, policy, seed) for seed in range(a.episodes)]
        timing = {"s": round(time.perf_counter() - start, 1)}
        if remember:
            timing["remembered"] = round(memo.memo_hits / max(memo.memo_hits + memo.memo_misses, 1), 3)
        return results, timing

    try:
        plain, best_alone = drive(trained, False)
        _, filling = drive(untrained, True)
        _, again = drive(untrained, True)
        remembered, best_from_memo = drive(trained, True)
    finally:
        validator.close()
    print(json.dumps({"run": str(run), "episodes": a.episodes, "steps": sum(r.length for r in plain),
                      "best_alone": best_alone, "prior_filling": filling, "prior_again": again,
                      "best_from_prior_memo": best_from_memo, "same_results": plain == remembered}))


if __name__ == "__main__":
    run_script(main, __file__)
