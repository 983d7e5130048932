"""Broken checkpoints with worker processes, unwritable outputs, readable errors, evaluations that
never shrink and committed files left alone (issue 14, defects 1-4)."""
import os
import shutil
import subprocess
import sys
import textwrap

import pytest
import yaml

from dgmrl_sumo.agents.run_files import checkpoint_of_run
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import PROJECT_ROOT
from dgmrl_sumo.rollout.episodes import EpisodeResult

COMMITTED = PROJECT_ROOT / "checkpoints" / "left_turn" / "dgmrl" / "seed0"
TIMEOUT_S = 90  # today's hang is endless; a working command answers in seconds


def run_cli(*args, env=None):
    return subprocess.run([sys.executable, "-m", "dgmrl_sumo", *map(str, args)], capture_output=True, text=True,
                          cwd=PROJECT_ROOT, timeout=TIMEOUT_S, env={**os.environ, **(env or {})})


def one_line(proc) -> str:
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    return lines[0]


def _torch_object_file(path):
    import torch

    torch.save({"config": {}, "agent": EpisodeResult(0, 0, True, False, False, 1.0, 1, 1.0)}, path)


BROKEN = {
    "garbage": lambda p: p.write_bytes(b"not a checkpoint" * 64),
    "truncated": lambda p: p.write_bytes(checkpoint_of_run(COMMITTED).read_bytes()[:200_000]),
    "python_objects": _torch_object_file,
}


def broken_run(root, kind="garbage", seed=0):
    run = root / "left_turn" / "dgmrl" / f"seed{seed}"
    (run / "checkpoints").mkdir(parents=True)
    shutil.copy(COMMITTED / "config.yaml", run / "config.yaml")
    BROKEN[kind](run / "checkpoints" / "last.pt")
    return run


@pytest.mark.slow
@pytest.mark.parametrize("kind", sorted(BROKEN))
def test_evaluate_with_two_workers_refuses_a_broken_checkpoint_at_once(tmp_path, kind):
    run = broken_run(tmp_path / "runs", kind)
    proc = run_cli("evaluate", "--run", run, "--workers", 2, "--episodes", 4, "--quiet",
                   env={"DGMRL_CACHE": str(tmp_path / "cache")})
    assert proc.returncode == 2
    line = one_line(proc)
    assert "last.pt: cannot be read as a checkpoint" in line
    assert "weights_only" not in line and len(line) < 300  # not torch's page of advice


@pytest.mark.slow
def test_a_worker_that_cannot_start_fails_the_call(tmp_path):
    """The parent's check is bypassed here: the workers themselves meet the broken file."""
    run = broken_run(tmp_path / "runs")
    script = textwrap.dedent("""
        import sys
        import dgmrl_sumo.rollout.episodes as rollout

        class NoEnv:
            def close(self):
                pass

        rollout._make_env_and_policy = lambda *args: (NoEnv(), None)  # in this process only
        try:
            list(rollout.iter_episodes("left_turn", {"checkpoint": sys.argv[1]}, [0, 1, 2, 3], workers=2))
        except Exception as exc:
            print(type(exc).__name__, exc)
            sys.exit(3)
    """)
    proc = subprocess.run([sys.executable, "-c", script, str(run / "checkpoints" / "last.pt")], capture_output=True,
                          text=True, cwd=PROJECT_ROOT, timeout=TIMEOUT_S)
    assert proc.returncode == 3, proc.stdout + proc.stderr[-2000:]
    assert proc.stdout.startswith("UserInputError") and "cannot be read as a checkpoint" in proc.stdout
    assert "Traceback" not in proc.stderr


def _fake_checkpoint_run(root, seed, scenario="left_turn"):
    run = root / scenario / "dgmrl" / f"seed{seed}"
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints" / "best.pt").write_bytes(f"weights {seed}".encode())
    (run / "config.yaml").write_text(yaml.safe_dump({"scenario": scenario, "method": "dgmrl"}))
    return run


def _episodes(seeds, success=lambda s: s % 2 == 0):
    return [EpisodeResult(seed=s, traffic_seed=1000 + s, success=success(s), collision=not success(s), timeout=False,
                          ret=1.0, length=50, time_to_goal_s=5.0 if success(s) else float("nan")) for s in seeds]


