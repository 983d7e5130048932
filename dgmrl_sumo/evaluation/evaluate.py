"""Evaluating checkpoints on held-out test traffic; `evaluate --run DIR`."""
from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import json
import math
import shutil
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from dgmrl_sumo.agents.run_files import checkpoint_of_run, export_run
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.files import atomic_write_text, check_writable
from dgmrl_sumo.core.paths import EGO_ROUTES, display
from dgmrl_sumo.core.yamlfile import read_yaml
from dgmrl_sumo.evaluation.stats import summarise, wilson_interval
from dgmrl_sumo.observe.road import cache_dir
from dgmrl_sumo.rollout.episodes import EpisodeResult, iter_episodes
from dgmrl_sumo.scenarios.catalogue import Scenario, get_scenario

EVAL_FORMAT = 2  # eval.json: {"format", checkpoint_sha, scenario, scenario_sha, split}
EVAL_COLUMNS = ["seed", "traffic_seed", "success", "collision", "timeout", "return", "length", "time_to_goal_s"]


def write_eval_csv(path: Path, results: list[EpisodeResult]) -> None:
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


def xml_content_digest(path: Path) -> str:
    """A digest of an XML file's content: its canonical form (C14N 2.0 without comments, layout
    whitespace stripped), so that a comment or a netconvert header changes nothing; a file that is
    not XML, or does not parse, by its bytes."""
    if not path.name.endswith(".xml"):
        return _file_digest(path)
    try:
        canonical = ET.canonicalize(from_file=str(path), strip_text=True)
    except ET.ParseError:
        return _file_digest(path)
    return hashlib.sha256(canonical.encode()).hexdigest()[:16]


