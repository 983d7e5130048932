"""Evaluating checkpoints on held-out test traffic; `evaluate --run DIR`."""
from __future__ import annotations

import csv
import hashlib
import io
import json
import math
from pathlib import Path

from dgmrl_sumo.errors import UserInputError
from dgmrl_sumo.paths import display
from dgmrl_sumo.rollout import EpisodeResult, iter_episodes, summarise

EVAL_COLUMNS = ["seed", "traffic_seed", "success", "collision", "timeout", "return", "length", "time_to_goal_s"]


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """95% Wilson score interval of a binomial proportion (0, 1 bounds for n = 0)."""
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def write_eval_csv(path: Path, results: list[EpisodeResult]) -> None:
    from dgmrl_sumo.files import atomic_write_text

    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=EVAL_COLUMNS)
    writer.writeheader()
    for r in results:
        row = r.row()
        row = {k: (int(v) if isinstance(v, bool) else v) for k, v in row.items()}
        row["time_to_goal_s"] = "" if math.isnan(row["time_to_goal_s"]) else round(row["time_to_goal_s"], 2)
        row["return"] = round(row["return"], 4)
        writer.writerow({k: row[k] for k in EVAL_COLUMNS})
    atomic_write_text(path, buf.getvalue())


def read_eval_csv(path: Path) -> list[EpisodeResult]:
    out = []
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            out.append(EpisodeResult(
                seed=int(row["seed"]), traffic_seed=int(row["traffic_seed"]), success=row["success"] == "1",
                collision=row["collision"] == "1", timeout=row["timeout"] == "1", ret=float(row["return"]),
                length=int(row["length"]),
                time_to_goal_s=float(row["time_to_goal_s"]) if row["time_to_goal_s"] else float("nan"),
            ))
    return out


def _file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def evaluate_run(run: Path, episodes: int = 200, workers: int = 2, seed: int = 0, scenario: str | None = None,
                 progress: bool = True, reuse: bool = True) -> tuple[list[EpisodeResult], dict]:
    """Evaluate a run's best checkpoint (deterministic actions) on test traffic; writes DIR/eval.csv.

    Episode i uses reset seed `seed + i` on the test split, so results depend only on the checkpoint
    and the seeds, never on the number of workers. An eval.csv of the same checkpoint and seeds is
    reused.
    """
    import yaml
    from tqdm import tqdm

    from dgmrl_sumo.agents.policy import checkpoint_of_run

    run = Path(run)
    if episodes < 1:
        raise UserInputError(f"--episodes: must be >= 1, got {episodes}")
    checkpoint = checkpoint_of_run(run)
    config_file = run / "config.yaml"
    if not config_file.is_file():
        raise UserInputError(f"{display(config_file)}: missing (is {display(run)} a training run?)")
    config = yaml.safe_load(config_file.read_text())
    scenario = scenario or config["scenario"]
    meta = {"checkpoint": checkpoint.name, "checkpoint_sha": _file_digest(checkpoint), "episodes": episodes,
            "seed": seed, "scenario": scenario, "split": "test"}
    eval_csv, meta_file = run / "eval.csv", run / "eval.json"
    if reuse and eval_csv.is_file() and meta_file.is_file():
        try:
            if json.loads(meta_file.read_text()) == meta:
                return read_eval_csv(eval_csv), config
        except (ValueError, KeyError):
            pass
    seeds = list(range(seed, seed + episodes))
    spec = {"checkpoint": str(checkpoint)}
    results = list(tqdm(iter_episodes(scenario, spec, seeds, workers=workers, env_kwargs={"split": "test"}),
                        total=episodes, desc=f"evaluate {display(run)}", disable=not progress, unit="ep"))
    write_eval_csv(eval_csv, results)
    from dgmrl_sumo.files import atomic_write_text

    atomic_write_text(meta_file, json.dumps(meta))
    return results, config


def main_evaluate(args) -> int:
    results, config = evaluate_run(Path(args.run), episodes=args.episodes, workers=args.workers, seed=args.seed,
                                   scenario=args.scenario, progress=not args.quiet, reuse=not args.fresh)
    summary = summarise(results)
    lo, hi = wilson_interval(sum(r.success for r in results), len(results))
    summary.update({"ci_low": lo, "ci_high": hi, "method": config.get("method"), "scenario": args.scenario
                    or config["scenario"], "eval_csv": display(Path(args.run) / "eval.csv")})
    print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in summary.items()}))
    return 0
