"""Evaluation determinism, the Wilson interval, bench tables, demos files and curves."""
import math

import numpy as np
import pytest
import yaml

import dgmrl_sumo.report.bench as bench
from dgmrl_sumo.buffers.demos import history_indices, load_demos, save_demos
from dgmrl_sumo.evaluation.evaluate import read_eval_csv, write_eval_csv
from dgmrl_sumo.evaluation.runs import find_runs
from dgmrl_sumo.evaluation.stats import aggregate, mcnemar_exact_p, paired_with_baseline, wilson_interval
from dgmrl_sumo.report.bench import format_markdown, run_bench
from dgmrl_sumo.report.plot import mean_std_on_grid, plot_curves
from dgmrl_sumo.rollout.episodes import EpisodeResult, iter_episodes


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4) and hi == pytest.approx(0.9433, abs=1e-4)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == pytest.approx(1.0)
    lo, hi = wilson_interval(100, 200)
    assert lo < 0.5 < hi and hi - lo == pytest.approx(0.1370, abs=1e-3)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def _episode(seed, success, collision=False):
    return EpisodeResult(seed=seed, traffic_seed=1000 + seed, success=success, collision=collision,
                         timeout=not success and not collision, ret=1.0 if success else (-1.0 if collision else 0.0),
                         length=100, time_to_goal_s=10.0 if success else float("nan"))


def test_aggregate_means_over_seeds_and_pools_the_interval():
    seed_a = [_episode(i, i < 8) for i in range(10)]
    seed_b = [_episode(i, i < 4, collision=i >= 4) for i in range(10)]
    row = aggregate("dgmrl", "left_turn", [seed_a, seed_b])
    assert row["success_rate"] == pytest.approx(0.6) and row["episodes"] == 20 and row["seeds"] == 2
    assert (row["ci_low"], row["ci_high"]) == pytest.approx(wilson_interval(12, 20))
    assert row["collision_rate"] == pytest.approx(0.3) and row["timeout_rate"] == pytest.approx(0.1)
    assert row["mean_time_to_goal_s"] == pytest.approx(10.0)


def test_eval_csv_round_trip(tmp_path):
    results = [_episode(i, i % 2 == 0, collision=i % 3 == 1) for i in range(6)]
    write_eval_csv(tmp_path / "eval.csv", results)
    back = read_eval_csv(tmp_path / "eval.csv")
    assert [(r.seed, r.success, r.collision, r.timeout, r.length) for r in back] == \
        [(r.seed, r.success, r.collision, r.timeout, r.length) for r in results]
    assert all(math.isnan(b.time_to_goal_s) == math.isnan(r.time_to_goal_s) for b, r in zip(back, results))


@pytest.mark.slow
def test_evaluation_is_deterministic_whatever_the_workers():
    seeds = list(range(4))

    def rows(workers):
        return [{k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in r.row().items()}
                for r in iter_episodes("roundabout_easy", "constant_speed", seeds, workers=workers,
                                       env_kwargs={"split": "test"})]

    one, two = rows(1), rows(2)
    assert one == two
    assert all(1000 <= r["traffic_seed"] < 1050 for r in one)


def _fabricated_run(root, scenario, method, seed, rows):
    run = root / scenario / method / f"seed{seed}"
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints" / "best.pt").write_bytes(b"fake")
    (run / "config.yaml").write_text(yaml.safe_dump({"scenario": scenario, "method": method}))
    lines = ["step,episode,return,success,success_rate_20,length,wall_s,collision"]
    lines += [f"{s},{i + 1},0,0,{r},10,1,0" for i, (s, r) in enumerate(rows)]
    (run / "training_log.csv").write_text("\n".join(lines) + "\n")
    return run