@pytest.mark.slow
def test_bench_reports_a_broken_run_in_one_line_and_goes_on(tmp_path):
    from dgmrl_sumo.evaluation.evaluate import run_eval_key, write_stored

    cache = tmp_path / "cache"
    good = _fake_checkpoint_run(tmp_path / "runs", 0)
    key = run_eval_key(good)[0]
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("DGMRL_CACHE", str(cache))
        write_stored(*key.store_files(), key, {r.seed: r for r in _episodes(range(4))})
    broken_run(tmp_path / "runs", seed=1)
    proc = run_cli("bench", "--runs", tmp_path / "runs", "--no-reference", "--episodes", 4, "--workers", 2,
                   "--out", tmp_path / "results", "--quiet", env={"DGMRL_CACHE": str(cache)})
    assert proc.returncode == 0, proc.stderr[-2000:]
    line = one_line(proc)
    assert line.startswith("bench: skipped") and "seed1" in line and "cannot be read as a checkpoint" in line
    md = (tmp_path / "results" / "bench.md").read_text()
    assert "| DGMRL | 0.500 [" in md and "## Runs not evaluated" in md and "seed1" in md


def test_a_smaller_evaluation_never_replaces_a_larger_one_and_runs_are_not_written(tmp_path, monkeypatch):
    import dgmrl_sumo.evaluation.evaluate as evaluate

    run = _fake_checkpoint_run(tmp_path / "runs", 0)
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    asked = []

    def fake_iter_episodes(scenario, spec, seeds, workers, env_kwargs):
        asked.append(list(seeds))
        return iter(_episodes(seeds))

    monkeypatch.setattr(evaluate, "iter_episodes", fake_iter_episodes)
    store = tmp_path / "store"

    def ev(episodes, **kw):
        return [r.seed for r in evaluate.evaluate_run(run, episodes=episodes, progress=False, store_dir=store,
                                                       **kw)[0]]

    assert ev(6) == list(range(6)) and asked == [list(range(6))]
    assert ev(3) == [0, 1, 2] and len(asked) == 1  # served by the larger evaluation
    assert ev(8) == list(range(8)) and asked[-1] == [6, 7]  # only the missing seeds run
    assert ev(2, seed=7) == [7, 8] and asked[-1] == [8]
    assert ev(3, reuse=False) == [0, 1, 2] and asked[-1] == [0, 1, 2]  # --fresh
    key = evaluate.run_eval_key(run)[0]
    assert sorted(evaluate.read_stored(*key.store_files(store), key)) == list(range(9))  # nothing lost
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == before  # the run folder untouched


def test_a_prior_is_evaluated_once_per_contents(tmp_path, monkeypatch):
    import dgmrl_sumo.evaluation.evaluate as evaluate

    asked = []

    def fake_iter_episodes(scenario, spec, seeds, workers, env_kwargs):
        asked.append((spec, list(seeds)))
        return iter(_episodes(seeds))

    monkeypatch.setattr(evaluate, "iter_episodes", fake_iter_episodes)
    store = tmp_path / "store"
    (tmp_path / "a").mkdir()
    prior = tmp_path / "a" / "prior.pt"
    prior.write_bytes(b"prior weights")
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "prior.pt").symlink_to(prior)  # a committed run's link to its scenario's prior
    first = evaluate.evaluate_prior(prior, "left_turn", episodes=4, progress=False, store_dir=store)
    assert [r.seed for r in first] == [0, 1, 2, 3] and asked == [({"prior": str(prior)}, [0, 1, 2, 3])]
    again = evaluate.evaluate_prior(tmp_path / "b" / "prior.pt", "left_turn", episodes=4, progress=False,
                                    store_dir=store)
    assert [r.success for r in again] == [r.success for r in first] and len(asked) == 1  # same bytes
    prior.write_bytes(b"refitted prior")
    evaluate.evaluate_prior(prior, "left_turn", episodes=4, progress=False, store_dir=store)
    assert len(asked) == 2  # new contents, new evaluation
    with pytest.raises(UserInputError, match="no such prior"):
        evaluate.evaluate_prior(tmp_path / "missing.pt", "left_turn", progress=False, store_dir=store)


