"""Does a KL-regularised run drive better than its own expert prior? Both on the same test episodes.

    .venv/bin/python experiments/scripts/compare_with_prior.py runs/campaigns/cpu/left_turn/dgmrl/seed0

The run's episodes and its prior's (the run's prior.pt driving alone) come from the evaluation
store, as `make bench` keeps them; what is missing is evaluated here. Prints one JSON line: both
success rates with 95% Wilson intervals, the episodes only one of them succeeds in, and the exact
McNemar p-value. (`make bench` gives the same pairing for every KL run it finds.)
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from dgmrl_sumo.core.yamlfile import read_yaml
from dgmrl_sumo.evaluation.evaluate import evaluate_prior, evaluate_run
from dgmrl_sumo.evaluation.stats import paired_with_baseline, wilson_interval


def rate(results) -> dict:
    wins = sum(r.success for r in results)
    low, high = wilson_interval(wins, len(results))
    return {"success": round(wins / len(results), 4), "ci": [round(low, 3), round(high, 3)]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", help="a run folder with config.yaml, prior.pt and a checkpoint")
    p.add_argument("--episodes", type=int, default=200, help="test episodes 0..N-1")
    p.add_argument("--workers", type=int, default=1, help="episode worker processes")
    a = p.parse_args()
    run = Path(a.run)
    scenario = read_yaml(run / "config.yaml")["scenario"]
    mine = evaluate_run(run, episodes=a.episodes, workers=a.workers, progress=False)[0]
    base = evaluate_prior(run / "prior.pt", scenario, a.episodes, a.workers, progress=False)
    paired = paired_with_baseline("run", scenario, [mine], base)
    print(json.dumps({"run": str(run), "scenario": scenario, "episodes": a.episodes, "run_rate": rate(mine),
                      "prior_rate": rate(base), "run_only": paired.wins, "prior_only": paired.losses,
                      "mcnemar_p": round(paired.p_value, 4)}))


if __name__ == "__main__":
    main()
