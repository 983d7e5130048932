"""Campaigns: a two-run grid of tiny runs (DGMRL with a tiny prior, PPO) on the local and Ray backends.

The uninterrupted campaign is the reference: a campaign with its DGMRL run killed (kill -9, from
tests/faults/sitecustomize.py) in the middle must end with the same training log, last.pt and
evaluation once resumed, on the local backend (by the next `campaign run`) and on Ray (by the
task's retry, within the same `campaign run`).
"""
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from helpers import FAULTS
from helpers.campaign import KILL_AT, RAY_START_S, STEPS, alive, prepared, tiny_campaign, wait_for
from helpers.netns import loopback_only
from helpers.training import assert_same_tensors, log_without_wall_time

import dgmrl_sumo.campaign.runner as runner
import dgmrl_sumo.evaluation.evaluate as evaluate
from dgmrl_sumo.agents.common import load_checkpoint
from dgmrl_sumo.campaign.runner import export_campaign, run_campaign
from dgmrl_sumo.campaign.spec import committed_roots, load_campaign, select_runs
from dgmrl_sumo.campaign.status import campaign_status, same_settings
from dgmrl_sumo.campaign.worker import read_state
from dgmrl_sumo.cli import main
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import PROJECT_ROOT, display
from dgmrl_sumo.evaluation.runs import default_roots, find_runs
from dgmrl_sumo.evaluation.stats import aggregate
from dgmrl_sumo.report.bench import _fmt_rate, given_roots
from dgmrl_sumo.rollout.episodes import EpisodeResult
from dgmrl_sumo.training.resume_point import RESUME_POINT_FILE, read_resume_point

RUN_KEYS = ("agent", "step", "episodes", "rng", "torch_rng", "numpy_global_rng", "ep_return", "ep_length",
            "ep_seed", "ep_actions", "best_score", "recent")


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("DGMRL_CACHE", str(tmp_path / "cache"))  # the evaluation store, in every child too


def mtimes(folder: Path) -> dict:
    return {p: p.stat().st_mtime_ns for p in folder.rglob("*") if p.is_file() and p.name != "campaign_status.md"}


def assert_same_runs(campaign, reference):
    assert [read_state(r.run_dir).get("resumes", 0) for r in campaign.runs] == [1, 0]  # dgmrl resumed once
    for run, ref in zip(campaign.runs, reference.runs):
        assert log_without_wall_time(run.run_dir / "training_log.csv") == \
            log_without_wall_time(ref.run_dir / "training_log.csv"), run.name
        a, b = (load_checkpoint(r.run_dir / "checkpoints" / "last.pt") for r in (run, ref))
        for key in RUN_KEYS + (("buffer",) if run.method == "dgmrl" else ("rollout",)):
            assert_same_tensors(a[key], b[key], f"{run.name} {key}")
        assert (run.run_dir / "eval.csv").read_text() == (ref.run_dir / "eval.csv").read_text(), run.name


@pytest.mark.slow
def test_campaign_runs_to_the_end_then_does_nothing(reference, capsys):
    statuses = campaign_status(reference)
    assert [(s.spec.name, s.state, s.steps) for s in statuses] == [
        ("left_turn/dgmrl/seed0", "done", STEPS), ("left_turn/ppo/seed0", "done", STEPS)]
    assert all(s.test_success is not None for s in statuses)
    for run in reference.runs:
        assert load_checkpoint(run.run_dir / "checkpoints" / "last.pt")["step"] == STEPS
        config = yaml.safe_load((run.run_dir / "config.yaml").read_text())
        assert (config["method"], config["total_steps"], config["torch_threads"]) == (run.method, STEPS, 1)
    before = mtimes(reference.storage)
    capsys.readouterr()
    assert run_campaign(reference, parallel=2) == 0
    assert "nothing to do" in capsys.readouterr().out
    assert mtimes(reference.storage) == before  # nothing trained, evaluated or rewritten
    assert main(["campaign", "status", str(reference.path)]) == 0
    text = (reference.storage / "campaign_status.md").read_text()
    assert text in capsys.readouterr().out
    assert "2 of 2 runs done" in text and "| left_turn/ppo/seed0 | done | 300 / 300 |" in text


