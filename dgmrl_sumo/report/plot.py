"""`make plot`: training curves as the paper's Fig. 5 (success rate over the last `log.window` episodes,
20 by default: training_log.csv's success_rate_20 column, named after that default)."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.files import atomic_file, check_writable
from dgmrl_sumo.core.paths import PROJECT_ROOT, display
from dgmrl_sumo.evaluation.runs import default_roots, find_runs

GRID_POINTS = 200


def load_curve(log_csv: Path) -> tuple[np.ndarray, np.ndarray]:
    """(steps, windowed success rate) of a training_log.csv; a file that is not one is a UserInputError."""
    import pandas as pd  # deferred: slow to import, only for plots

    try:
        df = pd.read_csv(log_csv)
        return df["step"].to_numpy(dtype=float), df["success_rate_20"].to_numpy(dtype=float)
    except (OSError, ValueError, KeyError, pd.errors.ParserError) as exc:  # EmptyDataError is a ValueError
        reason = f"no column {exc}" if isinstance(exc, KeyError) else str(exc).splitlines()[0]
        raise UserInputError(f"{display(log_csv)}: not a training log ({reason})") from None


def mean_std_on_grid(curves: list[tuple[np.ndarray, np.ndarray]], points: int = GRID_POINTS):
    """Seeds' curves as step functions on a common grid up to the shortest run: (grid, mean, std)."""
    end = min(c[0][-1] for c in curves)
    grid = np.linspace(0.0, end, points)
    values = []
    for steps, rate in curves:
        idx = np.searchsorted(steps, grid, side="right") - 1
        values.append(np.where(idx >= 0, rate[np.clip(idx, 0, None)], 0.0))
    arr = np.stack(values)
    return grid, arr.mean(axis=0), arr.std(axis=0)


def plot_curves(roots: list[Path] | None = None, out_dir: Path | None = None) -> list[Path]:
    """One PNG per scenario with a mean +- std line per method; returns the files written."""
    import matplotlib  # deferred: slow to import, only for plots

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after matplotlib.use

    roots = roots or default_roots()
    out_dir = check_writable(out_dir or PROJECT_ROOT / "results", "--out", folder=True)
    groups: dict[str, dict[str, list]] = {}
    for ref in find_runs(roots):
        log = ref.path / "training_log.csv"
        if log.is_file():
            try:
                steps, rate = load_curve(log)
            except UserInputError as exc:  # one broken log must not hide the other curves
                print(f"plot: skipped {exc}", file=sys.stderr)
                continue
            if len(steps):
                groups.setdefault(ref.scenario, {}).setdefault(ref.method, []).append((steps, rate))
    if not groups:
        raise UserInputError(f"plot: no training_log.csv under {', '.join(display(r) for r in roots)} (train first)")
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for scenario, methods in sorted(groups.items()):
        fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
        for method, curves in sorted(methods.items()):
            grid, mean, std = mean_std_on_grid(curves)
            ax.plot(grid, mean, label=f"{method} ({len(curves)} seed{'s' if len(curves) > 1 else ''})")
            ax.fill_between(grid, np.clip(mean - std, 0, 1), np.clip(mean + std, 0, 1), alpha=0.2)
        ax.set_xlabel("environment steps")
        ax.set_ylabel("success rate (last 20 episodes)")
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(scenario)
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
        fig.tight_layout()
        path = out_dir / f"curves_{scenario}.png"
        with atomic_file(path) as fh:
            fig.savefig(fh, format="png")
        plt.close(fig)
        written.append(path)
    return written


def main_plot(args) -> int:
    from dgmrl_sumo.report.bench import given_roots  # deferred: bench pulls in the evaluation stack

    for path in plot_curves(given_roots(args.runs, args.campaign), Path(args.out) if args.out else None):
        print(f"wrote {display(path)}")
    return 0
