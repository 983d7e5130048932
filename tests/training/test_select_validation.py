"""select.rule validation: best.pt is the policy with the best success on validation traffic,
evaluated during training on the val seeds only, and the evaluation history survives a resume."""

import argparse

import pytest
from conftest import TINY as TINY_BASE

from dgmrl_sumo.agents.common import load_checkpoint
from dgmrl_sumo.agents.prior import ExpertPrior
from dgmrl_sumo.scenarios.catalogue import get_scenario
from dgmrl_sumo.training import prior_pipeline as pipeline
from dgmrl_sumo.training import validation
from dgmrl_sumo.training.launch import config_from_args, main_train
from dgmrl_sumo.training.off_policy import SACKLTrainer
from dgmrl_sumo.training.validation import SelectConfig, Validator

STEPS = 300
TINY = TINY_BASE + ["env.max_steps=60", "sac.warmup_steps=100", "select.rule=validation", "select.every=100",
                    "select.episodes=2", "env.action_repeat=2", "sac.warmup_policy=prior"]


def train_args(out, steps, resume=False):
    return argparse.Namespace(scenario="left_turn", algo="eprl", seed=0, steps=steps, out=str(out), resume=resume,
                              device="cpu", config=None, set=list(TINY), quiet=True)


@pytest.fixture
def tmp_data(tmp_path, monkeypatch):
    monkeypatch.setattr(pipeline, "DATA_DIR", tmp_path / "data")


def test_the_best_is_the_highest_success_and_ties_go_to_the_later():
    v = Validator({"scenario": "left_turn"}, ("bev",), SelectConfig(rule="validation", every=100))
    v.history = [{"step": 0, "success_rate": 0.5}, {"step": 100, "success_rate": 0.8},
                 {"step": 200, "success_rate": 0.6}, {"step": 300, "success_rate": 0.8}]
    assert v.best["step"] == 300
    assert [v.next_step(s) for s in (0, 1, 100, 101)] == [0, 100, 100, 200]


@pytest.mark.slow
def test_validation_drives_val_traffic_only_and_best_pt_is_its_best(tmp_path, tmp_data, monkeypatch):
    seen = []

    class RecordingEnv(validation.DrivingEnv):
        def reset(self, *, seed=None, options=None):
            obs, info = super().reset(seed=seed, options=options)
            seen.append((self.split, info["traffic_seed"]))
            return obs, info

    monkeypatch.setattr(validation, "DrivingEnv", RecordingEnv)
    out = tmp_path / "run"
    assert main_train(train_args(out, STEPS)) == 0
    lo, hi = get_scenario("left_turn").seed_range("val")
    assert seen and all(split == "val" and lo <= seed < hi for split, seed in seen)
    rows = (out / "evaluations.csv").read_text().splitlines()
    steps = [int(r.split(",")[0]) for r in rows[1:]]
    assert steps == [0, 100, 200, 300]  # the start, every 100 simulation steps, the end
    assert len(seen) == 2 * len(steps)  # select.episodes each
    success = {int(r.split(",")[0]): float(r.split(",")[2]) for r in rows[1:]}
    best_step = max(s for s in steps if success[s] == max(success.values()))
    assert load_checkpoint(out / "checkpoints" / "best.pt")["step"] == best_step


@pytest.mark.slow
def test_ppo_validates_during_training_not_only_at_the_start_and_end(tmp_path, tmp_data):
    """The on-policy loop evaluates at the first update at or after each select.every steps."""
    args = argparse.Namespace(scenario="left_turn", algo="ppo", seed=0, steps=STEPS, out=str(tmp_path / "run"),
                              resume=False, device="cpu", config=None, quiet=True,
                              set=TINY_BASE + ["env.max_steps=60", "select.rule=validation", "select.every=100",
                                               "select.episodes=1", "ppo.rollout_steps=50", "ppo.minibatch_size=16"])
    assert main_train(args) == 0
    rows = (tmp_path / "run" / "evaluations.csv").read_text().splitlines()[1:]
    assert [int(r.split(",")[0]) for r in rows] == [0, 100, 200, 300]  # updates every 50 x n_envs (1 or 2) steps


@pytest.mark.slow
def test_the_evaluation_history_survives_a_kill_and_resume(tmp_path, tmp_data, monkeypatch):
    a, b = tmp_path / "A", tmp_path / "B"
    assert main_train(train_args(a, STEPS)) == 0
    real_record = SACKLTrainer._record_step

    def killed_at_150(self, *args, **kwargs):
        real_record(self, *args, **kwargs)
        if self.step >= 150:  # after last.pt and the evaluation at 100, before the one at 200
            raise KeyboardInterrupt

    monkeypatch.setattr(SACKLTrainer, "_record_step", killed_at_150)
    with pytest.raises(KeyboardInterrupt):
        main_train(train_args(b, STEPS))
    monkeypatch.setattr(SACKLTrainer, "_record_step", real_record)
    assert load_checkpoint(b / "checkpoints" / "last.pt")["step"] == 100
    assert main_train(train_args(b, STEPS, resume=True)) == 0
    assert (a / "evaluations.csv").read_text() == (b / "evaluations.csv").read_text()
    assert load_checkpoint(a / "checkpoints" / "best.pt")["step"] == load_checkpoint(b / "checkpoints" / "best.pt")["step"]


@pytest.mark.slow
def test_the_warm_up_acts_by_the_prior(tmp_path, tmp_data, monkeypatch):
    """With sac.warmup_policy prior every warm-up action is the prior's sample; afterwards the learner's."""
    calls = []
    real_act = ExpertPrior.act

    def recording_act(self, obs, deterministic=True, generator=None):
        actions = real_act(self, obs, deterministic=deterministic, generator=generator)
        if not deterministic:  # the prior's own fit and evaluations drive by its mean
            calls.append(actions.copy())
        return actions

    monkeypatch.setattr(ExpertPrior, "act", recording_act)
    config, run_dir = config_from_args(train_args(tmp_path / "run", 200))
    config["select"]["rule"] = "train_window"  # no validation episodes: only the trainer calls the prior
    trainer = SACKLTrainer(config, run_dir, progress=False)
    trainer.run()
    warmup_decisions = 100 // 2  # warm-up in simulation steps, two per decision
    assert len(calls) == warmup_decisions
    sd = trainer.buffer.state_dict()
    buffered = sd["actions"][sd["has_tr"]][:warmup_decisions]  # transitions in order (frame-only slots left out)
    for recorded, stored in zip(calls, buffered):
        assert (recorded.reshape(-1) == stored).all()
