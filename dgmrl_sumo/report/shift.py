"""`bench --shift NAME` (`make bench-shift`): how the committed policies hold up under the
distribution shifts of experiments/shifts.yaml (denser or sparser traffic, aggressive drivers,
edited roads), for evaluation only: no policy is trained or chosen on a shift.

Each cell is a method on a scenario under a shift, on the held-out test episodes 0 .. N-1, paired
episode by episode with the same policy in distribution on the same episode seeds (seed folder k
with seed folder k; exact McNemar), with the reference drivers and each scenario's prior as rows.
Episodes are kept in the evaluation store under the shifted scenario's digest (the contents of its
files and the shift's name): a rerun drives nothing, an edited shift or file drives its cells again.
A shift that does not fit a scenario (the ego's route not on the new network), or that a policy
cannot see (its config fixes the density the shift changes), refuses those cells on one line each.
Writes results/shift.{csv,md,png}.
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

from dgmrl_sumo.core.config import available_algos
from dgmrl_sumo.core.errors import UserInputError, WorkerFailed
from dgmrl_sumo.core.files import atomic_file, atomic_write_text, check_writable
from dgmrl_sumo.core.paths import CHECKPOINTS_DIR, PROJECT_ROOT, display
from dgmrl_sumo.drivers.reference import REFERENCE_DRIVERS
from dgmrl_sumo.envs.spec import env_kwargs_of
from dgmrl_sumo.evaluation.evaluate import evaluate_policy, evaluate_run, run_eval_key
from dgmrl_sumo.evaluation.runs import Unreadable, find_runs
from dgmrl_sumo.evaluation.stats import aggregate, paired_runs
from dgmrl_sumo.report.bench import PRIOR_ROW, ROW_LABELS, given_roots, write_table_csv
from dgmrl_sumo.rollout.episodes import EpisodeResult
from dgmrl_sumo.scenarios.catalogue import Scenario, get_scenario, scenario_names
from dgmrl_sumo.scenarios.shifts import Shift, ShiftCatalogue, check_shifted, load_shifts

IN_DISTRIBUTION = "in_distribution"  # the shift column of the unshifted rows
OK, REFUSED, NOT_APPLICABLE, NOT_TRAINED, BROKEN = "ok", "refused", "n/a", "not trained", "broken"
SHIFT_COLUMNS = ["shift", "method", "scenario", "status", "episodes", "seeds", "success_rate", "in_distribution",
                 "delta", "ci_low", "ci_high", "wins", "losses", "p_value", "collision_rate", "timeout_rate", "reason"]


@dataclass
class BenchedPolicy:
    """One seed of a method on its scenario, as the evaluation drives it."""

    method: str
    scenario: str
    seed_name: str
    driver: str | dict  # a reference driver's name, or load_policy's keywords
    run: Path | None = None  # a trained run: in distribution, its exported eval.csv serves too
    fixed_density: str | None = None  # the density its config fixes over the scenario's

    def label(self) -> str:
        return f"{ROW_LABELS.get(self.method, self.method)}{f' {self.seed_name}' if self.run else ''}"


@dataclass
class Cell:
    shift: str
    method: str
    scenario: str
    status: str
    reason: str = ""
    shifted: dict[str, list[EpisodeResult]] = field(default_factory=dict)  # seed folder -> episodes
    in_distribution: dict[str, list[EpisodeResult]] = field(default_factory=dict)

    def refuse(self, status: str, reason: str) -> None:
        """Mark the cell refused (or broken) and say why on stderr, one line."""
        self.status, self.reason = status, reason
        print(f"bench --shift: {status} {self.shift}/{self.scenario}/{self.method}: {reason}", file=sys.stderr)


def check_methods(catalogue: ShiftCatalogue) -> None:
    known = [*REFERENCE_DRIVERS, PRIOR_ROW, *available_algos()]
    for method in catalogue.methods:
        if method not in known:
            raise UserInputError(f"{display(catalogue.path)}: methods: unknown {method!r} (choose from {', '.join(known)})")


def benched_policies(methods: tuple[str, ...], roots: list[Path], skipped: list[str]
                     ) -> dict[tuple[str, str], list[BenchedPolicy]]:
    """{(method, scenario): its policies}: reference drivers, committed priors, every seed of a run
    under the roots; a run that cannot be read goes to `skipped`, one line."""
    out: dict[tuple[str, str], list[BenchedPolicy]] = {}
    for scenario in scenario_names():
        for method in methods:
            if method in REFERENCE_DRIVERS:
                out[(method, scenario)] = [BenchedPolicy(method, scenario, "", method)]
            elif method == PRIOR_ROW and (prior := CHECKPOINTS_DIR / scenario / "prior.pt").is_file():
                out[(method, scenario)] = [BenchedPolicy(method, scenario, "", {"prior": str(prior)})]
    unreadable: list[Unreadable] = []
    for ref in find_runs(roots, unreadable):
        if ref.method not in methods:
            continue
        try:
            _, checkpoint, config = run_eval_key(ref.path)
        except (UserInputError, OSError) as exc:
            skipped.append(f"{display(ref.path)}: {exc}")
            continue
        out.setdefault((ref.method, ref.scenario), []).append(BenchedPolicy(
            ref.method, ref.scenario, ref.seed_name, {"checkpoint": str(checkpoint)}, ref.path,
            env_kwargs_of(config).get("density")))
    skipped += [u.line() for u in unreadable if u.method is None or u.method in methods]
    return out


def plan_cells(shifts: list[Shift], methods: tuple[str, ...],
               policies: dict[tuple[str, str], list[BenchedPolicy]]) -> list[tuple[Cell, Scenario | None]]:
    """Every (cell, shifted scenario to drive or None), decided before any episode: n/a, not
    trained and refused cells get their status and reason here."""
    planned = []
    for shift in shifts:
        for scenario in scenario_names():
            shifted = shift.applied(get_scenario(scenario))
            unfit = check_shifted(shifted) if shifted is not None else None
            for method in methods:
                cell = Cell(shift.name, method, scenario, OK)
                ours = policies.get((method, scenario), [])
                if shifted is None:
                    cell.status, cell.reason = NOT_APPLICABLE, f"{shift.name} names no change for {scenario}"
                elif not ours:
                    cell.status = NOT_TRAINED
                elif unfit:
                    cell.refuse(REFUSED, unfit)
                elif shift.changes[scenario].changes_traffic and (fixed := next(
                        (p for p in ours if p.fixed_density), None)):
                    cell.refuse(REFUSED, f"{fixed.label()} was trained with env.density {fixed.fixed_density!r} "
                                         "fixed, which would override the shift's traffic")
                planned.append((cell, shifted if cell.status == OK else None))
    return planned


def _one_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]


def drive_cells(planned: list[tuple[Cell, Scenario | None]], policies: dict[tuple[str, str], list[BenchedPolicy]],
                episodes: int, workers: int, progress: bool, skipped: list[str]) -> list[Cell]:
    """Every cell's episodes, under its shift and in distribution (from the store where it has them)."""
    in_distribution: dict[tuple[str, str, str], list[EpisodeResult] | str] = {}  # or why it failed

    def unshifted(p: BenchedPolicy) -> list[EpisodeResult] | str:
        key = (p.method, p.scenario, p.seed_name)
        if key not in in_distribution:
            try:
                in_distribution[key] = (evaluate_run(p.run, episodes=episodes, workers=workers, progress=progress)[0]
                                        if p.run else evaluate_policy(p.driver, p.scenario, episodes, workers, progress))
            except (UserInputError, WorkerFailed, RuntimeError) as exc:
                in_distribution[key] = f"{p.label()} on {p.scenario} in distribution: {_one_line(exc)}"
                skipped.append(in_distribution[key])
        return in_distribution[key]

    cells = []
    for cell, scenario in planned:
        cells.append(cell)
        if cell.status != OK:
            continue
        for p in policies[(cell.method, cell.scenario)]:
            base = unshifted(p)
            if isinstance(base, str):
                cell.refuse(BROKEN, base)
                break
            try:
                cell.shifted[p.seed_name] = evaluate_policy(
                    p.driver, scenario, episodes, workers, progress, shift=cell.shift,
                    desc=f"{cell.shift}: {p.label()} {cell.scenario}")
            except (UserInputError, WorkerFailed, RuntimeError) as exc:
                cell.refuse(REFUSED, _one_line(exc))
                break
            cell.in_distribution[p.seed_name] = base
    return cells