def test_bench_over_fabricated_runs(tmp_path, monkeypatch):
    root = tmp_path / "runs"
    _fabricated_run(root, "left_turn", "dgmrl", 0, [(100, 0.2), (200, 0.5)])
    _fabricated_run(root, "left_turn", "dgmrl", 1, [(100, 0.4), (300, 0.9)])
    _fabricated_run(root, "roundabout_hard", "dgmrl_gcn", 0, [(100, 0.1)])
    found = find_runs([root])
    assert sorted((r.method, r.scenario, r.seed_name) for r in found) == [
        ("dgmrl", "left_turn", "seed0"), ("dgmrl", "left_turn", "seed1"), ("dgmrl_gcn", "roundabout_hard", "seed0")]
    fake = {"seed0": [_episode(i, i < 3) for i in range(4)], "seed1": [_episode(i, i < 1) for i in range(4)]}
    monkeypatch.setattr(bench, "evaluate_run", lambda path, **kw: (fake[path.name], {}))
    rows = run_bench(episodes=4, roots=[root], out_dir=tmp_path / "results", progress=False, with_reference=False)
    by_key = {(r["method"], r["scenario"]): r for r in rows}
    assert by_key[("dgmrl", "left_turn")]["success_rate"] == pytest.approx(0.5)
    assert by_key[("dgmrl", "left_turn")]["seeds"] == 2
    csv_text = (tmp_path / "results" / "bench.csv").read_text()
    assert csv_text.splitlines()[0] == ("method,scenario,episodes,success_rate,success_std,ci_low,ci_high,"
                                        "collision_rate,timeout_rate,mean_time_to_goal_s,seeds,"
                                        "iqm,iqm_ci_low,iqm_ci_high")
    md = (tmp_path / "results" / "bench.md").read_text()
    assert "| DGMRL | 0.500" in md and "not trained" in md and "make train SCEN=left_turn ALGO=eprl" in md
    assert "SMARTS" in md and "0.965" in md  # the paper's figures, labelled
    assert "Table II" in md and "| GCN |" in md


def test_mcnemar_exact_known_values():
    assert mcnemar_exact_p(0, 0) == 1.0 and mcnemar_exact_p(5, 5) == 1.0
    assert mcnemar_exact_p(6, 0) == pytest.approx(2 / 64)  # all 6 discordant pairs one way
    assert mcnemar_exact_p(39, 16) == pytest.approx(0.00267, abs=2e-5)
    assert mcnemar_exact_p(16, 39) == mcnemar_exact_p(39, 16)


def test_paired_comparison_matches_episodes_by_seed(tmp_path, monkeypatch):
    baseline = [_episode(i, i % 2 == 0) for i in range(6)]  # succeeds on 0, 2, 4
    seed_a = [_episode(i, i < 4) for i in reversed(range(6))]  # order must not matter
    seed_b = [_episode(i, i == 1) for i in range(6)]
    c = paired_with_baseline("dgmrl", "left_turn", [seed_a, seed_b], baseline)
    # seed a: wins on 1, 3; losses on 4. seed b: wins on 1; losses on 0, 2, 4
    assert (c.episodes, c.wins, c.losses) == (12, 3, 4)
    assert c.p_value == pytest.approx(mcnemar_exact_p(3, 4))

    root = tmp_path / "runs"
    _fabricated_run(root, "left_turn", "dgmrl", 0, [(100, 0.2)])
    monkeypatch.setattr(bench, "evaluate_run", lambda path, **kw: ([_episode(i, True) for i in range(6)], {}))
    monkeypatch.setattr(bench, "reference_episodes", lambda *a, **kw: {
        ("expert", "left_turn"): [_episode(i, True) for i in range(6)], ("constant_speed", "left_turn"): baseline})
    monkeypatch.setattr(bench, "prior_episodes", lambda *a, **kw: {})
    rows = run_bench(episodes=6, roots=[root], out_dir=tmp_path / "results", progress=False)
    assert [(r["method"], r["success_rate"]) for r in rows] == [("expert", 1.0), ("constant_speed", 0.5), ("dgmrl", 1.0)]
    md = (tmp_path / "results" / "bench.md").read_text()
    assert "| DGMRL | left_turn | 6 | 3 | 0 | 0.25 |" in md