@pytest.mark.slow
def test_export_is_small_and_keeps_the_evaluation(reference, tmp_path, monkeypatch):
    written = export_campaign(reference, tmp_path / "checkpoints")
    assert written == [tmp_path / "checkpoints" / "left_turn" / m / "seed0" for m in ("dgmrl", "ppo")]
    dgmrl = written[0]
    assert {p.name for p in dgmrl.iterdir()} >= {"config.yaml", "training_log.csv", "prior.pt", "eval.csv"}
    [ck_file] = (dgmrl / "checkpoints").iterdir()
    ck = load_checkpoint(ck_file)
    assert "buffer" not in ck and ck["agent"]["acting_only"] and not {"critic_opt", "actor_opt"} & set(ck["agent"])

    def no_episodes(*args, **kwargs):
        raise AssertionError("the exported evaluation was not reused")

    monkeypatch.setattr(evaluate, "iter_episodes", no_episodes)
    results, _ = evaluate.evaluate_run(dgmrl, episodes=2, progress=False, store_dir=tmp_path / "empty")
    def outcomes(episodes):
        return [(r.seed, r.traffic_seed, r.success, r.collision, r.length) for r in episodes]

    assert outcomes(evaluate.read_eval_csv(reference.runs[0].run_dir / "eval.csv")) == outcomes(results)


@pytest.mark.slow
def test_export_goes_to_the_campaign_files_committed_folder(reference, tmp_path, capsys):
    """`campaign export FILE` writes where the file's `committed:` says, the folder its status reads
    exports from (checkpoints/ only when the file names none); `--to` overrides it."""
    committed = tmp_path / "records"
    file = tiny_campaign(tmp_path / "file", committed=str(committed))
    assert main(["campaign", "export", str(file), "--storage", str(reference.storage)]) == 0
    assert sorted(p.name for p in (committed / "left_turn").iterdir()) == ["dgmrl", "ppo"]
    fresh = load_campaign(file, storage=tmp_path / "empty")
    assert [s.committed for s in campaign_status(fresh)] == [committed / "left_turn" / m / "seed0" for m in ("dgmrl", "ppo")]
    assert main(["campaign", "export", str(file), "--storage", str(reference.storage), "--to", str(tmp_path / "to"),
                 "--only", "left_turn/ppo/*"]) == 0
    assert [p.name for p in (tmp_path / "to" / "left_turn").iterdir()] == ["ppo"]
    assert "exported 1 of 1 runs" in capsys.readouterr().out


@pytest.mark.slow
def test_a_committed_export_counts_as_done_unless_reproducing(reference, tmp_path, monkeypatch, capsys):
    committed = tmp_path / "committed"
    export_campaign(reference, committed)
    fresh = load_campaign(tiny_campaign(tmp_path / "fresh", committed=str(committed)))
    statuses = campaign_status(fresh)
    assert [(s.state, s.committed) for s in statuses] == [
        ("done", committed / "left_turn" / m / "seed0") for m in ("dgmrl", "ppo")]
    assert [s.test_success for s in statuses] == [s.test_success for s in campaign_status(reference)]
    capsys.readouterr()
    assert run_campaign(fresh) == 0
    assert "2 of 2 runs done" in capsys.readouterr().out
    assert not (fresh.storage / "left_turn").exists()  # nothing trained
    assert export_campaign(fresh, tmp_path / "again") == []  # only the storage's own runs are exported

    started = []
    monkeypatch.setattr(runner, "run_local", lambda jobs, parallel, report: started.extend(s.name for s, _ in jobs))
    assert run_campaign(fresh, reproduce=True) == 0
    assert started == ["left_turn/dgmrl/seed0", "left_turn/ppo/seed0"]

    longer = load_campaign(tiny_campaign(tmp_path / "longer", committed=str(committed), steps=STEPS + 100))
    assert [s.state for s in campaign_status(longer)] == ["pending", "pending"]  # other settings: another run
    (committed / "left_turn" / "ppo" / "seed0" / "eval.csv").unlink()
    assert [s.state for s in campaign_status(fresh)] == ["done", "pending"]  # an export not evaluated in full
    record = committed / "left_turn" / "dgmrl" / "seed0"
    for weights in (record / "checkpoints").iterdir():  # what a campaign that commits records keeps
        weights.unlink()
    dgmrl = campaign_status(fresh)[0]
    assert (dgmrl.state, dgmrl.committed) == ("pending", None) and display(record) in dgmrl.note
    assert dgmrl.test_success is not None and dgmrl.test_success == campaign_status(reference)[0].test_success