def shift_rows(cells: list[Cell]) -> list[dict]:
    """The csv rows: one per cell, and one per (method, scenario) in distribution (shift in_distribution)."""
    rows, seen = [], {}
    for c in cells:
        row = {"shift": c.shift, "method": c.method, "scenario": c.scenario, "status": c.status, "reason": c.reason}
        if c.status == OK:
            shifted = aggregate(c.method, c.scenario, list(c.shifted.values()))
            base = aggregate(c.method, c.scenario, [c.in_distribution[s] for s in c.shifted])
            pair = paired_runs(c.method, c.scenario, c.shifted, c.in_distribution)
            row.update({k: shifted[k] for k in ("episodes", "seeds", "success_rate", "ci_low", "ci_high",
                                                "collision_rate", "timeout_rate")})
            row.update({"in_distribution": base["success_rate"], "delta": shifted["success_rate"] - base["success_rate"],
                        "wins": pair.wins, "losses": pair.losses, "p_value": pair.p_value})
            seen.setdefault((c.method, c.scenario), {"shift": IN_DISTRIBUTION, "status": OK, "reason": "",
                                                     **{k: base[k] for k in SHIFT_COLUMNS if k in base}})
        rows.append(row)
    return [*seen.values(), *rows]


def _cell_text(row: dict | None) -> str:
    if row is None:
        return "—"
    if row["status"] != OK:
        return row["status"]
    seeds = f"{row['seeds']} seeds; " if row["seeds"] > 1 else ""
    return (f"{row['success_rate']:.3f} ({seeds}{row['delta']:+.3f}; {row['wins']} / {row['losses']}, "
            f"p = {row['p_value']:.2g})")


