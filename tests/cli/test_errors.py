"""Every user error of the CLI is one line on stderr and exit code 2, before any work: an output it
cannot write, a bad agent setting (before the run folder exists), and one case per error path of
each command."""
import shutil

import pytest
import torch
from helpers.cli import one_line, run_cli
from helpers.runs import COMMITTED, broken_run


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
    ("eprl", "sac.n_step=0", "sac.n_step: must be >= 1, got 0"),
])
@pytest.mark.slow
def test_a_bad_agent_setting_is_one_line_before_the_run_folder_exists(tmp_path, algo, setting, shown):
    proc = run_cli("train", "--algo", algo, "--steps", 10, "--out", tmp_path / "run", "--set", setting)
    assert proc.returncode == 2 and shown in one_line(proc)
    assert not (tmp_path / "run").exists()  # nothing half-written: no prior copied, no checkpoints folder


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