def test_an_exported_evaluation_serves_its_copy(tmp_path, monkeypatch):
    import dgmrl_sumo.evaluation.evaluate as evaluate

    run = _fake_checkpoint_run(tmp_path / "runs", 0)
    store = tmp_path / "store"
    key = evaluate.run_eval_key(run)[0]
    evaluate.write_stored(*key.store_files(store), key, {r.seed: r for r in _episodes(range(5))})
    copy = tmp_path / "exported"
    shutil.copytree(run, copy)
    (copy / "checkpoints" / "best.pt").write_bytes(b"slim weights")  # what export_run writes
    assert evaluate.export_evaluation(run, key, copy, store_dir=store) == 5
    monkeypatch.setattr(evaluate, "iter_episodes", lambda *a, **kw: pytest.fail("should be served from eval.csv"))
    results, _ = evaluate.evaluate_run(copy, episodes=5, progress=False, store_dir=tmp_path / "empty_store")
    assert [r.success for r in results] == [True, False, True, False, True]


def _torch_checkpoint_run(root, seed):
    import torch

    run = _fake_checkpoint_run(root, seed)
    agent = {"nets": {"actor.0.weight": torch.zeros(1), "critic.0.weight": torch.zeros(1)}}
    torch.save({"format": 1, "config": {"family": "ppo"}, "step": seed, "agent": agent}, run / "checkpoints" / "best.pt")
    return run


def test_export_replaces_an_earlier_export_whole(tmp_path, monkeypatch):
    """Re-exporting into a folder leaves no file of the run exported there before (its last.pt), and
    a folder that is not a run is refused, not emptied."""
    import dgmrl_sumo.evaluation.evaluate as evaluate

    monkeypatch.setenv("DGMRL_CACHE", str(tmp_path / "cache"))
    old, new = _torch_checkpoint_run(tmp_path / "a", 1), _torch_checkpoint_run(tmp_path / "b", 2)
    shutil.copyfile(old / "checkpoints" / "best.pt", old / "checkpoints" / "last.pt")
    out = tmp_path / "checkpoints" / "left_turn" / "dgmrl" / "seed0"
    evaluate.export_evaluated_run(old, out)
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["best.pt"]
    (out / "checkpoints" / "last.pt").write_bytes(b"an older run's checkpoint")
    evaluate.export_evaluated_run(new, out)
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["best.pt"]
    assert checkpoint_of_run(out).is_file() and not list(out.parent.glob(".*"))
    user_folder = tmp_path / "notes"
    user_folder.mkdir()
    (user_folder / "todo.txt").write_text("keep me")
    with pytest.raises(UserInputError, match="not a run folder"):
        evaluate.export_evaluated_run(new, user_folder)
    assert (user_folder / "todo.txt").read_text() == "keep me"


def test_evaluations_of_another_scenario_definition_are_not_reused(tmp_path):
    from dgmrl_sumo.evaluation.evaluate import EvalKey, read_stored, write_stored

    key = EvalKey("abc", "left_turn", "scenario-v1")
    write_stored(tmp_path / "e.csv", tmp_path / "e.json", key, {r.seed: r for r in _episodes(range(3))})
    assert len(read_stored(tmp_path / "e.csv", tmp_path / "e.json", key)) == 3
    changed = EvalKey("abc", "left_turn", "scenario-v2")  # e.g. new test seeds in the catalogue
    assert read_stored(tmp_path / "e.csv", tmp_path / "e.json", changed) == {}


def test_checkpoint_with_weights_that_do_not_fit_is_one_line(tmp_path):
    import torch

    from dgmrl_sumo.agents.common import load_checkpoint
    from dgmrl_sumo.drivers.learned import load_policy

    ck = load_checkpoint(checkpoint_of_run(COMMITTED))
    nets = ck["agent"]["nets"]
    name = next(k for k, v in nets.items() if v.dim() == 2)
    nets[name] = nets[name][:, :3].clone()
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    shutil.copy(COMMITTED / "prior.pt", run / "prior.pt")
    torch.save(ck, run / "checkpoints" / "last.pt")
    with pytest.raises(UserInputError, match="last.pt: its networks do not match its config"):
        load_policy(run=run)


@pytest.fixture
def blocker(tmp_path):
    """A regular file where a folder would have to be."""
    path = tmp_path / "a_file"
    path.write_text("x")
    return path


