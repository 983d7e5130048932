"""Does a KL-regularised run drive better than its own expert prior? Both on the same test episodes.

    .venv/bin/python experiments/scripts/compare_with_prior.py runs/campaigns/cpu/left_turn/dgmrl/seed0

The run's episodes come from the evaluation store (`evaluate` and `campaign run` fill it; what
is missing is evaluated here); the prior (the run's prior.pt) drives test episodes 0..N-1 here, its results kept in the run folder as
prior_eval.csv so that a second call is instant. Prints one JSON line: both success rates with
95% Wilson intervals, the episodes only one of them succeeds in, and the exact McNemar p-value.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from dgmrl_sumo.core.yamlfile import read_yaml
from dgmrl_sumo.evaluation.evaluate import evaluate_run, read_eval_csv, write_eval_csv
from dgmrl_sumo.evaluation.stats import paired_with_baseline, wilson_interval
from dgmrl_sumo.rollout.episodes import iter_episodes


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
    seeds = list(range(a.episodes))
    ours = {r.seed: r for r in evaluate_run(run, episodes=a.episodes, workers=a.workers, progress=False)[0]}
    cached = run / "prior_eval.csv"
    prior = {r.seed: r for r in read_eval_csv(cached)} if cached.is_file() else {}
    todo = [s for s in seeds if s not in prior]
    if todo:
        prior.update({r.seed: r for r in iter_episodes(scenario, {"prior": str(run / "prior.pt")}, todo,
                                                        workers=a.workers, env_kwargs={"split": "test"})})
        write_eval_csv(cached, [prior[s] for s in sorted(prior)])
    mine, base = [ours[s] for s in seeds], [prior[s] for s in seeds]
    paired = paired_with_baseline("run", scenario, [mine], base)
    print(json.dumps({"run": str(run), "scenario": scenario, "episodes": len(seeds), "run_rate": rate(mine),
                      "prior_rate": rate(base), "run_only": paired.wins, "prior_only": paired.losses,
                      "mcnemar_p": round(paired.p_value, 4)}))


if __name__ == "__main__":
    main()
