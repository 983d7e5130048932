"""Every method trains a few hundred steps on SUMO with tiny networks, writes its run folder, and a
policy loaded from its checkpoint acts exactly as the trained agent did."""

import argparse
import shutil

import numpy as np
import pytest
from conftest import TINY as TINY_BASE

from dgmrl_sumo.agents.common import load_checkpoint
from dgmrl_sumo.agents.run_files import checkpoint_of_run, export_run
from dgmrl_sumo.core.config import available_algos
from dgmrl_sumo.drivers.learned import load_policy
from dgmrl_sumo.envs.driving_env import DrivingEnv
from dgmrl_sumo.evaluation.evaluate import evaluate_run, run_eval_key
from dgmrl_sumo.perf.update import random_obs
from dgmrl_sumo.rollout.episodes import run_episode
from dgmrl_sumo.scenarios.catalogue import get_scenario
from dgmrl_sumo.training import prior_pipeline as pipeline
from dgmrl_sumo.training.base import LOG_COLUMNS
from dgmrl_sumo.training.launch import config_from_args, make_trainer

pytestmark = pytest.mark.slow  # every test trains on SUMO (make test-fast leaves it out)

ALGOS = ["dgmrl", "eprl", "sac_lstm", "ppo", "gail", "dgmrl_gcn", "dgmrl_gcn_gru", "dgmrl_concat"]
STEPS = 200
TINY = TINY_BASE + ["encoder.lstm_hidden=8", "env.max_steps=100", "sac.warmup_steps=150", "gail.demo_episodes=2",
                    "gail.minibatch_size=32", "gail.disc_epochs=1", "gail.hidden=[16]"]
ENCODERS = {"dgmrl": ("both", "stc_dgnn", "attention"), "eprl": ("image",), "sac_lstm": ("kinematic",),
            "ppo": ("image",), "gail": ("image",), "dgmrl_gcn": ("both", "gcn", "attention"),
            "dgmrl_gcn_gru": ("both", "gcn_gru", "attention"), "dgmrl_concat": ("both", "stc_dgnn", "concat")}


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("data")


@pytest.fixture
def tmp_data(data_dir, monkeypatch):
    """Demonstrations and priors go to a temporary data/ folder, not the repository's."""
    monkeypatch.setattr(pipeline, "DATA_DIR", data_dir)
    return data_dir


def train_args(algo, out, steps, resume=False, extra=()):
    return argparse.Namespace(scenario="left_turn", algo=algo, seed=0, steps=steps, out=str(out), resume=resume,
                              device="cpu", config=None, set=TINY + list(extra), quiet=True)


def run_trainer(algo, out, steps, resume=False):
    """What main_train does, keeping the trainer (and its agent) for inspection."""
    config, run_dir = config_from_args(train_args(algo, out, steps, resume))
    trainer = make_trainer(config, run_dir, resume=resume, progress=False)
    return trainer, trainer.run()


def test_the_eight_methods_exist():
    assert set(ALGOS) <= set(available_algos())


@pytest.mark.parametrize("algo", ALGOS)
def test_method_trains_and_its_checkpoint_acts_the_same(algo, tmp_path, tmp_data):
    run = tmp_path / "run"
    trainer, result = run_trainer(algo, run, STEPS)
    assert result["steps"] == STEPS and result["run_dir"] == str(run)
    config = trainer.config
    assert config["method"] == algo
    enc = ENCODERS[algo]
    assert (config["encoder"]["modalities"], config["encoder"]["graph_encoder"], config["encoder"]["fusion"])[
        :len(enc)] == enc
    header = (run / "training_log.csv").read_text().splitlines()[0]
    assert header.split(",") == LOG_COLUMNS
    assert (run / "config.yaml").is_file() and any((run / "tb").iterdir())
    ck = load_checkpoint(run / "checkpoints" / "last.pt")
    assert ck["step"] == STEPS and ck["config"]["method"] == algo
    if config["family"] == "ppo":
        assert trainer.agent.n_updates == STEPS // 64  # a full rollout of 64 steps per update
        assert ck["rollout"]["pos"] == STEPS % 64  # the rollout in progress is saved for resuming
        assert config["env"]["speed_bonus"] == 0.01
        assert ("discriminator" in ck) == (algo == "gail") and (run / "demos_expert.npz").is_file() == (algo == "gail")
    else:
        assert trainer.agent.n_updates == STEPS - 150  # one update per step after the warm-up
        assert (run / "prior.pt").is_file() == config["sac"]["use_prior"]
        assert config["sac"]["use_prior"] == (algo != "sac_lstm")
    obs = random_obs(trainer.venv.single_observation_space, 4, np.random.default_rng(0))
    expected = trainer.agent.act(obs, deterministic=True)
    policy = load_policy(checkpoint=run / "checkpoints" / "last.pt")
    np.testing.assert_array_equal(policy.act(obs), expected)
    best_or_last = load_policy(run=run).act(obs)
    assert best_or_last.shape == (4, 2) and np.abs(best_or_last).max() <= 1