@pytest.mark.parametrize("args, shown", [
    (["render", "--max-steps", 5, "--out", "{blocker}/x.gif"], "--out"),
    (["render", "--max-steps", 5, "--out", "/proc/dgmrl_test.gif"], "--out /proc/dgmrl_test.gif"),
    (["plot", "--out", "{blocker}/plots"], "--out"),
    (["bench", "--no-reference", "--runs", "{tmp}", "--out", "{blocker}/results"], "--out"),
    (["train", "--steps", 10, "--out", "{blocker}/run"], "--out"),
    (["demos", "--episodes", 1, "--out", "{blocker}/demos.npz"], "--out"),
    (["export", "--run", COMMITTED, "--out", "{blocker}/slim"], "--out"),
])
@pytest.mark.slow
def test_an_unwritable_output_is_one_line_before_any_work(tmp_path, blocker, args, shown):
    args = [str(a).format(blocker=blocker, tmp=tmp_path) for a in args]
    proc = run_cli(*args)
    assert proc.returncode == 2
    line = one_line(proc)
    assert shown in line and ("a_file is a file" in line or "cannot write" in line), line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]  # nothing half-written


@pytest.mark.parametrize("algo, setting, shown", [
    ("eprl", "sac.actor_encoder=foo", "sac.actor_encoder: unknown value 'foo'"),
    ("eprl", "sac.tau=5", "sac: need 0 < tau <= 1"),
    ("ppo", "ppo.epochs=0", "ppo.epochs: must be an integer >= 1"),
    ("eprl", "select.rule=bogus", "select.rule: unknown value 'bogus'"),
    ("eprl", "env.action_repeat=0", "env.action_repeat: must be an integer >= 1"),
    ("eprl", "sac.warmup_policy=expert", "sac.warmup_policy: unknown value 'expert'"),
])
@pytest.mark.slow
def test_a_bad_agent_setting_is_one_line_before_the_run_folder_exists(tmp_path, algo, setting, shown):
    proc = run_cli("train", "--algo", algo, "--steps", 10, "--out", tmp_path / "run", "--set", setting)
    assert proc.returncode == 2 and shown in one_line(proc)
    assert not (tmp_path / "run").exists()  # nothing half-written: no prior copied, no checkpoints folder


def test_plot_skips_a_broken_training_log_and_draws_the_rest(tmp_path, capsys):
    from dgmrl_sumo.report.plot import plot_curves

    good, bad = _fake_checkpoint_run(tmp_path / "runs", 0), _fake_checkpoint_run(tmp_path / "runs", 1)
    (good / "training_log.csv").write_text("step,success_rate_20\n100,0.2\n200,0.5\n")
    (bad / "training_log.csv").write_text("\x00\x01garbage\n")
    written = plot_curves([tmp_path / "runs"], tmp_path / "results")
    assert [p.name for p in written] == ["curves_left_turn.png"]
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "seed1/training_log.csv: not a training log" in err[0]


@pytest.fixture
def paths(tmp_path):
    """Broken inputs for the CLI error table: a run with a garbage checkpoint, one whose config is not
    YAML, a torch file that is not a training checkpoint, a yaml list."""
    broken = broken_run(tmp_path / "runs")
    bad_config = tmp_path / "bad_config"
    shutil.copytree(broken, bad_config)
    (bad_config / "config.yaml").write_text("scenario: [1\n")
    not_ours = tmp_path / "not_ours"
    shutil.copytree(broken, not_ours)
    import torch

    torch.save({"weights": torch.zeros(2)}, not_ours / "checkpoints" / "last.pt")
    (tmp_path / "list.yaml").write_text("- a\n")
    return {"broken": broken, "bad_config": bad_config, "not_ours": not_ours, "tmp": tmp_path,
            "list": tmp_path / "list.yaml", "committed": COMMITTED}


