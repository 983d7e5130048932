"""Write the records of `prior_gate`'s left_turn and roundabout_hard seeds from their screening runs.

The three seeds of `prior_gate` on left_turn and roundabout_hard were trained by the screening
script that became `train --algo prior_gate` (docs/notebook/2026-12-18-recipe-screening.md, rounds
14 and 17); their weights stay in results/screen/<name>/best.pt, in that script's format. This
writes each as a run's record, checkpoints/<scenario>/prior_gate/seed<k>/: the resolved config
(with the screening run's own validation episodes), evaluations.csv, the test episodes it drove
(eval.csv / eval.json) and the link to the scenario's shared prior, so that `make bench` lists
them beside the other gate runs. Episode fields are converted, not re-driven: the traffic seed is
the test split's (episode_traffic_seed) and the time to the goal is the episode's length.

    .venv/bin/python experiments/scripts/screen_records.py
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
from pathlib import Path

from dgmrl_sumo.core.config import dump_config, load_config
from dgmrl_sumo.core.files import atomic_write_text
from dgmrl_sumo.core.paths import CHECKPOINTS_DIR, PROJECT_ROOT, display
from dgmrl_sumo.envs.driving_env import episode_traffic_seed
from dgmrl_sumo.evaluation.evaluate import EvalKey, _file_digest, scenario_digest, write_stored
from dgmrl_sumo.rollout.episodes import EpisodeResult
from dgmrl_sumo.scenarios.catalogue import get_scenario
from dgmrl_sumo.sim.session import STEP_LENGTH_S

SCREEN_DIR = PROJECT_ROOT / "results" / "screen"
#: (scenario, seed): the screening run; selected on 100 validation episodes (left_turn, round 17)
#: or on 50 (roundabout_hard, round 14: val reset seeds 0-49)
RUNS = {("left_turn", 0): "sel100_vote3_s0", ("left_turn", 1): "sel100_vote3_s1", ("left_turn", 2): "sel100_vote3_s2",
        ("roundabout_hard", 0): "gate_vote3_rh", ("roundabout_hard", 1): "gate_vote3_rh_s1",
        ("roundabout_hard", 2): "gate_vote3_rh_s2"}


def _flag(text: str) -> bool:
    if text not in ("True", "False"):
        raise ValueError(f"not a boolean: {text!r}")
    return text == "True"


def test_episodes(screen: Path, scenario: str) -> list[EpisodeResult]:
    """The screening run's test_0_199.csv as the evaluator's episodes."""
    seed_range = get_scenario(scenario).seed_range("test")
    out = []
    with open(screen / "test_0_199.csv", newline="") as fh:
        for row in csv.DictReader(fh):
            seed, length, success = int(row["seed"]), int(row["steps"]), _flag(row["success"])
            out.append(EpisodeResult(
                seed=seed, traffic_seed=episode_traffic_seed(seed_range, "test", seed, None), success=success,
                collision=_flag(row["collision"]), timeout=_flag(row["timeout"]), ret=float(row["return"]),
                length=length, time_to_goal_s=round(length * STEP_LENGTH_S, 4) if success else math.nan))
    return out


def validation_history(screen: Path, episodes: int) -> str:
    """The screening run's evaluations.csv in the trainer's columns."""
    lines = ["step,episodes,success_rate,collision_rate,timeout_rate,mean_return"]
    with open(screen / "evaluations.csv", newline="") as fh:
        for row in csv.DictReader(fh):
            success, collisions, timeouts = float(row["success"]), int(row["collisions"]), int(row["timeouts"])
            rate = lambda n: round(n / episodes, 4)  # noqa: E731
            lines.append(f"{row['sim_steps']},{episodes},{success},{rate(collisions)},{rate(timeouts)},"
                         f"{round(success - collisions / episodes, 4)}")
    return "\n".join(lines) + "\n"


def write_record(scenario: str, seed: int, name: str) -> Path:
    screen = SCREEN_DIR / name
    shown = json.loads((screen / "config.json").read_text())
    episodes = int(shown["select_episodes"]) * len(shown.get("select_seeds", [0]))
    config = load_config("prior_gate", {"scenario": scenario, "seed": seed, "device": "cpu", "torch_threads": 1})
    config["select"] = {**config["select"], "episodes": int(shown["select_episodes"]),
                        "starts": list(shown.get("select_seeds", [0]))}
    out = CHECKPOINTS_DIR / scenario / "prior_gate" / f"seed{seed}"
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "config.yaml", dump_config(config))
    atomic_write_text(out / "evaluations.csv", validation_history(screen, episodes))
    key = EvalKey(_file_digest(screen / "best.pt"), scenario, scenario_digest(scenario), "test")
    results = test_episodes(screen, scenario)
    write_stored(out / "eval.csv", out / "eval.json", key, {r.seed: r for r in results})
    atomic_write_text(out / "RECORD.md", f"A record: the weights are {display(screen / 'best.pt')} (the screening "
                      "script's format), written by experiments/scripts/screen_records.py.\n")
    link = out / "prior.pt"
    if not link.is_symlink():
        os.symlink("../../prior.pt", link)
    return out


def main() -> int:
    argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter).parse_args()
    for (scenario, seed), name in RUNS.items():
        out = write_record(scenario, seed, name)
        print(f"{display(out)}: from {display(SCREEN_DIR / name)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
