"""IQM and stratified-bootstrap intervals (dgmrl_sumo.evaluation.stats) and their use in bench (issue 14, item 8)."""
import math

import numpy as np
import pytest

from dgmrl_sumo.evaluation.stats import aggregate, iqm, iqm_of_seeds, stratified_bootstrap_ci
from dgmrl_sumo.report.bench import format_markdown
from dgmrl_sumo.rollout.episodes import EpisodeResult


def test_iqm_cuts_a_quarter_from_each_end():
    assert iqm([1, 2, 3, 4]) == pytest.approx(2.5)  # cuts 1 and 4
    assert iqm([0, 0, 1, 1, 1, 1, 10, 100]) == pytest.approx(1.0)  # outliers on both sides gone
    assert iqm([3, 1, 2]) == pytest.approx(2.0)  # n = 3: int(0.75) = 0 cut, the plain mean
    assert iqm([5, 0, 9, 1, 7]) == pytest.approx((1 + 5 + 7) / 3)  # n = 5: one cut from each end
    assert iqm(np.array([[1, 2, 3, 4], [4, 4, 0, 8]]), axis=1) == pytest.approx([2.5, 4.0])


def test_bootstrap_of_identical_scores_is_a_point():
    assert stratified_bootstrap_ci([[0.7, 0.7, 0.7]], samples=200) == pytest.approx((0.7, 0.7, 0.7))


def test_bootstrap_is_stratified_by_task():
    # every run of task A scores 0, of task B 1: a sample keeps 3 runs of each task, so its IQM is
    # always 0.5; resampling all six runs together would give IQMs from 0 to 1
    point, low, high = stratified_bootstrap_ci([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]], samples=500)
    assert (point, low, high) == pytest.approx((0.5, 0.5, 0.5))


def test_bootstrap_interval_brackets_the_iqm_and_is_reproducible():
    scores = [[0.2, 0.5, 0.6, 0.9], [0.4, 0.45, 0.8]]
    point, low, high = stratified_bootstrap_ci(scores, samples=2000, seed=3)
    assert point == pytest.approx(iqm([0.2, 0.5, 0.6, 0.9, 0.4, 0.45, 0.8]))
    assert 0.2 <= low < point < high <= 0.9
    assert stratified_bootstrap_ci(scores, samples=2000, seed=3) == (point, low, high)
    with pytest.raises(ValueError):
        stratified_bootstrap_ci([[0.5], []])


def _seed(rate, n=10):
    return [EpisodeResult(seed=i, traffic_seed=1000 + i, success=i < rate * n, collision=False,
                          timeout=i >= rate * n, ret=0.0, length=10, time_to_goal_s=1.0) for i in range(n)]


def test_bench_rows_get_an_iqm_from_three_seeds():
    two = aggregate("dgmrl", "left_turn", [_seed(0.5), _seed(0.7)])
    assert math.isnan(two["iqm"]) and math.isnan(two["iqm_ci_low"])
    four = aggregate("dgmrl", "left_turn", [_seed(0.1), _seed(0.5), _seed(0.7), _seed(1.0)])
    assert four["iqm"] == pytest.approx(0.6) and four["iqm_ci_low"] <= 0.6 <= four["iqm_ci_high"]
    overall = iqm_of_seeds([[_seed(0.1), _seed(0.5), _seed(0.7)], [_seed(0.2), _seed(0.2), _seed(0.3)]])
    assert overall["iqm"] == pytest.approx(iqm([0.1, 0.5, 0.7, 0.2, 0.2, 0.3]))
    md = format_markdown([four], 10, overall={"dgmrl": {**overall, "scenarios": 2, "seeds": 6}})
    assert "| DGMRL | left_turn | 4 | 0.600 [" in md and "| DGMRL | all (2 scenarios) | 6 |" in md
    assert "No method has 3 seeds yet" in format_markdown([two], 10)
