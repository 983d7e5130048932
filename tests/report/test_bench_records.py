"""`bench` lists runs kept as records (config and stored test episodes, no weights) from those
episodes, refuses a record it cannot trust in one line, and prefers weights where a root has them."""
import dataclasses
import json

import pytest
import yaml

import dgmrl_sumo.report.bench as bench
from dgmrl_sumo.evaluation.evaluate import EvalKey, recorded_run_episodes, scenario_digest, write_stored
from dgmrl_sumo.evaluation.runs import find_runs
from dgmrl_sumo.rollout.episodes import EpisodeResult


def _episodes(successes: list[bool]) -> dict[int, EpisodeResult]:
    return {i: EpisodeResult(i, 1000 + i, ok, not ok, False, 1.0 if ok else -1.0, 100, 10.0 if ok else float("nan"))
            for i, ok in enumerate(successes)}


def _record(root, method, seed, successes, scenario="left_turn", prior=None, scenario_sha=None):
    run = root / scenario / method / f"seed{seed}"
    run.mkdir(parents=True)
    (run / "config.yaml").write_text(yaml.safe_dump({"scenario": scenario, "method": method, "seed": seed}))
    key = EvalKey("f" * 16, scenario, scenario_sha or scenario_digest(scenario), "test")
    write_stored(run / "eval.csv", run / "eval.json", key, _episodes(successes))
    if prior is not None:
        write_stored(run / "prior_eval.csv", run / "prior_eval.json", dataclasses.replace(key, checkpoint_sha="e" * 16),
                     _episodes(prior))
    return run


def test_a_record_is_read_as_its_stored_episodes(tmp_path):
    run = _record(tmp_path, "dgmrl_concat_gate", 0, [True, False, True, True])
    results, config = recorded_run_episodes(run, episodes=3)
    assert [r.success for r in results] == [True, False, True] and config["method"] == "dgmrl_concat_gate"
    with pytest.raises(bench.UserInputError, match="holds 4 of the 5 test episodes"):
        recorded_run_episodes(run, episodes=5)


def test_records_are_found_only_on_request_and_weights_win(tmp_path):
    records, weights = tmp_path / "records", tmp_path / "runs"
    _record(records, "dgmrl_concat_gate", 0, [True])
    _record(records, "dgmrl_concat_gate", 1, [True])
    trained = weights / "left_turn" / "dgmrl_concat_gate" / "seed1"
    (trained / "checkpoints").mkdir(parents=True)
    (trained / "checkpoints" / "best.pt").write_bytes(b"weights")
    (trained / "config.yaml").write_text(yaml.safe_dump({"scenario": "left_turn"}))
    assert [r.path for r in find_runs([records, weights])] == [trained]
    found = {r.seed_name: r for r in find_runs([records, weights], records=True)}
    assert found["seed0"].record and found["seed0"].path.parent.parent.parent == records
    assert not found["seed1"].record and found["seed1"].path == trained


def test_bench_lists_records_with_their_prior_and_names_them(tmp_path, monkeypatch):
    root = tmp_path / "records"
    _record(root, "dgmrl_concat_gate", 0, [True, True, False, True], prior=[True, False, False, True])
    _record(root, "dgmrl_gate", 0, [True, False, False, True])
    monkeypatch.setattr(bench, "evaluate_run", lambda *a, **k: pytest.fail("a record has no weights to drive"))
    rows = bench.run_bench(episodes=4, roots=[root], out_dir=tmp_path / "out", progress=False, with_reference=False)
    rates = {r["method"]: r["success_rate"] for r in rows}
    assert rates == {"dgmrl_concat_gate": 0.75, "dgmrl_gate": 0.5}
    md = (tmp_path / "out" / "bench.md").read_text()
    assert "## Runs listed from their records" in md and "dgmrl_concat_gate/seed0" in md.split("from their records")[1]
    gate_table3 = md.split("## Table III under the gate recipe", 1)[1].split("\n\n", 2)[1]
    assert "| Concat (`dgmrl_concat_gate`) | 0.750" in gate_table3 and "| Attention (`dgmrl_gate`) | 0.500" in gate_table3
    against_prior = md.split("## Against its own prior", 1)[1].split("\n\n", 3)[2]
    assert "| dgmrl_concat_gate | left_turn | 4 | 0.750 | 0.500 | 1 | 0 |" in against_prior


def test_a_record_of_changed_scenario_files_is_skipped_in_one_line(tmp_path, capsys):
    root = tmp_path / "records"
    stale = _record(root, "dgmrl_concat_gate", 0, [True] * 4, scenario_sha="0" * 16)
    bench.run_bench(episodes=4, roots=[root], out_dir=tmp_path / "out", progress=False, with_reference=False)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "other files of left_turn" in err[0] and str(stale.name) in err[0]
    md = (tmp_path / "out" / "bench.md").read_text()
    assert "## Runs listed from their records" not in md and "broken" in md


def test_an_unreadable_record_is_named(tmp_path):
    run = _record(tmp_path, "dgmrl_gate", 0, [True])
    (run / "eval.json").write_text(json.dumps({"scenario": "roundabout_hard", "split": "test"}))
    with pytest.raises(bench.UserInputError, match="not a record of left_turn's test episodes"):
        recorded_run_episodes(run, episodes=1)
    (run / "eval.csv").write_text("seed,success\n0,1\n")
    with pytest.raises(bench.UserInputError, match="eval.csv: not a readable record"):
        recorded_run_episodes(run, episodes=1)