def format_markdown(rows: list[dict], shifts: list[Shift], episodes: int, command: str, shifts_file: Path,
                    skipped: list[str], csv_path: Path, png_path: Path) -> str:
    """shift.md: the table in distribution, one per shift, the refused cells and the runs not evaluated."""
    scenarios = scenario_names()
    methods = list(dict.fromkeys(r["method"] for r in rows))
    by_key = {(r["shift"], r["method"], r["scenario"]): r for r in rows}

    def table(shift: str, cell) -> list[str]:
        lines = ["| method | " + " | ".join(scenarios) + " |", "|---|" + "---|" * len(scenarios)]
        for m in methods:
            lines.append(f"| {ROW_LABELS.get(m, m)} | "
                         + " | ".join(cell(by_key.get((shift, m, s))) for s in scenarios) + " |")
        return lines + [""]

    lines = ["# Generalisation: success under distribution shifts", "",
             f"The committed policies and the reference drivers on {episodes} held-out test episodes "
             f"(episode i: test traffic seed 1000 + i) under each shift of `{display(shifts_file)}`, and "
             "in distribution on the very same episode seeds. Evaluation only: no policy was trained or "
             f"chosen on a shift. Produced by `{command}`; every number is in `{display(csv_path)}`, "
             f"the figure is `{display(png_path)}`.", "",
             "Cell: success rate under the shift (change against in distribution; wins / losses: episodes "
             "succeeded only under the shift / only in distribution; p: exact two-sided McNemar test on "
             "them). Several seeds: their mean, each seed paired with itself. n/a: the shift does not "
             "apply to the scenario; refused: one line below says why.", "",
             "## In distribution", ""]
    lines += table(IN_DISTRIBUTION, lambda r: "—" if r is None else
                   f"{r['success_rate']:.3f} [{r['ci_low']:.2f}, {r['ci_high']:.2f}]")
    for shift in shifts:
        changes = "; ".join(f"{s}: {c.summary()}" for s, c in shift.changes.items())
        lines += [f"## {shift.name}: {shift.description}", "", changes + ".", ""]
        lines += table(shift.name, _cell_text)
    refused = [r for r in rows if r["status"] in (REFUSED, BROKEN)]
    if refused:
        lines += ["## Refused cells", ""] + [f"- {r['shift']} / {r['scenario']} / {ROW_LABELS.get(r['method'], r['method'])}: "
                                             f"{r['reason']}" for r in refused] + [""]
    if skipped:
        lines += ["## Runs not evaluated", ""] + [f"- {line}" for line in skipped] + [""]
    return "\n".join(lines)