def test_settings_match_across_machines_and_keys_added_since():
    wanted = {"seed": 0, "device": "auto", "torch_threads": 2, "compile": True, "sac": {"lr": 5e-5, "alpha_lr": 3e-4}}
    assert same_settings({"seed": 0, "device": "cpu", "torch_threads": 1, "sac": {"lr": 5e-5}}, wanted)
    assert not same_settings({"seed": 1, "sac": {"lr": 5e-5}}, wanted)
    assert not same_settings({"seed": 0, "sac": {"lr": 1e-4}}, wanted)
    assert not same_settings({"seed": 0, "sac": {"lr": 5e-5, "device": "cpu"}}, {**wanted, "sac": {"lr": 5e-5, "device": "cuda"}})


def kill_env(monkeypatch, tmp_path) -> Path:
    """Children of this test kill -9 their DGMRL trainer once, at KILL_AT steps."""
    marker = tmp_path / "killed"
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(FAULTS), os.environ.get("PYTHONPATH")])))
    monkeypatch.setenv("DGMRL_TEST_KILL_METHOD", "dgmrl")
    monkeypatch.setenv("DGMRL_TEST_KILL_AT", str(KILL_AT))
    monkeypatch.setenv("DGMRL_TEST_KILL_MARKER", str(marker))
    return marker


@pytest.mark.slow
def test_killed_run_resumes_to_the_uninterrupted_result(request, tiny_prior, tmp_path, monkeypatch, capsys):
    marker = kill_env(monkeypatch, tmp_path)
    campaign = prepared(tmp_path, tiny_prior)
    assert run_campaign(campaign, parallel=2) == 1  # the other run goes on and finishes
    assert "left_turn/dgmrl/seed0: FAILED: worker process killed by SIGKILL" in capsys.readouterr().out
    assert int(marker.read_text()) == KILL_AT
    dgmrl, ppo = campaign_status(campaign)
    assert (dgmrl.state, ppo.state) == ("failed", "done") and "SIGKILL" in dgmrl.note
    assert load_checkpoint(campaign.runs[0].run_dir / "checkpoints" / "last.pt")["step"] == 100
    assert dgmrl.steps == 100  # where it resumes, whatever the log got to after last.pt
    assert run_campaign(campaign, parallel=2) == 0, read_state(campaign.runs[0].run_dir)  # resumes from last.pt
    assert [s.state for s in campaign_status(campaign)] == ["done", "done"]
    assert_same_runs(campaign, request.getfixturevalue("reference"))  # built meanwhile by another worker


def test_resume_point_is_last_json_only_when_written_with_last_pt(tmp_path):
    checkpoints = tmp_path / "checkpoints"
    checkpoints.mkdir()
    (checkpoints / "last.pt").write_bytes(b"a checkpoint")
    (checkpoints / RESUME_POINT_FILE).write_text('{"step": 5000, "wall_s": 812.5}')
    assert read_resume_point(tmp_path) == (5000, 812.5)
    os.utime(checkpoints / RESUME_POINT_FILE, (0, 0))  # killed after a newer last.pt, before its last.json
    assert read_resume_point(tmp_path) is None
    (checkpoints / RESUME_POINT_FILE).write_text("{not json")
    assert read_resume_point(tmp_path) is None
    (checkpoints / "last.pt").unlink()
    (checkpoints / RESUME_POINT_FILE).write_text('{"step": 5000, "wall_s": 812.5}')
    assert read_resume_point(tmp_path) is None