def test_evaluate_a_trained_run_twice_gives_the_same_eval_csv(tmp_data, tmp_path):
    """evaluate --run DIR on held-out traffic: same checkpoint and seeds, same stored eval.csv (any
    workers), and nothing written into the run folder."""
    run, store = tmp_path / "run", tmp_path / "store"
    run_trainer("eprl", run, STEPS)
    stored = run_eval_key(run)[0].store_files(store)[0]
    first, config = evaluate_run(run, episodes=3, workers=1, progress=False, reuse=False, store_dir=store)
    text = stored.read_text()
    second, _ = evaluate_run(run, episodes=3, workers=2, progress=False, reuse=False, store_dir=store)
    assert stored.read_text() == text and not (run / "eval.csv").exists()
    assert text.splitlines()[0] == "seed,traffic_seed,success,collision,timeout,return,length,time_to_goal_s"
    lo, hi = get_scenario(config["scenario"]).seed_range("test")
    assert len(text.splitlines()) == 4 and all(lo <= r.traffic_seed < hi for r in first)


def drive_test_episodes(policy, seeds) -> list[tuple[dict, np.ndarray]]:
    """(result row, actions) of each test episode `policy` drives, in this process."""
    env = DrivingEnv("left_turn", split="test", **policy.env_kwargs)
    episodes = []
    for seed in seeds:
        actions = []
        result = run_episode(env, policy, seed, on_step=lambda obs, action, info, actions=actions: actions.append(action))
        episodes.append((result.row(), np.array(actions)))
    return episodes


@pytest.mark.parametrize("algo,left_out", [("dgmrl", ("encoder_target.", "q1.", "q2.", "v.", "v_target.")),
                                           ("ppo", ("critic.",))])
def test_exported_run_acts_like_the_original(algo, left_out, tmp_data, tmp_path):
    """The export holds only the acting networks (no target encoder, critics or optimisers) and
    drives the same test episodes as the run's checkpoint, action for action."""
    run = tmp_path / "run"
    run_trainer(algo, run, STEPS)
    (run / "evaluations.csv").write_text("step,episodes,success_rate\n0,4,0.5\n")  # as select.rule validation writes
    slim = export_run(run, tmp_path / "slim", checkpoint_of_run(run).name)
    assert (slim / "evaluations.csv").read_text() == (run / "evaluations.csv").read_text()  # what chose best.pt
    source = checkpoint_of_run(run)  # best.pt, or last.pt while no best exists yet
    exported = load_checkpoint(slim / "checkpoints" / source.name)["agent"]
    assert exported["acting_only"] and not [k for k in exported["nets"] if k.startswith(left_out)]
    assert not {"opt", "critic_opt", "actor_opt", "alpha_opt"} & set(exported)
    assert (slim / "checkpoints" / source.name).stat().st_size < 0.6 * source.stat().st_size
    assert (slim / "config.yaml").is_file() and (slim / "prior.pt").is_file() == (algo == "dgmrl")
    original, exported_policy = load_policy(run=run), load_policy(run=slim)
    obs = random_obs(original.agent.spec, 3, np.random.default_rng(0))
    assert np.array_equal(original.act(obs), exported_policy.act(obs))
    first, again = drive_test_episodes(original, [0, 1]), drive_test_episodes(exported_policy, [0, 1])
    for (row, actions), (row_again, actions_again) in zip(first, again):
        np.testing.assert_equal(row_again, row)
        np.testing.assert_array_equal(actions_again, actions)
    with pytest.raises(RuntimeError, match="acting"):
        exported_policy.agent.update(*([None] * (1 if algo == "dgmrl" else 6)))


def test_exported_runs_of_a_scenario_share_its_prior(tmp_data, tmp_path):
    """checkpoints/<scenario>/<method>/seed<k>/prior.pt links to an identical checkpoints/<scenario>/prior.pt,
    else to the method's own checkpoints/<scenario>/<method>/prior.pt (the first export puts it there); a
    run with yet another prior keeps its own copy, and re-exporting never writes through a link."""
    run = tmp_path / "run"
    run_trainer("dgmrl", run, STEPS)
    scenario_dir = tmp_path / "checkpoints" / "left_turn"
    scenario_dir.mkdir(parents=True)
    shutil.copyfile(run / "prior.pt", scenario_dir / "prior.pt")
    out = export_run(run, scenario_dir / "dgmrl" / "seed0", checkpoint_of_run(run).name)
    assert (out / "prior.pt").is_symlink() and (out / "prior.pt").samefile(scenario_dir / "prior.pt")
    obs = random_obs(load_policy(run=run).agent.spec, 2, np.random.default_rng(1))
    assert np.array_equal(load_policy(run=out).act(obs), load_policy(run=run).act(obs))
    shared = (scenario_dir / "prior.pt").read_bytes()
    (run / "prior.pt").write_bytes(b"the method's own prior")  # e.g. dgmrl_gate's: moved up, shared by its seeds
    export_run(run, out, checkpoint_of_run(run).name)
    method_prior = scenario_dir / "dgmrl" / "prior.pt"
    assert (out / "prior.pt").is_symlink() and (out / "prior.pt").samefile(method_prior)
    assert method_prior.read_bytes() == b"the method's own prior" and not method_prior.is_symlink()
    second = export_run(run, scenario_dir / "dgmrl" / "seed1", checkpoint_of_run(run).name)
    assert (second / "prior.pt").samefile(method_prior)
    (run / "prior.pt").write_bytes(b"a third prior")  # neither shared one: the run keeps its own copy
    export_run(run, out, checkpoint_of_run(run).name)
    assert not (out / "prior.pt").is_symlink() and (out / "prior.pt").read_bytes() == b"a third prior"
    assert (scenario_dir / "prior.pt").read_bytes() == shared
    assert method_prior.read_bytes() == b"the method's own prior"