def write_csv(rows: list[dict], path: Path) -> None:
    write_table_csv(rows, SHIFT_COLUMNS, path)


def plot_shift(rows: list[dict], shifts: list[Shift], path: Path) -> None:
    """One panel per scenario: success in distribution and under each shift, one line per method
    (a gap where a cell is n/a or refused)."""
    import matplotlib  # deferred: slow to import, only for plots

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after matplotlib.use

    columns = [IN_DISTRIBUTION, *(s.name for s in shifts)]
    scenarios = scenario_names()
    methods = list(dict.fromkeys(r["method"] for r in rows))
    by_key = {(r["shift"], r["method"], r["scenario"]): r for r in rows if r["status"] == OK}
    fig, axes = plt.subplots(1, len(scenarios), figsize=(3.6 * len(scenarios), 3.8), dpi=120, sharey=True, squeeze=False)
    for ax, scenario in zip(axes[0], scenarios):
        for method in methods:
            rates = [by_key[(c, method, scenario)]["success_rate"] if (c, method, scenario) in by_key else math.nan
                     for c in columns]
            ax.plot(range(len(columns)), rates, marker="o", label=ROW_LABELS.get(method, method))
        ax.set_xticks(range(len(columns)), ["in dist." if c == IN_DISTRIBUTION else c for c in columns],
                      rotation=30, ha="right", fontsize=8)
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(scenario)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("success rate (test episodes)")
    axes[0][-1].legend(loc="lower left", fontsize=7)
    fig.tight_layout()
    with atomic_file(path) as fh:
        fig.savefig(fh, format="png")
    plt.close(fig)


def run_shift_bench(shift_names: list[str], episodes: int = 100, workers: int = 2, roots: list[Path] | None = None,
                    out_dir: Path | None = None, progress: bool = True, shifts_file: str | Path | None = None,
                    with_reference: bool = True) -> list[dict]:
    """The shift table of `shift_names` (or `all`); returns its csv rows. Every input is checked,
    and every refusal decided, before the first episode."""
    if episodes < 1:
        raise UserInputError(f"--episodes: must be >= 1, got {episodes}")
    catalogue = load_shifts(shifts_file)
    check_methods(catalogue)
    shifts = catalogue.select(shift_names)
    out_dir = check_writable(out_dir or PROJECT_ROOT / "results", "--out", folder=True)
    methods = tuple(m for m in catalogue.methods
                    if with_reference or not (m in REFERENCE_DRIVERS or m == PRIOR_ROW))
    skipped: list[str] = []
    policies = benched_policies(methods, roots or [CHECKPOINTS_DIR], skipped)
    planned = plan_cells(shifts, methods, policies)
    cells = drive_cells(planned, policies, episodes, workers, progress, skipped)
    rows = shift_rows(cells)
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path, md_path, png_path = out_dir / "shift.csv", out_dir / "shift.md", out_dir / "shift.png"
    command = " ".join(["python -m dgmrl_sumo bench", *(f"--shift {n}" for n in shift_names), f"--episodes {episodes}",
                        *([f"--shifts {display(catalogue.path)}"] if shifts_file else [])])
    write_csv(rows, csv_path)
    atomic_write_text(md_path, format_markdown(rows, shifts, episodes, command, catalogue.path, skipped, csv_path,
                                               png_path))
    plot_shift(rows, shifts, png_path)
    if progress:
        print(f"wrote {display(csv_path)}, {display(md_path)} and {display(png_path)}")
    return rows


def main_shift(args) -> int:
    run_shift_bench(args.shift, episodes=args.episodes, workers=args.workers,
                    roots=given_roots(args.runs, args.campaign), out_dir=Path(args.out) if args.out else None,
                    progress=not args.quiet, shifts_file=args.shifts, with_reference=not args.no_reference)
    print((Path(args.out) if args.out else PROJECT_ROOT / "results").joinpath("shift.md").read_text())
    return 0