def scenario_digest(scenario: str | Scenario, file_digest: Callable[[Path], str] = xml_content_digest,
                    shift: str | None = None) -> str:
    """A digest of what an episode's outcome depends on besides policy and seed: the catalogue
    entry (step cap, seed ranges, ego, goal) and the content of its net and route files
    (`file_digest`: how a file is hashed; evaluations stored before comments were ignored were keyed
    by the raw bytes, _file_digest: experiments/scripts/rekey_scenario_digests.py moves them over).
    `scenario` may be a Scenario a distribution shift made, with the shift's name as `shift`."""

    def plain(value):
        if isinstance(value, Path):
            return file_digest(value) if value.is_file() else "missing"
        if isinstance(value, dict):
            return {k: plain(v) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [plain(v) for v in value]
        return value

    entry = dataclasses.asdict(scenario if isinstance(scenario, Scenario) else get_scenario(scenario))
    entry.pop("description")
    entry["seeds"].pop("val", None)  # validation traffic changes no test episode
    entry["ego_routes"] = EGO_ROUTES
    if shift is not None:  # only then: the digests of the catalogue's own scenarios stay as stored
        entry["shift"] = shift
    return hashlib.sha256(json.dumps(plain(entry), sort_keys=True).encode()).hexdigest()[:16]


def eval_store_dir() -> Path:
    """Where evaluations are kept: $DGMRL_CACHE/evals (default ~/.cache/dgmrl_sumo/evals)."""

    return cache_dir() / "evals"


@dataclass(frozen=True)
class EvalKey:
    """What a stored evaluation is of: a checkpoint's contents on a scenario's split."""

    checkpoint_sha: str
    scenario: str
    scenario_sha: str
    split: str = "test"

    def meta(self) -> dict:
        return {"format": EVAL_FORMAT, **dataclasses.asdict(self)}

    def store_files(self, store_dir: Path | None = None) -> tuple[Path, Path]:
        """(csv, json) of this evaluation in the store."""
        stem = (store_dir or eval_store_dir()) / f"{self.checkpoint_sha}_{self.scenario}_{self.scenario_sha}_{self.split}"
        return stem.with_suffix(".csv"), stem.with_suffix(".json")


def read_stored(csv_path: Path, meta_path: Path, key: EvalKey) -> dict[int, EpisodeResult]:
    """{episode seed: result} of a stored evaluation of `key` ({} when absent, stale or unreadable)."""
    try:
        if json.loads(meta_path.read_text()) != key.meta():
            return {}
        return {r.seed: r for r in read_eval_csv(csv_path)}
    except (OSError, ValueError, KeyError, TypeError):
        return {}


def write_stored(csv_path: Path, meta_path: Path, key: EvalKey, results: dict[int, EpisodeResult]) -> None:
    write_eval_csv(csv_path, [results[s] for s in sorted(results)])
    atomic_write_text(meta_path, json.dumps(key.meta()))


def read_run_config(run: Path) -> dict:
    """The resolved config.yaml of a run folder (or of its record); a one-line error if it is
    missing or names no scenario."""
    config_file = Path(run) / "config.yaml"
    if not config_file.is_file():
        raise UserInputError(f"{display(config_file)}: missing (is {display(run)} a training run?)")
    config = read_yaml(config_file)
    if not isinstance(config, dict) or not isinstance(config.get("scenario"), str):
        raise UserInputError(f"{display(config_file)}: not a run's config (no scenario)")
    return config


def run_eval_key(run: Path, scenario: str | None = None, split: str = "test") -> tuple[EvalKey, Path, dict]:
    """(key, checkpoint file, config) of a run's best checkpoint on a split's traffic (test by default)."""

    checkpoint = checkpoint_of_run(run)
    config = read_run_config(run)
    scenario = scenario or config["scenario"]
    get_scenario(scenario).seed_range(split)
    return EvalKey(_file_digest(checkpoint), scenario, scenario_digest(scenario), split), checkpoint, config


def evaluate_run(run: Path, episodes: int = 200, workers: int = 2, seed: int = 0, scenario: str | None = None,
                 progress: bool = True, reuse: bool = True, store_dir: Path | None = None, split: str = "test"
                 ) -> tuple[list[EpisodeResult], dict]:
    """Evaluate a run's best checkpoint (deterministic actions) on test traffic (or `split`'s).

    Episode i uses reset seed `seed + i` on the test split, so results depend only on the checkpoint,
    the scenario and the seeds, never on the number of workers. Episodes are kept per checkpoint
    contents and scenario in the evaluation store (see eval_store_dir) and in the run's own eval.csv
    if an export put one there; only seeds neither holds are run (all of them with reuse=False), and
    new episodes are added to the store, never replacing more of them by fewer. Nothing in the run
    folder is written.
    """

    run = Path(run)
    if episodes < 1:
        raise UserInputError(f"--episodes: must be >= 1, got {episodes}")
    key, checkpoint, config = run_eval_key(run, scenario, split)
    exported = read_stored(run / "eval.csv", run / "eval.json", key) if reuse else {}
    results = _stored_or_run(key, {"checkpoint": str(checkpoint)}, list(range(seed, seed + episodes)), exported,
                             workers, progress, f"evaluate {display(run)}", reuse, store_dir)
    return results, config


def recorded_episodes(csv_path: Path, meta_path: Path, scenario: str, seeds: list[int]) -> list[EpisodeResult]:
    """Episodes `seeds` of a record's stored test evaluation (csv, json) on `scenario`, with no
    weights to check them against: the record must be of the scenario's files as they are now
    and hold every seed asked for, else a UserInputError says what it lacks."""
    try:
        meta = json.loads(meta_path.read_text())
        by_seed = {r.seed: r for r in read_eval_csv(csv_path)}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise UserInputError(f"{display(csv_path)}: not a readable record of test episodes ({exc})") from None
    if not isinstance(meta, dict) or meta.get("scenario") != scenario or meta.get("split") != "test":
        raise UserInputError(f"{display(meta_path)}: not a record of {scenario}'s test episodes")
    if meta.get("scenario_sha") != scenario_digest(scenario):
        raise UserInputError(f"{display(meta_path)}: recorded on other files of {scenario} than this checkout's "
                             "(its network or traffic changed since)")
    missing = [s for s in seeds if s not in by_seed]
    if missing:
        raise UserInputError(f"{display(csv_path)}: holds {len(seeds) - len(missing)} of the {len(seeds)} test "
                             f"episodes asked for (no weights here to drive the others)")
    return [by_seed[s] for s in seeds]


def recorded_run_episodes(run: Path, episodes: int = 200, seed: int = 0) -> tuple[list[EpisodeResult], dict]:
    """(test episodes seed .. seed + episodes - 1, config) of a run's record: config.yaml and the
    eval.csv / eval.json its export wrote, kept where the weights are not (a campaign whose
    `committed:` folder keeps records only)."""
    config = read_run_config(run)
    seeds = list(range(seed, seed + episodes))
    return recorded_episodes(run / "eval.csv", run / "eval.json", config["scenario"], seeds), config


def prior_eval_key(prior: Path, scenario: str, split: str = "test") -> EvalKey:
    """The store key of a prior.pt driving alone on a split of a scenario."""
    get_scenario(scenario).seed_range(split)
    return EvalKey(_file_digest(prior), scenario, scenario_digest(scenario), split)


def evaluate_prior(prior: Path, scenario: str, episodes: int = 200, workers: int = 2, progress: bool = True,
                   store_dir: Path | None = None, split: str = "test", seed: int = 0) -> list[EpisodeResult]:
    """An expert prior (a prior.pt) driving alone, by its mixture mean, on episodes seed ..
    seed + episodes - 1 of a split (test by default); kept in the evaluation store by the prior's
    contents, as a checkpoint is."""
    prior = Path(prior)
    if not prior.is_file():
        raise UserInputError(f"{display(prior)}: no such prior")
    key = prior_eval_key(prior, scenario, split)
    exported = read_stored(*prior_memo_files(prior), key)
    return _stored_or_run(key, {"prior": str(prior)}, list(range(seed, seed + episodes)), exported, workers,
                          progress, f"prior {display(prior)}", True, store_dir)


def prior_memo_files(prior: Path) -> tuple[Path, Path]:
    """(csv, json) where a committed prior keeps its stored test episodes: <stem>_eval.{csv,json}
    beside the file a link points at (checkpoints/<scenario>/prior_eval.csv for a scenario's shared
    prior), so a fresh clone's `bench` reads them as it reads a run's eval.csv."""
    real = Path(prior).resolve()
    stem = real.with_name(f"{real.stem}_eval")
    return stem.with_suffix(".csv"), stem.with_suffix(".json")


def export_prior_evaluation(prior: Path, scenario: str, store_dir: Path | None = None) -> int:
    """Copy the stored test episodes of `prior` on `scenario` beside it (prior_memo_files), unless
    that copy already holds as many; the number of episodes the copy holds."""
    key = prior_eval_key(Path(prior), scenario)
    memo = prior_memo_files(prior)
    known = read_stored(*memo, key)
    episodes = {**known, **read_stored(*key.store_files(store_dir), key)}
    if len(episodes) > len(known):
        write_stored(*memo, key, episodes)
    return len(episodes)


def driver_identity(driver: str | dict) -> str:
    """What the store keys a driver's episodes by: a reference driver's name, the contents of a
    checkpoint or prior file (a run: its best checkpoint)."""
    if isinstance(driver, str):
        return f"driver-{driver}"
    if "run" in driver:
        return _file_digest(checkpoint_of_run(Path(driver["run"])))
    return _file_digest(Path(driver.get("checkpoint") or driver["prior"]))


def evaluate_policy(driver: str | dict, scenario: str | Scenario, episodes: int, workers: int = 2,
                    progress: bool = True, store_dir: Path | None = None, shift: str | None = None,
                    desc: str | None = None) -> list[EpisodeResult]:
    """Any driver (a reference driver's name, or load_policy's keywords) on test episodes
    0 .. episodes - 1 of a scenario: a catalogue name, or a Scenario that the distribution shift
    named `shift` made; kept in the evaluation store by driver_identity and the scenario's digest."""
    sc = scenario if isinstance(scenario, Scenario) else get_scenario(scenario)
    key = EvalKey(driver_identity(driver), sc.name, scenario_digest(sc, shift=shift), "test")
    return _stored_or_run(key, driver, list(range(episodes)), {}, workers, progress,
                          desc or f"{driver_identity(driver)} {sc.name}", True, store_dir, sc)


def _stored_or_run(key: EvalKey, driver: str | dict, seeds: list[int], known: dict[int, EpisodeResult], workers: int,
                   progress: bool, desc: str, reuse: bool, store_dir: Path | None,
                   scenario: Scenario | None = None) -> list[EpisodeResult]:
    """The episodes `seeds` of `driver` under `key`: from `known`, then the store, the rest run (on
    `scenario`, default the catalogue's key.scenario) and added to the store (never replacing more
    stored episodes by fewer)."""
    store = key.store_files(store_dir)
    stored = read_stored(*store, key)
    known = {**known, **stored} if reuse else {}
    missing = [s for s in seeds if s not in known]
    if missing:
        check_writable(store[0], "evaluation store ($DGMRL_CACHE)")
        new = tqdm(iter_episodes(scenario or key.scenario, driver, missing, workers=workers,
                                 env_kwargs={"split": key.split}),
                   total=len(missing), desc=desc, disable=not progress, unit="ep")
        fresh = {r.seed: r for r in new}
        known.update(fresh)
        write_stored(*store, key, {**stored, **fresh})
    return [known[s] for s in seeds]


def export_evaluation(run: Path, key: EvalKey, out: Path, store_dir: Path | None = None) -> int:
    """Copy the stored episodes of `key` (run_eval_key of `run`, taken before the export) to
    out/eval.{csv,json}, keyed by the checkpoint now in `out` (an exported copy acts as the
    original); returns the number of episodes."""
    episodes = {**read_stored(run / "eval.csv", run / "eval.json", key), **read_stored(*key.store_files(store_dir), key)}
    if not episodes:
        return 0
    out_key, _, _ = run_eval_key(out, key.scenario)
    write_stored(out / "eval.csv", out / "eval.json", out_key, episodes)
    return len(episodes)


def export_evaluated_run(run: Path, out: Path) -> int:
    """The run in its small committed form (agents.run_files.export_run) with its stored evaluation
    and its prior's (export_prior_evaluation); the number of the run's test episodes copied. An
    earlier export at `out` is replaced whole, so that no file of another run (an old last.pt beside
    the new best.pt) stays; it is written beside `out` first, so a failed export leaves `out` as it was."""
    key = run_eval_key(run)[0]  # before the export: exporting in place rewrites the checkpoint
    checkpoint = checkpoint_of_run(run).name
    if out.exists() and out.resolve() == run.resolve():
        export_run(run, out, checkpoint)
        episodes = export_evaluation(run, key, out)
        _export_prior_evaluation_of(out, key.scenario)
        return episodes
    if out.is_dir() and any(out.iterdir()) and not _is_run_folder(out):
        raise UserInputError(f"{display(out)}: holds files and is not a run folder; not replacing it")
    stage = out.with_name(f".{out.name}.export")  # a sibling: the shared prior link (../../prior.pt) holds
    shutil.rmtree(stage, ignore_errors=True)
    try:
        export_run(run, stage, checkpoint)
        episodes = export_evaluation(run, key, stage)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    shutil.rmtree(out, ignore_errors=True)
    stage.rename(out)
    _export_prior_evaluation_of(out, key.scenario)
    return episodes


def _export_prior_evaluation_of(run: Path, scenario: str) -> None:
    """The run's prior.pt (a link to the shared one, once exported) keeps its stored test episodes too."""
    if (run / "prior.pt").is_file():
        export_prior_evaluation(run / "prior.pt", scenario)


def _is_run_folder(folder: Path) -> bool:
    return (folder / "config.yaml").is_file() and (folder / "checkpoints").is_dir()


def main_export(args) -> int:
    run, out = Path(args.run), check_writable(args.out, "--out", folder=True)
    episodes = export_evaluated_run(run, out)
    print(f"wrote {display(out)}: {checkpoint_of_run(out).name}"
          + (f" and eval.csv ({episodes} test episodes)" if episodes else " (no stored evaluation to copy)"))
    return 0


def main_evaluate(args) -> int:
    if (args.run is None) == (args.prior is None):
        raise UserInputError("evaluate: give --run DIR or --prior FILE (with --scenario), one of them")
    if args.prior is not None:
        if args.scenario is None:
            raise UserInputError("--prior: needs --scenario")
        results = evaluate_prior(Path(args.prior), args.scenario, args.episodes, args.workers, not args.quiet,
                                 split=args.split, seed=args.seed)
        key = prior_eval_key(Path(args.prior), args.scenario, args.split)
        method = "prior"
    else:
        run = Path(args.run)
        results, config = evaluate_run(run, episodes=args.episodes, workers=args.workers, seed=args.seed,
                                       scenario=args.scenario, progress=not args.quiet, reuse=not args.fresh,
                                       split=args.split)
        key = run_eval_key(run, args.scenario, args.split)[0]
        method = config.get("method")
    summary = summarise(results)
    lo, hi = wilson_interval(sum(r.success for r in results), len(results))
    summary.update({"ci_low": lo, "ci_high": hi, "method": method, "scenario": key.scenario, "split": key.split,
                    "eval_csv": display(key.store_files()[0])})
    print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in summary.items()}))
    return 0
