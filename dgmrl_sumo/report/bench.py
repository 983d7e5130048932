"""`make bench`: the success table (paper Tables I-III) from every trained run plus reference drivers.

Runs are found under runs/ and checkpoints/ as <root>/<scenario>/<method>/<seed folder>/ with a
config.yaml and checkpoints/best.pt (or last.pt). Per (method, scenario): success rate = mean over
seeds of each seed's success rate; the 95% Wilson interval is over all pooled test episodes.
Every method is also compared with constant_speed on the very same test episodes (same seeds, so
the same traffic): wins, losses and the exact two-sided McNemar p-value, a sharper test of "better
than constant_speed" than comparing two intervals. DGMRL and EPRL are compared the same way with
each other, seed k against seed k. Each scenario's committed prior (checkpoints/<scenario>/prior.pt)
drives the test episodes alone as a reference row, and every run trained with a prior (KL-regularised
or gated) is paired with the prior.pt it was trained with: does the RL stage improve on its prior?
Where a method has 3 or more seeds, the interquartile mean of the seeds' success rates and its
stratified-bootstrap interval (dgmrl_sumo.evaluation.stats) are given too, per scenario and over scenarios.
A run that cannot be evaluated (a broken checkpoint) is reported on one line and left out.
Where a method has several seeds, its cell also gives the standard deviation of the seeds' success
rates (population std, as the bands of `make plot`). `--campaign FILE` adds a campaign's run
folders; a <scenario>/<method>/<seed> found in several roots counts once, from the first root.
The `committed:` folders of experiments/campaigns/ that keep runs' records without their weights
(results/ablations_gate/) are read too: such a run is listed from the test episodes its export stored,
where the scenario's files are still those they were driven on, and bench.md names it.
"""
from __future__ import annotations

import csv
import io
import math
import sys
from pathlib import Path

from tqdm import tqdm

from dgmrl_sumo.campaign.spec import campaign_roots, committed_roots
from dgmrl_sumo.core.errors import UserInputError, WorkerFailed
from dgmrl_sumo.core.files import atomic_write_text, check_writable
from dgmrl_sumo.core.paths import CHECKPOINTS_DIR, EXPERIMENTS_DIR, PROJECT_ROOT, display
from dgmrl_sumo.drivers.reference import BENCHMARK_DRIVERS
from dgmrl_sumo.evaluation.evaluate import evaluate_prior, evaluate_run, recorded_episodes, recorded_run_episodes
from dgmrl_sumo.evaluation.runs import Unreadable, default_roots, find_runs
from dgmrl_sumo.evaluation.stats import (
    MIN_SEEDS_FOR_IQM,
    PairedComparison,
    aggregate,
    iqm_of_seeds,
    paired_runs,
    paired_seeds,
    paired_with_baseline,
    pooled,
)
from dgmrl_sumo.rollout.episodes import EpisodeResult, iter_episodes
from dgmrl_sumo.scenarios.catalogue import scenario_names

BENCH_COLUMNS = ["method", "scenario", "episodes", "success_rate", "success_std", "ci_low", "ci_high",
                 "collision_rate", "timeout_rate", "mean_time_to_goal_s", "seeds", "iqm", "iqm_ci_low", "iqm_ci_high"]
TABLE1_METHODS = {"gail": "GAIL", "ppo": "PPO", "sac_lstm": "SAC", "eprl": "EPRL", "dgmrl": "DGMRL"}
TABLE2_METHODS = {"dgmrl_gcn": "GCN", "dgmrl_gcn_gru": "GCN+GRU", "dgmrl": "STC-DGNN"}
TABLE3_METHODS = {"dgmrl_concat": "Concat", "dgmrl": "Attention"}
#: Tables II and III under the gate recipe: the ablated encoder is the gated prior's (GCN: prior_gate's shared prior)
TABLE2_GATE_METHODS = {"prior_gate": "GCN", "dgmrl_gcn_gru_gate": "GCN+GRU", "dgmrl_gate": "STC-DGNN"}
TABLE3_GATE_METHODS = {"dgmrl_concat_gate": "Concat", "dgmrl_gate": "Attention"}
ABLATION_SCENARIOS = ("left_turn", "roundabout_hard")  # the paper's Tables II and III
PRIOR_ROW = "prior"  # a scenario's committed expert prior, driving alone
#: methods beside the paper's in Table I, shown where they have runs (no "make train" hint where they have none)
OTHER_METHODS = {"dgmrl_gate": "DGMRL, gate recipe (not in the paper)", "eprl_gate": "EPRL, gate recipe (not in the paper)",
                 "dgmrl_cautious_gate": "DGMRL, cautious gate recipe (not in the paper)",
                 "eprl_cautious_gate": "EPRL, cautious gate recipe (not in the paper)",
                 "dgmrl_auto_gate": "DGMRL, cautious gate, acting rule chosen on validation (not in the paper)",
                 "eprl_auto_gate": "EPRL, cautious gate, acting rule chosen on validation (not in the paper)",
                 "prior_gate": "prior gate (not in the paper)", "gail_val": "GAIL, best.pt chosen on validation",
                 "ppo_val": "PPO, best.pt chosen on validation", "sac_lstm_val": "SAC, best.pt chosen on validation"}
