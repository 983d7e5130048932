"""Does a KL-regularised run drive better than its own expert prior? Both on the same test episodes.

    .venv/bin/python experiments/scripts/compare_with_prior.py runs/campaigns/cpu/left_turn/dgmrl/seed0
    # another prior against the committed one, on validation episodes 50-199
    .venv/bin/python experiments/scripts/compare_with_prior.py --prior data/left_turn/prior_<key>.pt \
        --scenario left_turn --split val --seed 50 --episodes 150

The run's episodes and its prior's (the run's prior.pt driving alone) come from the evaluation
store, as `make bench` keeps them; what is missing is evaluated here. With --prior, that prior
driving alone takes the run's place and the scenario's committed prior the baseline's. Prints one
JSON line: both success rates with 95% Wilson intervals, the episodes only one of them succeeds
in, and the exact McNemar p-value. (`make bench` gives the same pairing for every KL run it finds.)
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from dgmrl_sumo.core.errors import UserInputError, run_script
from dgmrl_sumo.core.paths import CHECKPOINTS_DIR
from dgmrl_sumo.core.yamlfile import read_yaml
from dgmrl_sumo.evaluation.evaluate import evaluate_prior, evaluate_run
from dgmrl_sumo.evaluation.stats import paired_with_baseline, wilson_interval


def rate(results) -> dict:
    wins = sum(r.success for r in results)
    low, high = wilson_interval(wins, len(results))
    return {"success": round(wins / len(results), 4), "ci": [round(low, 3), round(high, 3)]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", nargs="?", help="a run folder with config.yaml, prior.pt and a checkpoint")
    p.add_argument("--prior", metavar="FILE", help="instead of a run: this prior.pt against the committed one")
    p.add_argument("--scenario", help="with --prior: its scenario")
    p.add_argument("--split", choices=("test", "val"), default="test")
    p.add_argument("--seed", type=int, default=0, help="first reset seed")
    p.add_argument("--episodes", type=int, default=200, help="reset seeds seed..seed+N-1")
    p.add_argument("--workers", type=int, default=1, help="episode worker processes")
    a = p.parse_args()
    if (a.run is None) == (a.prior is None):
        raise UserInputError("give a run folder or --prior FILE (one of them)")
    where = {"episodes": a.episodes, "workers": a.workers, "progress": False, "split": a.split, "seed": a.seed}
    if a.prior:
        if not a.scenario:
            raise UserInputError("--prior: needs --scenario")
        scenario, name = a.scenario, a.prior
        mine = evaluate_prior(Path(a.prior), scenario, **where)
        base = evaluate_prior(CHECKPOINTS_DIR / scenario / "prior.pt", scenario, **where)
    else:
        run = Path(a.run)
        scenario, name = read_yaml(run / "config.yaml")["scenario"], str(run)
        mine = evaluate_run(run, **where)[0]
        base = evaluate_prior(run / "prior.pt", scenario, **where)
    paired = paired_with_baseline("run", scenario, [mine], base)
    print(json.dumps({"run": name, "scenario": scenario, "split": a.split, "seed": a.seed, "episodes": a.episodes,
                      "run_rate": rate(mine), "prior_rate": rate(base), "run_only": paired.wins,
                      "prior_only": paired.losses, "mcnemar_p": round(paired.p_value, 4)}))


if __name__ == "__main__":
    run_script(main, __file__)
