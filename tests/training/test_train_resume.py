"""Resume is exact: N steps uninterrupted == N/2 steps, then --resume to N (CPU, fixed seed).

Run B stops in the middle of an episode (and, for PPO, of a rollout), so the resumed run has to
rebuild the env by replaying that episode's seed and actions, and carry on with the restored
networks, optimisers, replay buffer / rollout, counters and every RNG."""

import argparse
from collections import deque

import pytest
import yaml
from helpers.training import TINY, assert_same_tensors, log_without_wall_time

from dgmrl_sumo.agents.common import load_checkpoint
from dgmrl_sumo.training import prior_pipeline as pipeline
from dgmrl_sumo.training.base import BaseTrainer
from dgmrl_sumo.training.launch import main_train

pytestmark = pytest.mark.slow  # trains on SUMO (make test-fast leaves it out)

N = {"dgmrl": 240, "ppo": 400}


def args(algo, out, steps, resume=False):
    return argparse.Namespace(scenario="left_turn", algo=algo, seed=0, steps=steps, out=str(out), resume=resume,
                              device="cpu", config=None, set=list(TINY), quiet=True)


@pytest.mark.parametrize("algo", ["dgmrl", "ppo"])
def test_resumed_run_equals_uninterrupted_run(algo, tmp_path, monkeypatch):
    monkeypatch.setattr(pipeline, "DATA_DIR", tmp_path / "data")
    n = N[algo]
    a, b = tmp_path / "A", tmp_path / "B"
    assert main_train(args(algo, a, n)) == 0
    assert main_train(args(algo, b, n // 2)) == 0
    half = load_checkpoint(b / "checkpoints" / "last.pt")
    assert half["step"] == n // 2
    assert len(half["ep_actions"][0]) > 0  # stopped mid-episode: resuming replays it
    if algo == "ppo":
        assert half["rollout"]["pos"] == (n // 2) % 64 > 0  # and mid-rollout
    assert main_train(args(algo, b, n, resume=True)) == 0

    ca, cb = (load_checkpoint(p / "checkpoints" / "last.pt") for p in (a, b))
    assert cb["step"] == ca["step"] == n and cb["episodes"] == ca["episodes"] > 1
    assert_same_tensors(ca["agent"], cb["agent"], "agent")  # networks, optimisers, act() RNG
    for key in ("rng", "torch_rng", "numpy_global_rng", "ep_return", "ep_length", "ep_seed", "ep_actions",
                "best_score", "recent"):
        assert_same_tensors(ca[key], cb[key], key)
    if algo == "dgmrl":
        assert_same_tensors(ca["buffer"], cb["buffer"], "buffer")
    else:
        assert_same_tensors(ca["rollout"], cb["rollout"], "rollout")
    assert log_without_wall_time(a / "training_log.csv") == log_without_wall_time(b / "training_log.csv")
    # the resumed run records its new total_steps: both folders hold the same resolved config
    assert yaml.safe_load((b / "config.yaml").read_text()) == yaml.safe_load((a / "config.yaml").read_text())
    assert yaml.safe_load((b / "config.yaml").read_text())["total_steps"] == n


def test_best_checkpoint_is_the_latest_of_equal_windows():
    """A saturated window (every episode a success) must not freeze best.pt at the first one."""
    trainer = BaseTrainer.__new__(BaseTrainer)
    trainer.config, trainer.best_score, trainer.step = {"n_envs": 1}, -float("inf"), 0
    trainer.validator = None  # select.rule train_window
    trainer.recent = deque(maxlen=3)
    trainer.log = type("Log", (), {"rows": []})()
    saved = []
    trainer.save_checkpoint = lambda name, include_buffer: saved.append((name, trainer.step))
    for step, ret in [(100, 1.0), (200, 1.0), (300, 1.0), (400, 1.0), (500, -1.0), (600, 1.0)]:
        trainer.step = step
        trainer.recent.append((ret, ret > 0))
        trainer.log.rows.append({"step": step, "length": 10})
        trainer._maybe_save_best()
    assert saved == [("best.pt", 300), ("best.pt", 400)]  # full windows only; ties go to the later one