ROW_LABELS = {PRIOR_ROW: "expert prior alone", **TABLE1_METHODS, **OTHER_METHODS}
HEAD_TO_HEAD = (("dgmrl", "eprl"), ("dgmrl_gate", "eprl_gate"), ("dgmrl_cautious_gate", "eprl_cautious_gate"),
                ("dgmrl_auto_gate", "eprl_auto_gate"))  # the paper's key claim, on the same seeds and episodes
PAPER_DIR = EXPERIMENTS_DIR / "paper_reference"


def reference_episodes(episodes: int, workers: int, progress: bool,
                       scenarios: list[str] | None = None) -> dict[tuple[str, str], list[EpisodeResult]]:
    """{(driver, scenario): test episodes 0..episodes-1} of each benchmark driver on each scenario
    (default: every scenario of the catalogue)."""
    out = {}
    seeds = list(range(episodes))
    for scenario in scenarios or scenario_names():
        for driver in BENCHMARK_DRIVERS:
            out[(driver, scenario)] = list(tqdm(
                iter_episodes(scenario, driver, seeds, workers=workers, env_kwargs={"split": "test"}),
                total=episodes, desc=f"{driver} {scenario}", disable=not progress, unit="ep", leave=False))
    return out


def prior_episodes(episodes: int, workers: int, progress: bool) -> dict[tuple[str, str], list[EpisodeResult]]:
    """{("prior", scenario): test episodes 0..episodes-1} of every scenario with a committed prior."""
    return {(PRIOR_ROW, s): evaluate_prior(CHECKPOINTS_DIR / s / "prior.pt", s, episodes, workers, progress)
            for s in scenario_names() if (CHECKPOINTS_DIR / s / "prior.pt").is_file()}


def _fmt_rate(row: dict | None, broken: bool = False) -> str:
    if row is None:
        return "broken (Runs not evaluated)" if broken else "not trained"
    spread = row.get("success_std", math.nan)
    std = "" if math.isnan(spread) else f" ± {spread:.3f}"
    return f"{row['success_rate']:.3f}{std} [{row['ci_low']:.2f}, {row['ci_high']:.2f}]"


def _read_paper_table(name: str) -> list[dict]:
    path = PAPER_DIR / name
    if not path.is_file():
        return []
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _iqm_section(rows: list[dict], overall: dict[str, dict]) -> list[str]:
    """bench.md lines: the IQM of every row with enough seeds and of each method over scenarios."""
    lines = [f"## Interquartile mean over seeds (methods with {MIN_SEEDS_FOR_IQM} or more seeds)", ""]
    cells = [(r["method"], r["scenario"], r["seeds"], r) for r in rows if not math.isnan(r.get("iqm", math.nan))]
    cells += [(m, f"all ({o['scenarios']} scenarios)", o["seeds"], o) for m, o in sorted(overall.items())]
    if not cells:
        return lines + [f"No method has {MIN_SEEDS_FOR_IQM} seeds yet (`make train SEED=k` for more).", ""]
    lines += ["IQM: mean of the middle 50% of the seeds' success rates; [95% stratified-bootstrap interval, "
              "resampling seeds within each scenario], as the `rliable` library computes them.", "",
              "| method | scenario | seeds | IQM |", "|---|---|---|---|"]
    for method, scenario, seeds, r in cells:
        lines.append(f"| {ROW_LABELS.get(method, method)} | {scenario} | {seeds} | "
                     f"{r['iqm']:.3f} [{r['iqm_ci_low']:.2f}, {r['iqm_ci_high']:.2f}] |")
    return lines + [""]