# One case per error path of the CLI: (arguments, what the one line must say).
CLI_ERRORS = [
    (["train", "--steps", "-5"], "argument --steps: must be >= 1, got -5"),
    (["train", "--steps", "many"], "argument --steps: must be an integer"),
    (["train", "--seed", "-1"], "argument --seed: must be >= 0"),
    (["train", "--device", "tpu"], "argument --device: invalid choice"),
    (["train", "--set", "x"], "--set x: expected key=value"),
    (["train", "--config", "{list}", "--out", "{tmp}/t"], "list.yaml: must be a mapping"),
    (["train", "--config", "/no/such.yaml"], "/no/such.yaml: no such file"),
    (["train", "--resume", "--out", "/no/such/run"], "no run to resume"),
    (["evaluate", "--run", "{broken}", "--workers", "1"], "last.pt: cannot be read as a checkpoint"),
    (["evaluate", "--run", "{not_ours}"], "not a dgmrl_sumo training checkpoint"),
    (["evaluate", "--run", "{bad_config}"], "config.yaml: line 2"),
    (["evaluate", "--run", "{tmp}"], "no checkpoints/best.pt or last.pt"),
    (["evaluate", "--run", "{committed}", "--episodes", "0"], "argument --episodes: must be >= 1"),
    (["evaluate", "--run", "{committed}", "--scenario", "mars"], "scenario: unknown value 'mars'"),
    (["evaluate"], "give --run DIR or --prior FILE"),
    (["export", "--run", "/no/such", "--out", "{tmp}/e"], "no checkpoints/best.pt or last.pt"),
    (["export", "--run", "{bad_config}", "--out", "{tmp}/e"], "config.yaml: line 2"),
    (["bench", "--runs", "/no/such"], "--runs /no/such: no such folder"),
    (["bench", "--workers", "0"], "argument --workers: must be >= 1"),
    (["plot", "--runs", "/no/such"], "--runs /no/such: no such folder"),
    (["plot", "--runs", "{tmp}/runs"], "plot: no training_log.csv"),
    (["render", "--policy", "nope"], "argument --policy: invalid choice"),
    (["render", "--run", "/no/such"], "/no/such: no such run folder (--run)"),
    (["render", "--run", "{broken}", "--out", "{tmp}/x.gif"], "cannot be read as a checkpoint"),
    (["render", "--out", "{tmp}/x.png"], "must be a .gif file"),
    (["render", "--max-steps", "0"], "argument --max-steps: must be >= 1"),
    (["demos", "--driver", "nope"], "argument --driver: invalid choice"),
    (["demos", "--episodes", "0"], "argument --episodes: must be >= 1"),
    (["demos", "--scenario", "mars", "--out", "{tmp}/d.npz"], "scenario: unknown value 'mars'"),
    (["prior", "--episodes", "-1"], "argument --episodes: must be >= 0"),
    (["prior", "--algo", "nope"], "--algo: unknown value 'nope'"),
    (["calibrate", "--scenarios", "mars"], "scenario: unknown value 'mars'"),
    (["calibrate", "--drivers", "nope"], "argument --drivers: invalid choice"),
    (["bench-train", "--n-envs", "0"], "argument --n-envs: must be >= 1"),
    (["bench-train", "--set", "sac.nope=1"], "unknown key 'sac.nope'"),
    (["roofline", "--methods", "nope"], "--methods nope: unknown method"),
    (["roofline", "--methods", "ppo"], "--methods ppo: not a sac_kl-family method"),
    (["campaign", "status", "cpu", "--only", "zzz/*"], "--only: 'zzz/*' matches no run"),
    (["bench-env", "--scenario", "mars"], "scenario: unknown value 'mars'"),
    (["perf", "--env-steps", "0"], "argument --env-steps: must be >= 1"),
    (["soak", "--episodes", "0"], "argument --episodes: must be >= 1"),
    (["soak", "--scenario", "mars"], "scenario: unknown value 'mars'"),
    (["scenarios", "--catalogue", "/no/such.yaml"], "/no/such.yaml: no such file"),
    (["validate", "/no/such.net.xml"], "/no/such.net.xml: no such file"),
    (["nets", "nosuchnet"], "no nosuchnet.netccfg"),
]


@pytest.mark.slow
@pytest.mark.parametrize("args, needle", CLI_ERRORS, ids=[" ".join(a[:3]) for a, _ in CLI_ERRORS])
def test_every_cli_error_path_is_one_line_and_exit_2(paths, args, needle):
    proc = run_cli(*[a.format(**paths) for a in args])
    assert proc.returncode == 2, proc.stdout[-500:] + proc.stderr[-2000:]
    assert needle in one_line(proc)