@pytest.mark.parametrize("dgmrl, eprl", [("dgmrl", "eprl"), ("dgmrl_gate", "eprl_gate")])
def test_dgmrl_is_paired_with_eprl_seed_by_seed(tmp_path, monkeypatch, dgmrl, eprl):
    root = tmp_path / "runs"
    for method in (dgmrl, eprl):
        for seed in (0, 1):
            _fabricated_run(root, "roundabout_hard", method, seed, [(100, 0.5)])
    _fabricated_run(root, "roundabout_hard", dgmrl, 2, [(100, 0.5)])  # no EPRL seed 2: left out of the pairs
    outcomes = {(dgmrl, "seed0"): [1, 1, 0, 1], (dgmrl, "seed1"): [0, 1, 1, 1], (dgmrl, "seed2"): [1, 1, 1, 1],
                (eprl, "seed0"): [1, 0, 0, 0], (eprl, "seed1"): [1, 1, 0, 1]}
    monkeypatch.setattr(bench, "evaluate_run", lambda path, **kw: (
        [_episode(i, bool(ok)) for i, ok in enumerate(outcomes[(path.parent.name, path.name)])], {}))
    run_bench(episodes=4, roots=[root], out_dir=tmp_path / "results", progress=False, with_reference=False)
    md = (tmp_path / "results" / "bench.md").read_text()
    pair = f"{bench.ROW_LABELS[dgmrl]} vs {bench.ROW_LABELS[eprl]}"
    # seed 0: wins on episodes 1, 3; seed 1: wins on 2, loses on 0
    assert "DGMRL against EPRL" in md
    assert f"| {pair} | roundabout_hard | pooled | 8 | 3 | 1 | 0.62 |" in md
    assert f"| {pair} | roundabout_hard | seed0 | 4 | 2 | 0 | 0.5 |" in md
    assert f"| {pair} | roundabout_hard | seed1 | 4 | 1 | 1 | 1 |" in md
    assert "seed2 |" not in md.split("DGMRL against EPRL")[1].split("##")[0]


def test_kl_runs_are_paired_with_their_own_prior(tmp_path, monkeypatch):
    root = tmp_path / "runs"
    dgmrl = _fabricated_run(root, "left_turn", "dgmrl", 0, [(100, 0.5)])
    (dgmrl / "prior.pt").write_bytes(b"left_turn prior")
    _fabricated_run(root, "left_turn", "sac_lstm", 0, [(100, 0.5)])  # no prior: not paired
    committed = tmp_path / "checkpoints"
    (committed / "left_turn").mkdir(parents=True)
    (committed / "left_turn" / "prior.pt").write_bytes(b"left_turn prior")
    monkeypatch.setattr(bench, "CHECKPOINTS_DIR", committed)
    monkeypatch.setattr(bench, "evaluate_run", lambda path, **kw: ([_episode(i, i != 3) for i in range(4)], {}))
    prior_outcomes = [True, False, False, True]  # the run wins 1 and 2, loses 3
    evaluated = []

    def fake_prior(path, scenario, episodes, workers, progress):
        evaluated.append((path.parent.name, scenario))
        return [_episode(i, ok) for i, ok in enumerate(prior_outcomes)]

    monkeypatch.setattr(bench, "evaluate_prior", fake_prior)
    monkeypatch.setattr(bench, "reference_episodes", lambda *a, **kw: {})
    rows = run_bench(episodes=4, roots=[root], out_dir=tmp_path / "results", progress=False)
    assert sorted(evaluated) == [("left_turn", "left_turn"), ("seed0", "left_turn")]
    assert ("prior", "left_turn", 0.5) in [(r["method"], r["scenario"], r["success_rate"]) for r in rows]
    md = (tmp_path / "results" / "bench.md").read_text()
    assert "| expert prior alone | 0.500 [" in md
    assert "| DGMRL | left_turn | 4 | 0.750 | 0.500 | 2 | 1 | 1 |" in md
    assert "| SAC | left_turn" not in md.split("Against its own prior")[1].split("##")[0]
    assert "ALGO=prior" not in md