def format_markdown(rows: list[dict], episodes: int, paired: list[PairedComparison] | None = None, *,
                    overall: dict[str, dict] | None = None, skipped: list[str] | None = None,
                    versus: list[tuple[str, PairedComparison, dict[str, PairedComparison]]] | None = None,
                    vs_prior: list[tuple[PairedComparison, float, float]] | None = None,
                    csv_path: Path | None = None, broken: set[tuple[str, str]] | None = None,
                    records: list[str] | None = None) -> str:
    """bench.md: our tables (with reference drivers and not-trained rows), the paired comparisons
    with constant_speed, of DGMRL with EPRL (`versus`) and of each KL run with its prior (`vs_prior`:
    the comparison, the run's and the prior's success rates over the paired seeds), IQMs (`overall`: per method over scenarios), the paper's figures and the
    runs that could not be evaluated (`skipped`, one line each; `broken`: their (method, scenario),
    whose cells say so unless another seed was evaluated), the runs listed from their records
    (`records`, their folders); `csv_path`: the bench.csv it goes with."""
    broken = broken or set()
    by_key = {(r["method"], r["scenario"]): r for r in rows}
    scenarios = scenario_names()
    lines = [
        "# Benchmark: success rate on held-out test traffic",
        "",
        f"Each cell: success rate (mean over seeds, ± their standard deviation where there are several) "
        f"[95% Wilson interval over the pooled episodes]; "
        f"{episodes} test episodes per seed. Produced by `make bench EPISODES={episodes}`.",
        "",
        "## Table I (ours, SUMO)",
        "",
        "| method | " + " | ".join(scenarios) + " | seeds |",
        "|---|" + "---|" * (len(scenarios) + 1),
    ]
    others = [m for m in OTHER_METHODS if any((m, s) in by_key or (m, s) in broken for s in scenarios)]
    methods = [*BENCHMARK_DRIVERS, PRIOR_ROW, *TABLE1_METHODS, *others]
    not_trained = []
    for m in methods:
        cells = [_fmt_rate(by_key.get((m, s)), (m, s) in broken) for s in scenarios]
        seeds = sorted({str(by_key[(m, s)]["seeds"]) for s in scenarios if (m, s) in by_key}) or ["0"]
        lines.append(f"| {ROW_LABELS.get(m, m)} | " + " | ".join(cells) + f" | {'/'.join(seeds)} |")
        for s in scenarios:
            if (m, s) not in by_key and (m, s) not in broken and m in TABLE1_METHODS:
                not_trained.append(f"make train SCEN={s} ALGO={m}")
    shown_csv = display(csv_path) if csv_path else "results/bench.csv"
    lines += ["", f"Collision / timeout rates and mean time to goal are in `{shown_csv}`.", ""]
    if paired:
        lines += ["## Paired with constant_speed (same test episodes)", "",
                  "wins: episodes the method succeeds in and constant_speed fails; losses: the reverse; "
                  "p: exact two-sided McNemar test on those discordant episodes.", "",
                  "| method | scenario | episodes | wins | losses | p |", "|---|---|---|---|---|---|"]
        for c in paired:
            lines.append(f"| {ROW_LABELS.get(c.method, c.method)} | {c.scenario} | {c.episodes} | "
                         f"{c.wins} | {c.losses} | {c.p_value:.2g} |")
        lines.append("")
    if versus:
        lines += ["## DGMRL against EPRL (same seeds, same test episodes)", "",
                  "Seed k of DGMRL paired with seed k of EPRL, episode by episode (under the paper's recipe and "
                  "under the gate recipe), pooled over the seeds and per seed. wins: episodes DGMRL succeeds "
                  "in and EPRL fails; losses: the reverse; p: exact two-sided McNemar test.", "",
                  "| methods | scenario | seeds | episodes | wins | losses | p |", "|---|---|---|---|---|---|---|"]
        for baseline, all_seeds, per_seed in versus:
            pair = f"{ROW_LABELS.get(all_seeds.method, all_seeds.method)} vs {ROW_LABELS.get(baseline, baseline)}"
            for seeds, c in (("pooled", all_seeds), *per_seed.items()):
                lines.append(f"| {pair} | {c.scenario} | {seeds} | {c.episodes} | {c.wins} | {c.losses} | "
                             f"{c.p_value:.2g} |")
        lines.append("")
    if vs_prior:
        lines += ["## Against its own prior (same seeds, same test episodes)", "",
                  "Each run trained with a prior (KL-regularised or gated) paired, episode by episode, with that prior.pt, "
                  "driving alone. wins: episodes the run succeeds in and its prior fails; losses: the reverse; "
                  "p: exact two-sided McNemar test.", "",
                  "| method | scenario | episodes | method's success | prior's success | wins | losses | p |",
                  "|---|---|---|---|---|---|---|---|"]
        for c, rate, prior_rate in vs_prior:
            lines.append(f"| {ROW_LABELS.get(c.method, c.method)} | {c.scenario} | {c.episodes} | {rate:.3f} | "
                         f"{prior_rate:.3f} | {c.wins} | {c.losses} | {c.p_value:.2g} |")
        lines.append("")
    lines += _iqm_section(rows, overall or {})
    scen = [s for s in ABLATION_SCENARIOS if s in scenarios]
    tables = (("Table II: graph encoder (ours)", TABLE2_METHODS, "dgmrl", True),
              ("Table III: fusion (ours)", TABLE3_METHODS, "dgmrl", True),
              ("Table II under the gate recipe: the gated prior's graph encoder (not in the paper)",
               TABLE2_GATE_METHODS, "dgmrl_gate", False),
              ("Table III under the gate recipe: the gated prior's fusion (not in the paper)",
               TABLE3_GATE_METHODS, "dgmrl_gate", False))
    for title, table, full_model, hint in tables:
        ablated = [m for m in table if m != full_model]
        if not any((m, s) in by_key or (m, s) in broken for m in ablated for s in scen):
            if hint:
                lines += [f"## {title}", "", "No ablation runs yet: " + ", ".join(
                    f"`make train SCEN={s} ALGO={m}`" for m in ablated for s in scen) + ".", ""]
            continue
        lines += [f"## {title}", "", "| variant | " + " | ".join(scen) + " |", "|---|" + "---|" * len(scen)]
        for m, label in table.items():
            shown = label if hint else f"{label} (`{m}`)"
            lines.append(f"| {shown} | " + " | ".join(_fmt_rate(by_key.get((m, s)), (m, s) in broken)
                                                     for s in scen) + " |")
        lines.append("")
    lines += ["## The paper's figures (SMARTS simulator, not ours)", "",
              "Printed in the DGMRL paper, Tables I-III, over 200 test episodes on SMARTS scenarios. "
              "For comparison only.", ""]
    for name in ("paper_table1.csv", "paper_table2_graph_encoder.csv", "paper_table3_fusion.csv"):
        table = _read_paper_table(name)
        if not table:
            continue
        cols = list(table[0])
        lines += ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        for row in table:
            lines.append("| " + " | ".join(row[c] for c in cols) + " |")
        lines.append("")
    if not_trained:
        lines += ["## Not trained yet", "", "Train them with:", ""] + [f"    {c}" for c in not_trained] + [""]
    if records:
        lines += ["## Runs listed from their records", "",
                  "No weights of these runs are here: their rows use the test episodes their export stored "
                  "(same seeds, same scenario files).", ""] + [f"- {r}" for r in records] + [""]
    if skipped:
        lines += ["## Runs not evaluated", ""] + [f"- {line}" for line in skipped] + [""]
    return "\n".join(lines)


