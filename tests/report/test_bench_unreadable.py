"""`bench` names a run it cannot read as broken, never as "not trained", in one line, and goes on
with the others; its report names the bench.csv it wrote (issue 28, item 4)."""
import os

import pytest
import yaml
from helpers.cli import one_line, run_cli
from helpers.runs import broken_run, fake_checkpoint_run, fake_episodes

import dgmrl_sumo.report.bench as bench
from dgmrl_sumo.evaluation.evaluate import run_eval_key, write_stored
from dgmrl_sumo.evaluation.runs import find_runs
from dgmrl_sumo.rollout.episodes import EpisodeResult


def _run(root, method, seed, scenario="left_turn", config=True, checkpoint="file"):
    run = root / scenario / method / f"seed{seed}"
    (run / "checkpoints").mkdir(parents=True)
    best = run / "checkpoints" / "best.pt"
    if checkpoint == "file":
        best.write_bytes(b"weights")
    else:  # a link to a checkpoint that is gone
        os.symlink(run / "gone.pt", best)
    if config:
        (run / "config.yaml").write_text(yaml.safe_dump({"scenario": scenario, "method": method}))
    return run


def _episodes(n=4):
    return [EpisodeResult(i, 1000 + i, i % 2 == 0, False, i % 2 == 1, 1.0, 10, 1.0) for i in range(n)]


@pytest.fixture
def runs(tmp_path, monkeypatch):
    root = tmp_path / "runs"
    _run(root, "dgmrl", 0)
    monkeypatch.setattr(bench, "evaluate_run", lambda path, **kw: (_episodes(), {}))
    return root


def test_a_checkpoint_without_config_and_a_dangling_one_are_named_broken(runs, tmp_path, capsys):
    no_config = _run(runs, "eprl", 0, config=False)
    dangling = _run(runs, "ppo", 0, checkpoint="dangling")
    unreadable = []
    assert [r.method for r in find_runs([runs], unreadable)] == ["dgmrl"]
    assert sorted(u.path for u in unreadable) == sorted([no_config, dangling])
    bench.run_bench(episodes=4, roots=[runs], out_dir=tmp_path / "results", progress=False, with_reference=False)
    err = capsys.readouterr().err
    assert err.count("bench: skipped") == 2 and "seed0: broken run folder: checkpoints/best.pt without a config.yaml" in err
    md = (tmp_path / "results" / "bench.md").read_text()
    notes = md.split("## Runs not evaluated", 1)[1]
    assert str(no_config.relative_to(tmp_path)) in notes and "not a readable file" in notes
    table1 = md.split("## Table I", 1)[1].split("\n\n", 2)[1]
    eprl_row = next(line for line in table1.splitlines() if line.startswith("| EPRL |"))
    assert eprl_row.count("broken") == 1 and "make train SCEN=left_turn ALGO=eprl" not in md


def test_a_run_it_may_not_read_is_skipped_in_one_line(runs, tmp_path, monkeypatch, capsys):
    def refuse(path, **kw):
        raise PermissionError(13, "Permission denied", str(path / "checkpoints" / "best.pt"))

    monkeypatch.setattr(bench, "evaluate_run", refuse)
    bench.run_bench(episodes=4, roots=[runs], out_dir=tmp_path / "results", progress=False, with_reference=False)
    assert "cannot be read (Permission denied)" in capsys.readouterr().err
    assert "broken" in (tmp_path / "results" / "bench.md").read_text()


def test_the_report_names_the_csv_it_wrote(runs, tmp_path):
    out = tmp_path / "elsewhere"
    bench.run_bench(episodes=4, roots=[runs], out_dir=out, progress=False, with_reference=False)
    md = (out / "bench.md").read_text()
    assert "results/bench.csv" not in md and f"{out.name}/bench.csv`" in md


@pytest.mark.slow
def test_bench_reports_a_broken_run_in_one_line_and_goes_on(tmp_path):
    cache = tmp_path / "cache"
    good = fake_checkpoint_run(tmp_path / "runs", 0)
    key = run_eval_key(good)[0]
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("DGMRL_CACHE", str(cache))
        write_stored(*key.store_files(), key, {r.seed: r for r in fake_episodes(range(4))})
    broken_run(tmp_path / "runs", seed=1)
    proc = run_cli("bench", "--runs", tmp_path / "runs", "--no-reference", "--episodes", 4, "--workers", 2,
                   "--out", tmp_path / "results", "--quiet", env={"DGMRL_CACHE": str(cache)})
    assert proc.returncode == 0, proc.stderr[-2000:]
    line = one_line(proc)
    assert line.startswith("bench: skipped") and "seed1" in line and "cannot be read as a checkpoint" in line
    md = (tmp_path / "results" / "bench.md").read_text()
    assert "| DGMRL | 0.500 [" in md and "## Runs not evaluated" in md and "seed1" in md