def test_markdown_lists_untrained_methods():
    md = format_markdown([], 200)
    assert md.count("not trained") >= 20 and "make train SCEN=roundabout_hard ALGO=gail" in md


def test_plot_curves_writes_pngs(tmp_path):
    root = tmp_path / "runs"
    _fabricated_run(root, "left_turn", "dgmrl", 0, [(100, 0.2), (200, 0.6)])
    _fabricated_run(root, "left_turn", "dgmrl", 1, [(100, 0.4), (200, 1.0)])
    grid, mean, std = mean_std_on_grid([(np.array([100.0, 200.0]), np.array([0.2, 0.6])),
                                        (np.array([100.0, 200.0]), np.array([0.4, 1.0]))], points=3)
    assert list(grid) == [0.0, 100.0, 200.0]
    assert mean == pytest.approx([0.0, 0.3, 0.8]) and std == pytest.approx([0.0, 0.1, 0.2])
    written = plot_curves([root], tmp_path / "results")
    assert [p.name for p in written] == ["curves_left_turn.png"]
    assert written[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_history_indices_clamp_at_episode_starts():
    idx = history_indices(np.array([0, 3]), 5, 3)
    assert idx.tolist() == [[0, 0, 0], [0, 0, 1], [0, 1, 2], [3, 3, 3], [3, 3, 4]]


def test_demos_round_trip_rebuilds_stacks(tmp_path):
    rng = np.random.default_rng(0)

    def episode(n):
        return {"bev": [rng.integers(0, 255, (3, 80, 80), dtype=np.uint8) for _ in range(n)],
                "node_features": [rng.random((10, 8), dtype=np.float32) for _ in range(n)],
                "adjacency": [rng.random((10, 10), dtype=np.float32) for _ in range(n)],
                "node_mask": [np.ones(10, np.float32) for _ in range(n)],
                "actions": [rng.uniform(-1, 1, 2).astype(np.float32) for _ in range(n)]}

    eps = [episode(4), episode(9)]
    save_demos(tmp_path / "d.npz", eps, {"scenario": "left_turn", "episodes": 2})
    data = load_demos(tmp_path / "d.npz")
    assert data["bev"].shape == (13, 9, 80, 80) and data["node_features"].shape == (13, 7, 10, 8)
    # step 5 of the second episode (row 4 + 5): frames 3, 4, 5 of that episode, oldest first
    assert np.array_equal(data["bev"][9][:3], eps[1]["bev"][3]) and np.array_equal(data["bev"][9][6:], eps[1]["bev"][5])
    # first step of an episode: history padded with its own first frame, not the previous episode's
    assert all(np.array_equal(data["node_features"][4][k], eps[1]["node_features"][0]) for k in range(7))
    assert np.array_equal(data["actions"][4], eps[1]["actions"][0])
    with pytest.raises(Exception, match="not a demonstrations file"):
        (tmp_path / "bad.npz").write_bytes(b"garbage")
        load_demos(tmp_path / "bad.npz")


def test_a_method_beside_the_papers_gets_a_table_row_only_where_it_has_runs():
    episodes = [EpisodeResult(seed=i, traffic_seed=1000 + i, success=i < 3, collision=i >= 3, timeout=False, ret=0.0,
                              length=10, time_to_goal_s=1.0) for i in range(4)]
    assert "prior gate" not in format_markdown([], 4)
    md = format_markdown([aggregate("prior_gate", "left_turn", [episodes])], 4)
    table1 = md.split("## Table I")[1].split("##")[0]
    assert "| prior gate (not in the paper) | 0.750 [" in table1
    assert "ALGO=prior_gate" not in md  # no hint to train it where it has no run