def write_table_csv(rows: list[dict], columns: list[str], path: Path) -> None:
    """A results table as CSV: floats to 4 decimals, NaN as an empty cell."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns)
    writer.writeheader()
    for r in rows:
        writer.writerow({k: (round(v, 4) if isinstance(v, float) and not math.isnan(v) else
                             ("" if isinstance(v, float) else v)) for k, v in r.items()})
    atomic_write_text(path, buf.getvalue())


def write_results(rows: list[dict], out_dir: Path, episodes: int,
                  paired: list[PairedComparison] | None = None, **sections) -> tuple[Path, Path]:
    """results/bench.{csv,md}; `sections` go to format_markdown (overall, skipped)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = out_dir / "bench.csv", out_dir / "bench.md"
    write_table_csv(rows, BENCH_COLUMNS, csv_path)
    atomic_write_text(md_path, format_markdown(rows, episodes, paired, csv_path=csv_path, **sections))
    return csv_path, md_path


def _skip(line: str) -> str:
    print(f"bench: skipped {line}", file=sys.stderr)
    return line


def run_bench(episodes: int = 200, workers: int = 2, roots: list[Path] | None = None,
              out_dir: Path | None = None, progress: bool = True, with_reference: bool = True) -> list[dict]:
    """Evaluate every run found plus the reference drivers; write results/bench.{csv,md}."""
    if episodes < 1:
        raise UserInputError(f"--episodes: must be >= 1, got {episodes}")
    roots = roots or default_roots() + committed_roots()
    out_dir = check_writable(out_dir or PROJECT_ROOT / "results", "--out", folder=True)
    reference = {**reference_episodes(episodes, workers, progress),
                 **prior_episodes(episodes, workers, progress)} if with_reference else {}
    rows = [aggregate(driver, scenario, [results]) for (driver, scenario), results in reference.items()]
    groups: dict[tuple[str, str], dict[str, list[EpisodeResult]]] = {}  # (method, scenario) -> seed folder -> episodes
    own_priors: dict[tuple[str, str], dict[str, list[EpisodeResult]]] = {}  # the same, of each run's prior.pt
    unreadable: list[Unreadable] = []
    runs = find_runs(roots, unreadable, records=True)
    skipped = [_skip(u.line()) for u in unreadable]  # named, not left to look "not trained"
    broken = {(u.method, u.scenario) for u in unreadable if u.method}
    records = []
    for ref in runs:
        try:
            results = (recorded_run_episodes(ref.path, episodes)[0] if ref.record else
                       evaluate_run(ref.path, episodes=episodes, workers=workers, progress=progress)[0])
        except (UserInputError, WorkerFailed, OSError) as exc:  # one broken run must not hide the others
            reason = f"cannot be read ({exc.strerror or exc})" if isinstance(exc, OSError) else str(exc)
            skipped.append(_skip(f"{display(ref.path)}: {reason}" if display(ref.path) not in reason else reason))
            broken.add((ref.method, ref.scenario))
            continue
        groups.setdefault((ref.method, ref.scenario), {})[ref.seed_name] = results
        if ref.record:
            records.append(display(ref.path))
        prior, prior_record = ref.path / "prior.pt", ref.path / "prior_eval.csv"
        if prior.is_file() or (ref.record and prior_record.is_file()):
            try:
                own_priors.setdefault((ref.method, ref.scenario), {})[ref.seed_name] = (
                    evaluate_prior(prior, ref.scenario, episodes, workers, progress) if prior.is_file() else
                    recorded_episodes(prior_record, prior_record.with_suffix(".json"), ref.scenario,
                                      list(range(episodes))))
            except (UserInputError, WorkerFailed) as exc:
                named = str(exc) if display(prior.parent) in str(exc) else f"{display(prior)}: {exc}"
                skipped.append(_skip(named))
    per_seed = {key: list(seeds.values()) for key, seeds in sorted(groups.items())}
    rows += [aggregate(m, s, runs) for (m, s), runs in per_seed.items()]
    overall = {}
    for method in sorted({m for m, _ in groups}):
        tasks = [runs for (m, _), runs in per_seed.items() if m == method]
        if len(tasks) > 1 and not math.isnan(iqm_of_seeds(tasks)["iqm"]):
            overall[method] = {**iqm_of_seeds(tasks), "scenarios": len(tasks), "seeds": sum(map(len, tasks))}
    paired = [paired_with_baseline(m, s, runs, reference[("constant_speed", s)])
              for (m, s), runs in per_seed.items() if ("constant_speed", s) in reference]
    versus = []
    for method, baseline in HEAD_TO_HEAD:
        for s in scenario_names():
            if (method, s) in groups and (baseline, s) in groups:
                per_seed = paired_seeds(method, s, groups[(method, s)], groups[(baseline, s)])
                versus.append((baseline, pooled(method, s, per_seed.values()), per_seed))
    vs_prior = [(paired_runs(m, s, groups[(m, s)], priors),
                 aggregate(m, s, [groups[(m, s)][seed] for seed in priors])["success_rate"],
                 aggregate(PRIOR_ROW, s, list(priors.values()))["success_rate"])
                for (m, s), priors in sorted(own_priors.items()) if priors]
    csv_path, md_path = write_results(rows, out_dir, episodes, paired, overall=overall, skipped=skipped,
                                      versus=versus, vs_prior=vs_prior, broken=broken, records=records)
    if progress:
        print(f"wrote {display(csv_path)} and {display(md_path)}")
    return rows


def given_roots(runs: list[str] | None, campaigns: list[str] | None = None) -> list[Path] | None:
    """The folders of --runs (None: the defaults), each of which must exist; the run folders of
    --campaign files come first, before --runs or the defaults."""
    for r in runs or []:
        if not Path(r).is_dir():
            raise UserInputError(f"--runs {r}: no such folder")
    roots = [Path(r) for r in runs] if runs else None
    if campaigns:
        roots = campaign_roots(campaigns) + (roots or default_roots() + committed_roots())
    return roots


def main_bench(args) -> int:
    roots = given_roots(args.runs, args.campaign)
    run_bench(episodes=args.episodes, workers=args.workers, roots=roots,
              out_dir=Path(args.out) if args.out else None, progress=not args.quiet,
              with_reference=not args.no_reference)
    md = (Path(args.out) if args.out else PROJECT_ROOT / "results") / "bench.md"
    print(md.read_text())
    return 0
