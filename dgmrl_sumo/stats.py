"""Aggregate statistics over seeds and tasks: interquartile mean with stratified-bootstrap intervals.

The method of Agarwal et al., "Deep RL at the Edge of the Statistical Precipice" (NeurIPS 2021),
as its `rliable` library computes it, written here with numpy (rliable pins old versions of
`arch` and pulls seaborn): the IQM is the mean of the middle 50% of all run scores (scipy's
`trim_mean(scores, 0.25)`: int(n / 4) scores cut from each end), and the 95% interval is the
percentile interval of the IQM over bootstrap samples that resample runs with replacement within
each task (stratified: every sample keeps each task's number of runs).
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

MIN_SEEDS_FOR_IQM = 3
BOOTSTRAP_SAMPLES = 10_000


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