@pytest.mark.slow
@pytest.mark.xdist_group("ray_cluster")  # one Ray cluster at a time: two would share 2 cores with each other
def test_ray_retries_a_killed_task_which_resumes(request, tiny_prior, tmp_path, monkeypatch):
    ray = pytest.importorskip("ray")
    marker = kill_env(monkeypatch, tmp_path)
    campaign = prepared(tmp_path, tiny_prior)
    monkeypatch.setenv("RAY_memory_monitor_refresh_ms", "0")  # only our kill: no Ray OOM kills on a busy machine
    monkeypatch.setenv("RAY_gcs_server_port_wait_time_s", str(RAY_START_S))  # a busy machine's GCS starts late
    with loopback_only(required=False):  # as the cluster tests, which may have run in this worker before
        ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
        try:
            assert run_campaign(campaign, backend="ray") == 0, [read_state(r.run_dir) for r in campaign.runs]
        finally:
            ray.shutdown()
    assert int(marker.read_text()) == KILL_AT  # the first try died; the retry finished the run
    assert [s.state for s in campaign_status(campaign)] == ["done", "done"]
    assert_same_runs(campaign, request.getfixturevalue("reference"))


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_stopping_the_campaign_stops_its_workers(tmp_path, sig):
    """A campaign stopped by SIGTERM or SIGKILL leaves no worker training on, unwatched."""
    path = tiny_campaign(tmp_path, grid=[{"methods": ["ppo"], "scenarios": ["left_turn"], "seeds": [0]}])
    marker = tmp_path / "worker_pid"
    env = {**os.environ, "DGMRL_TEST_HANG_MARKER": str(marker), "DGMRL_CACHE": str(tmp_path / "cache"),
           "PYTHONPATH": os.pathsep.join(filter(None, [str(FAULTS), os.environ.get("PYTHONPATH")]))}
    campaign = subprocess.Popen([sys.executable, "-m", "dgmrl_sumo", "campaign", "run", str(path)], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        assert wait_for(lambda: marker.is_file() and marker.read_text(), 300), "the worker never started training"
        worker = int(marker.read_text())
        assert alive(worker)
        campaign.send_signal(sig)
        campaign.wait(timeout=60)
        assert wait_for(lambda: not alive(worker), 60), f"worker {worker} trains on after the campaign's {sig.name}"
    finally:
        campaign.kill()
        campaign.wait()
    if sig == signal.SIGTERM:
        assert campaign.returncode == 130 and "interrupted" in campaign.stderr.read()


BAD = {
    "unknown method": ({"grid": [{"methods": ["dgmrl", "nope"], "scenarios": ["left_turn"], "seeds": [0]}]},
                       "grid[0].methods: unknown value 'nope'"),
    "unknown scenario": ({"grid": [{"methods": ["dgmrl"], "scenarios": ["mars"], "seeds": [0]}]},
                         "grid[0].scenarios: unknown value 'mars'"),
    "unknown key": ({"stepz": 3}, "stepz: unknown key"),
    "unknown config key": ({"set": {"sac": {"lrr": 1.0}}}, "set: unknown key 'sac.lrr'"),
    "negative steps": ({"steps": -5}, "steps: must be >= 1, got -5"),
    "seeds not a list": ({"grid": [{"methods": ["dgmrl"], "scenarios": ["left_turn"], "seeds": 3}]},
                         "grid[0].seeds: must be a non-empty list of ints, got 3"),
    "grid sets the seed": ({"set": {"seed": 3}}, "set.seed: set by the campaign's grid"),
    "bad resources": ({"resources": {"cpus": "two"}}, "resources.cpus: must be an int"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_campaign_file_is_one_line_exit_2_and_starts_nothing(case, tmp_path, capsys):
    extra, message = BAD[case]
    path = tiny_campaign(tmp_path, **extra)
    assert main(["campaign", "run", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(path) in err and message in err, err
    assert not (tmp_path / "runs").exists()


def test_campaign_file_by_name_and_storage_option(tmp_path):
    campaign = load_campaign("cpu", storage=tmp_path / "elsewhere")
    assert campaign.name == "cpu" and len(campaign.runs) == 30
    assert campaign.runs[0].run_dir == tmp_path / "elsewhere" / "left_turn" / "gail" / "seed0"
    hard = [r.name for r in campaign.runs if r.scenario == "roundabout_hard" and r.method in ("dgmrl", "eprl")]
    assert sorted(hard) == [f"roundabout_hard/{m}/seed{s}" for m in ("dgmrl", "eprl") for s in (0, 1, 2)]
    assert {r.steps for r in campaign.runs} == {50000}
    paper = load_campaign("paper")
    assert len(paper.runs) == 130 and {r.steps for r in paper.runs} == {200000}


def test_only_selects_runs_by_name_pattern(tmp_path, capsys):
    cpu = load_campaign("cpu", storage=tmp_path)
    chosen = select_runs(cpu, ["roundabout_hard/eprl/*", "left_turn/dgmrl/seed0"])
    assert sorted(r.name for r in chosen.runs) == ["left_turn/dgmrl/seed0", "roundabout_hard/eprl/seed0",
                                                    "roundabout_hard/eprl/seed1", "roundabout_hard/eprl/seed2"]
    assert select_runs(cpu, None).runs == cpu.runs and len(cpu.runs) == 30
    with pytest.raises(UserInputError, match="--only: 'left_turn/nope/\\*' matches no run"):
        select_runs(cpu, ["left_turn/*/*", "left_turn/nope/*"])
    assert main(["campaign", "status", "cpu", "--storage", str(tmp_path), "--only", "*/gail/*"]) == 0
    table = capsys.readouterr().out
    # the four committed GAIL runs (checkpoints/) have cpu.yaml's settings and full evaluations
    assert table.count("/gail/seed0 | done") == 4 and "dgmrl" not in table


def test_bench_gives_mean_and_std_over_seeds_and_counts_a_run_once(tmp_path):
    def seed(successes):
        return [EpisodeResult(seed=i, traffic_seed=i, success=i < successes, collision=i >= successes,
                              timeout=False, ret=0.0, length=10, time_to_goal_s=1.0) for i in range(10)]

    row = aggregate("dgmrl", "roundabout_hard", [seed(9), seed(7), seed(5)])
    assert row["success_rate"] == pytest.approx(0.7) and row["success_std"] == pytest.approx(0.1633, abs=1e-4)
    assert _fmt_rate(row).startswith("0.700 ± 0.163 [")
    single = aggregate("dgmrl", "left_turn", [seed(9)])
    assert math.isnan(single["success_std"]) and "±" not in _fmt_rate(single)
    for root in ("campaign", "checkpoints"):  # a campaign's run and its export
        run = tmp_path / root / "left_turn" / "dgmrl" / "seed0"
        (run / "checkpoints").mkdir(parents=True)
        (run / "checkpoints" / "best.pt").write_bytes(b"x")
        (run / "config.yaml").write_text("scenario: left_turn\n")
    [found] = find_runs([tmp_path / "campaign", tmp_path / "checkpoints"])
    assert found.path == tmp_path / "campaign" / "left_turn" / "dgmrl" / "seed0"


def test_bench_and_plot_read_a_campaigns_runs_first(tmp_path):
    path = tiny_campaign(tmp_path)
    assert given_roots(None, [str(path)]) == [tmp_path / "runs"] + default_roots() + committed_roots()
    assert PROJECT_ROOT / "results" / "ablations_gate" in committed_roots()  # its records, for bench
    (tmp_path / "mine").mkdir()
    assert given_roots([str(tmp_path / "mine")], [str(path)]) == [tmp_path / "runs", tmp_path / "mine"]


@pytest.mark.slow
def test_only_the_ray_backend_imports_ray():
    code = ("import sys, dgmrl_sumo.cli, dgmrl_sumo.report.bench, dgmrl_sumo.report.plot, dgmrl_sumo.campaign.runner, "
            "dgmrl_sumo.campaign.local; print('ray' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "False"
