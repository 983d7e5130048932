"""The gate family's trainer (training.gate): the run folder of every family, best.pt chosen on the
validation blocks, a killed run resuming exactly as if it had not stopped, settings a gate cannot
honour refused before a run folder exists; and on SUMO, `train --algo prior_gate` giving a run that
`evaluate` and `load_policy` drive like its validation did."""
import argparse
import importlib.util
import json
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from conftest import TINY
from helpers.gate_road import RoadEnv, RoadFeatures

from dgmrl_sumo.agents import gate as gate_agents
from dgmrl_sumo.agents.common import load_checkpoint
from dgmrl_sumo.agents.run_files import export_run
from dgmrl_sumo.core.config import load_config
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import PROJECT_ROOT
from dgmrl_sumo.drivers.learned import load_policy
from dgmrl_sumo.evaluation.evaluate import evaluate_run
from dgmrl_sumo.training import gate as gate_training
from dgmrl_sumo.training import prior_pipeline as pipeline
from dgmrl_sumo.training import validation
from dgmrl_sumo.training.base import LOG_COLUMNS
from dgmrl_sumo.training.launch import config_from_args, make_trainer

ROAD = ["gate.options=[follow,stop,go]", "total_steps=400", "gate.warmup_steps=60", "select.every=120",
        "select.episodes=2", "select.starts=[0,7]", "gate.batch_size=8", "gate.buffer_size=30", "gate.n_step=2",
        "gate.updates_per_decision=1", "gate.heads=2", "torch_threads=1", "device=cpu"]


@pytest.fixture
def road(monkeypatch, tmp_path):
    """GateTrainer on RoadEnv (training and validation), its runs under tmp_path/<name>."""
    monkeypatch.setattr(gate_training, "DrivingEnv", RoadEnv)
    monkeypatch.setattr(validation, "DrivingEnv", RoadEnv)
    monkeypatch.setattr(gate_agents, "PriorFeatures", RoadFeatures)
    monkeypatch.setattr(gate_training.ExpertPrior, "load", staticmethod(lambda path, device="cpu": RoadFeatures.prior))
    monkeypatch.setattr(gate_training, "episode_steps_of", lambda config: 30)
    monkeypatch.setattr(gate_training, "ensure_prior", lambda config, **kw: (None, tmp_path / "prior.pt", {}))
    (tmp_path / "prior.pt").write_bytes(b"a prior")
    monkeypatch.setattr(RoadEnv, "resets", 0)
    monkeypatch.setattr(RoadEnv, "crash_at_reset", None)
    monkeypatch.setattr(RoadEnv, "splits", [])
    monkeypatch.setattr(RoadFeatures, "calls", [])

    def train(name: str, *extra: str, resume: bool = False, store: str | None = None):
        """Train run `name`; its evaluation store is its own unless `store` names one to share."""
        from dgmrl_sumo.core.config import parse_set

        monkeypatch.setenv("DGMRL_CACHE", str(tmp_path / "cache" / (store or name)))
        run = tmp_path / name
        config = load_config("prior_gate", parse_set([*ROAD, *extra]))
        trainer = gate_training.GateTrainer(config, run, resume=resume, progress=False)
        return trainer, trainer.run(), run

    return train


def run_record(run):
    """What a run leaves: its logs (without wall times) and the weights and steps of best.pt and last.pt."""
    rows = [line.split(",") for line in (run / "training_log.csv").read_text().splitlines()]
    wall = rows[0].index("wall_s")
    best, last = (load_checkpoint(run / "checkpoints" / name) for name in ("best.pt", "last.pt"))
    return {"evaluations": (run / "evaluations.csv").read_text(), "log": [r[:wall] + r[wall + 1:] for r in rows],
            "best_step": best["step"], "best_q": [t.tolist() for t in best["agent"]["q"].values()],
            "last_q": [t.tolist() for t in last["agent"]["q"].values()], "updates": last["training"]["updates"]}


def test_a_gate_run_leaves_the_run_folder_of_every_family(road):
    trainer, result, run = road("run")
    assert result["steps"] == trainer.counters["step"] and 400 - 30 < result["steps"] <= 400
    assert result["updates"] > 0 and result["finished"]
    assert (run / "training_log.csv").read_text().splitlines()[0].split(",") == LOG_COLUMNS
    assert (run / "config.yaml").is_file() and (run / "prior.pt").read_bytes() == b"a prior"
    assert (run / "checkpoints" / "last.json").is_file() and any((run / "tb").iterdir())
    evaluations = (run / "evaluations.csv").read_text().splitlines()
    steps = [int(row.split(",")[0]) for row in evaluations[1:]]
    assert steps[0] == 0 and steps[-1] == result["steps"] and len(steps) >= 4  # the start, in between, the end
    assert all(row.split(",")[1] == "4" for row in evaluations[1:])  # 2 episodes from each of the 2 blocks
    rates = [float(row.split(",")[2]) for row in evaluations[1:]]
    best = load_checkpoint(run / "checkpoints" / "best.pt")
    assert best["step"] == max(s for s, r in zip(steps, rates) if r == max(rates))  # ties to the later
    assert "training" not in best and best["agent"]["format"] == "dgmrl_sumo.gate/1"
    assert "val" in RoadEnv.splits and "test" not in RoadEnv.splits
    # validation's prior outputs may be remembered, training's never (its episodes do not recur)
    assert {split: inside for split, inside in RoadFeatures.calls} == {"val": True, "train": False}
    assert len(set(RoadFeatures.calls)) == 2


