"""Calibration of the scenarios: success / collision / timeout of the reference drivers."""
from __future__ import annotations

import json

from tqdm import tqdm

from dgmrl_sumo.evaluation.stats import summarise
from dgmrl_sumo.rollout.episodes import iter_episodes
from dgmrl_sumo.scenarios.catalogue import get_scenario


def calibrate(scenarios: list[str], drivers: list[str], episodes: int = 100, workers: int = 2,
              split: str = "test", seed: int = 0, density: str | None = None, progress: bool = True) -> list[dict]:
    """One row per (scenario, driver) over `episodes` episodes with seeds seed..seed+episodes-1."""

    for scenario in scenarios:  # every name is checked before the first episode runs
        get_scenario(scenario)
    rows = []
    env_kwargs = {"split": split, **({"density": density} if density else {})}
    for scenario in scenarios:
        for driver in drivers:
            seeds = list(range(seed, seed + episodes))
            results = list(tqdm(iter_episodes(scenario, driver, seeds, workers=workers, env_kwargs=env_kwargs),
                                total=episodes, desc=f"{scenario} {driver}", disable=not progress, leave=False))
            row = {"scenario": scenario, "driver": driver, **summarise(results)}
            rows.append(row)
    return rows


def format_rows(rows: list[dict]) -> str:
    """A markdown table of calibration rows."""
    lines = ["| scenario | driver | episodes | success | collision | timeout | mean time to goal (s) |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['scenario']} | {r['driver']} | {r['episodes']} | {r['success_rate']:.2f} | "
                     f"{r['collision_rate']:.2f} | {r['timeout_rate']:.2f} | {r['mean_time_to_goal_s']:.1f} |")
    return "\n".join(lines)


def main_calibrate(args) -> int:
    rows = calibrate(args.scenarios, args.drivers, episodes=args.episodes, workers=args.workers,
                     progress=not args.quiet)
    print(format_rows(rows))
    print(json.dumps(rows))
    return 0
