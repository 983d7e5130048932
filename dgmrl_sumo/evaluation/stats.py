"""Statistics of test episodes: rates of one run (`summarise`), a bench row over seeds with its
Wilson interval (`aggregate`), paired comparisons on the same episodes (exact McNemar), and the
interquartile mean over seeds and tasks with stratified-bootstrap intervals.

The IQM follows the method of Agarwal et al., "Deep RL at the Edge of the Statistical Precipice" (NeurIPS 2021),
as its `rliable` library computes it, written here with numpy (rliable pins old versions of
`arch` and pulls seaborn): the IQM is the mean of the middle 50% of all run scores (scipy's
`trim_mean(scores, 0.25)`: int(n / 4) scores cut from each end), and the 95% interval is the
percentile interval of the IQM over bootstrap samples that resample runs with replacement within
each task (stratified: every sample keeps each task's number of runs).
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from dgmrl_sumo.rollout.episodes import EpisodeResult

MIN_SEEDS_FOR_IQM = 3
BOOTSTRAP_SAMPLES = 10_000


def summarise(results: list[EpisodeResult]) -> dict[str, float]:
    """Success, collision and timeout rates, mean time to goal and mean return (NaN when empty)."""
    n = len(results)
    ttg = [r.time_to_goal_s for r in results if r.success]
    return {
        "episodes": n,
        "success_rate": sum(r.success for r in results) / n if n else float("nan"),
        "collision_rate": sum(r.collision for r in results) / n if n else float("nan"),
        "timeout_rate": sum(r.timeout for r in results) / n if n else float("nan"),
        "mean_time_to_goal_s": float(np.mean(ttg)) if ttg else float("nan"),
        "mean_return": float(np.mean([r.ret for r in results])) if n else float("nan"),
    }



def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """95% Wilson score interval of a binomial proportion (0, 1 bounds for n = 0)."""
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def aggregate(method: str, scenario: str, per_seed: list[list[EpisodeResult]]) -> dict:
    """One bench row from the episodes of each seed."""
    episodes = [r for seed in per_seed for r in seed]
    pooled = summarise(episodes)
    lo, hi = wilson_interval(sum(r.success for r in episodes), len(episodes))
    seed_rates = [np.mean([r.success for r in s]) for s in per_seed]
    return {
        "method": method, "scenario": scenario, "episodes": pooled["episodes"],
        "success_rate": float(np.mean(seed_rates)),
        "success_std": float(np.std(seed_rates)) if len(per_seed) > 1 else float("nan"),
        "ci_low": lo, "ci_high": hi,
        **{k: pooled[k] for k in ("collision_rate", "timeout_rate", "mean_time_to_goal_s")},
        "seeds": len(per_seed),
        **iqm_of_seeds([per_seed]),
    }


def iqm_of_seeds(tasks: list[list[list[EpisodeResult]]]) -> dict:
    """IQM of the seeds' success rates with its 95% stratified-bootstrap interval (strata: the
    tasks, e.g. scenarios); NaN unless every task has MIN_SEEDS_FOR_IQM seeds or more."""
    if not tasks or min(len(t) for t in tasks) < MIN_SEEDS_FOR_IQM:
        return {"iqm": float("nan"), "iqm_ci_low": float("nan"), "iqm_ci_high": float("nan")}
    rates = [[float(np.mean([r.success for r in seed])) for seed in task] for task in tasks]
    point, low, high = stratified_bootstrap_ci(rates)
    return {"iqm": point, "iqm_ci_low": low, "iqm_ci_high": high}


def mcnemar_exact_p(wins: int, losses: int) -> float:
    """Two-sided exact McNemar p-value from the discordant pairs (binomial, p = 1/2)."""
    n, k = wins + losses, min(wins, losses)
    if n == 0:
        return 1.0
    return min(1.0, 2.0 * sum(math.comb(n, j) for j in range(k + 1)) / 2.0**n)


@dataclass
class PairedComparison:
    method: str
    scenario: str
    episodes: int  # pairs compared
    wins: int  # episodes the method succeeds in and the baseline fails
    losses: int  # the other way round
    p_value: float


def paired_with_baseline(method: str, scenario: str, per_seed: list[list[EpisodeResult]],
                         baseline: list[EpisodeResult]) -> PairedComparison:
    """Pair every episode of every seed with the baseline's episode of the same episode seed."""
    base = {r.seed: bool(r.success) for r in baseline}
    pairs = [(bool(r.success), base[r.seed]) for seed in per_seed for r in seed if r.seed in base]
    wins = sum(a and not b for a, b in pairs)
    losses = sum(b and not a for a, b in pairs)
    return PairedComparison(method, scenario, len(pairs), wins, losses, mcnemar_exact_p(wins, losses))


def paired_seeds(method: str, scenario: str, runs: dict[str, list[EpisodeResult]],
                 baseline_runs: dict[str, list[EpisodeResult]]) -> dict[str, PairedComparison]:
    """{seed folder: that seed of `runs` paired with the baseline's seed of the same name}, for the
    seeds both have."""
    return {s: paired_with_baseline(method, scenario, [runs[s]], baseline_runs[s])
            for s in sorted(set(runs) & set(baseline_runs))}


def paired_runs(method: str, scenario: str, runs: dict[str, list[EpisodeResult]],
                baseline_runs: dict[str, list[EpisodeResult]]) -> PairedComparison:
    """Two trained methods on the same episodes: each seed folder of `runs` paired with the
    baseline's folder of the same name (seed k with seed k), episode by episode seed, counts summed."""
    return pooled(method, scenario, paired_seeds(method, scenario, runs, baseline_runs).values())


def pooled(method: str, scenario: str, parts: Iterable[PairedComparison]) -> PairedComparison:
    """Paired comparisons (e.g. one per seed) as one: counts summed, McNemar on the sums."""
    parts = list(parts)
    wins, losses = sum(c.wins for c in parts), sum(c.losses for c in parts)
    return PairedComparison(method, scenario, sum(c.episodes for c in parts), wins, losses,
                            mcnemar_exact_p(wins, losses))


def iqm(scores: np.ndarray, axis: int = -1) -> np.ndarray | float:
    """Interquartile mean along `axis`: the mean after cutting int(n / 4) scores from each end."""
    x = np.sort(np.asarray(scores, dtype=float), axis=axis)
    n = x.shape[axis]
    cut = int(0.25 * n)
    return np.take(x, np.arange(cut, n - cut), axis=axis).mean(axis=axis)


def stratified_bootstrap_ci(tasks: Sequence[Sequence[float]], samples: int = BOOTSTRAP_SAMPLES,
                            confidence: float = 0.95, seed: int = 0) -> tuple[float, float, float]:
    """(IQM, low, high) over all runs of all tasks; `tasks[j]` holds the run scores of task j.

    Each bootstrap sample draws, for every task, as many runs as it has, with replacement.
    """
    if not tasks or any(len(t) == 0 for t in tasks):
        raise ValueError("stratified_bootstrap_ci: every task needs at least one run score")
    rng = np.random.default_rng(seed)
    point = float(iqm(np.concatenate([np.asarray(t, dtype=float) for t in tasks])))
    resampled = [rng.choice(np.asarray(t, dtype=float), size=(samples, len(t)), replace=True) for t in tasks]
    boot = iqm(np.concatenate(resampled, axis=1), axis=1)
    tail = 100.0 * (1.0 - confidence) / 2.0
    low, high = np.percentile(boot, [tail, 100.0 - tail])
    return point, float(low), float(high)