# during the first validation; just after it (last.pt at step 0, its replay empty); between two
# validations; between two validations with a last.pt written in between (log.checkpoint_every)
@pytest.mark.parametrize("kill_at, every", [(2, 5000), (6, 5000), (None, 5000), (None, 50)])
def test_a_killed_gate_run_resumes_exactly_as_if_it_had_not_stopped(road, kill_at, every):
    _, _, whole_run = road("whole", f"log.checkpoint_every={every}")
    whole = run_record(whole_run)
    resets_per_run = RoadEnv.resets
    RoadEnv.resets, RoadEnv.crash_at_reset = 0, kill_at or resets_per_run * 2 // 3
    with pytest.raises(KeyboardInterrupt):
        road("killed", f"log.checkpoint_every={every}")
    RoadEnv.crash_at_reset = None
    run = whole_run.parent / "killed"
    if kill_at is None or kill_at == 6:
        last = load_checkpoint(run / "checkpoints" / "last.pt")
        validated = [row["step"] for row in last["training"]["evaluations"]]
        if kill_at == 6:
            assert last["step"] == 0 and last["training"]["replay"]["option"].size == 0
        elif every == 50:  # the last.pt of an episode end, not of a validation
            assert last["step"] > validated[-1] and last["step"] // 50 > validated[-1] // 50
        else:
            assert last["step"] == validated[-1] > 0
        _, _, resumed = road("killed", f"log.checkpoint_every={every}", resume=True)
    else:  # nothing checkpointed yet: a fresh start in the same folder
        assert not (run / "checkpoints" / "last.pt").exists()
        _, _, resumed = road("killed", f"log.checkpoint_every={every}")
    assert run_record(resumed) == whole


def test_the_seeds_of_one_prior_drive_its_start_once_and_record_it_alike(road, tmp_path):
    validation_seeds = 4  # select.episodes=2 from each of 2 starts
    _, _, first = road("seed0", store="shared")
    first_val = RoadEnv.splits.count("val")
    RoadEnv.splits.clear()
    _, _, second = road("seed1", "seed=1", store="shared")
    assert RoadEnv.splits.count("val") == first_val - validation_seeds  # its start was read, not driven
    first_rows, second_rows = ((run / "evaluations.csv").read_text().splitlines() for run in (first, second))
    assert second_rows[1] == first_rows[1] and second_rows[1].startswith("0,4,")
    RoadEnv.splits.clear()
    (tmp_path / "prior.pt").write_bytes(b"another prior")  # another prior, or other validation seeds: driven again
    road("other_prior", store="shared")
    assert RoadEnv.splits.count("val") == first_val
    RoadEnv.splits.clear()
    road("other_seeds", "select.starts=[0,9]", store="shared")
    assert RoadEnv.splits.count("val") == first_val
    RoadEnv.splits.clear()
    road("slowest", "gate.follow_action=slowest_member", store="shared")  # the same prior, driven otherwise
    assert RoadEnv.splits.count("val") == first_val


# the rule's speeds on the fake road: -0.6 times out everywhere, 1.0 crashes on every third seed
@pytest.mark.parametrize("speeds, chosen", [({"mixture_mean": 0.3, "slowest_member": -0.6}, "mixture_mean"),
                                            ({"mixture_mean": 1.0, "slowest_member": 0.3}, "slowest_member"),
                                            ({"mixture_mean": 0.3, "slowest_member": 0.3}, "mixture_mean")])  # a tie
def test_auto_follows_the_rule_whose_prior_validates_better_and_trains_as_that_rule_would(road, monkeypatch,
                                                                                          speeds, chosen):
    monkeypatch.setattr(RoadFeatures, "speeds", speeds)
    _, _, auto = road("auto", "gate.follow_action=auto", store="shared")
    choice = json.loads((auto / gate_agents.FOLLOW_CHOICE_FILE).read_text())
    assert choice["chosen"] == chosen and set(choice["validation"]) == {"mixture_mean", "slowest_member"}
    assert f"0,4,{choice['validation'][chosen]['success_rate']}" in (auto / "evaluations.csv").read_text()
    assert load_checkpoint(auto / "checkpoints" / "best.pt")["agent"]["config"]["follow_action"] == chosen
    assert "follow_action: auto" in (auto / "config.yaml").read_text()  # the setting; the choice is the file's
    _, _, fixed = road("fixed", f"gate.follow_action={chosen}", store="shared")
    assert run_record(auto) == run_record(fixed)
    exported = export_run(auto, auto.parent / "exported")  # the record keeps the choice
    assert json.loads((exported / gate_agents.FOLLOW_CHOICE_FILE).read_text()) == choice


@pytest.mark.parametrize("damaged", [False, True])  # with its follow_action.json damaged it chooses again
def test_a_killed_auto_run_resumes_with_the_rule_it_chose_without_choosing_again(road, monkeypatch, damaged):
    monkeypatch.setattr(RoadFeatures, "speeds", {"mixture_mean": 1.0, "slowest_member": 0.3})
    _, _, whole_run = road("whole", "gate.follow_action=auto")
    RoadEnv.resets, RoadEnv.crash_at_reset = 0, RoadEnv.resets * 2 // 3
    with pytest.raises(KeyboardInterrupt):
        road("killed", "gate.follow_action=auto")
    RoadEnv.crash_at_reset = None
    choice_file = whole_run.parent / "killed" / gate_agents.FOLLOW_CHOICE_FILE
    if damaged:
        choice_file.write_text('{"chosen": ')
    else:
        def choose_again(*args, **kwargs):
            raise AssertionError("a resumed run drove its start again")

        monkeypatch.setattr(validation.Validator, "start_row", choose_again)
    _, _, resumed = road("killed", "gate.follow_action=auto", resume=True)
    assert run_record(resumed) == run_record(whole_run)
    assert json.loads(choice_file.read_text())["chosen"] == "slowest_member"


def test_a_gate_outside_a_training_run_refuses_auto_by_name():
    prior = SimpleNamespace(eval=lambda: prior)
    with pytest.raises(UserInputError, match="gate.follow_action: 'auto' is chosen by a training run"):
        gate_agents.PriorFeatures(prior, "auto")


@pytest.mark.parametrize("setting, message", [
    ("select.rule=train_window", "select.rule: a gate chooses best.pt on validation traffic"),
    ("env.action_repeat=5", "env.action_repeat: a gate holds its options itself"),
    ("n_envs=2", "n_envs: a gate trains on one env"),
    ("env.speed_bonus=0.01", "env.speed_bonus: a gate learns from the sparse reward alone"),
    ("gate.hold=0", "gate.hold: must be an integer >= 1"),
    ("select.starts=[-1]", "select.starts: must be a list of reset seeds >= 0"),
])
def test_settings_a_gate_cannot_honour_are_refused_before_a_run_folder_exists(setting, message, tmp_path):
    args = argparse.Namespace(scenario="left_turn", algo="prior_gate", seed=0, steps=None, out=str(tmp_path / "run"),
                              resume=False, device="cpu", config=None, set=[setting], quiet=True)
    with pytest.raises(UserInputError, match=message):
        config_from_args(args)
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_train_prior_gate_on_sumo_gives_a_run_that_evaluate_drives_as_its_validation_did(tmp_path, monkeypatch):
    monkeypatch.setattr(pipeline, "DATA_DIR", tmp_path / "data")
    monkeypatch.setenv("DGMRL_CACHE", str(tmp_path / "cache"))  # its start is driven, not read from a user's store
    run = tmp_path / "run"
    tiny = [s for s in TINY if not s.startswith(("sac.", "ppo.", "n_envs"))]
    args = argparse.Namespace(scenario="left_turn", algo="prior_gate", seed=0, steps=300, out=str(run), resume=False,
                              device="cpu", config=None, quiet=True,
                              set=[*tiny, "env.max_steps=100", "select.every=150", "select.episodes=1",
                                   "select.starts=[0]", "gate.warmup_steps=50", "gate.batch_size=8"])
    config, run_dir = config_from_args(args)
    result = make_trainer(config, run_dir, progress=False).run()
    assert result["steps"] <= 300 and result["updates"] > 0
    best = load_checkpoint(run / "checkpoints" / "best.pt")
    validated = {int(r.split(",")[0]): r.split(",")[2] for r in (run / "evaluations.csv").read_text().splitlines()[1:]}
    policy = load_policy(run=run)
    assert policy.agent.gate.options == ["follow", "stop"]
    # evaluate's episode on val reset seed 0 is the one best.pt was validated on
    results, _ = evaluate_run(run, episodes=1, workers=1, progress=False, reuse=False, store_dir=tmp_path / "store",
                              split="val")
    assert f"{float(results[0].success):.1f}" == f"{float(validated[best['step']]):.1f}"
    with torch.no_grad():
        obs = {k: np.zeros(shape, dtype) for k, (shape, dtype) in policy.agent.spec.items()}
        assert policy.act(obs).shape == (2,)
    script = importlib.util.spec_from_file_location("gate_prior", PROJECT_ROOT / "experiments" / "scripts" / "gate_prior.py")
    gate_prior = importlib.util.module_from_spec(script)
    script.loader.exec_module(gate_prior)
    gate, info = gate_prior.load_gate(str(run))  # the screening tool reads the run as it is
    assert info == {"scenario": "left_turn", "best_sim_steps": best["step"], "prior": run / "prior.pt"}
    assert gate.options == policy.agent.gate.options and gate.hold == policy.agent.gate.hold
