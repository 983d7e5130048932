"""experiments/scripts/gate_prior.py (recipe screening) around the gate of agents.gate: option
values on demo states, a killed training run resuming exactly, its bad-input refusals, the kept
validated gates and best.pt's choice over validation blocks."""
import argparse
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from helpers.gate_road import RoadEnv, RoadFeatures

from dgmrl_sumo.agents.gate import GateQ
from dgmrl_sumo.core.paths import PROJECT_ROOT

spec = importlib.util.spec_from_file_location("gate_prior", PROJECT_ROOT / "experiments" / "scripts" / "gate_prior.py")
gate_prior = importlib.util.module_from_spec(spec)
spec.loader.exec_module(gate_prior)


class FakeFeatures:
    """Prior features of a fake observation (a step counter): the prior always asks for speed 0.3."""

    def __call__(self, obs):
        return np.array([0.3, 0.0], np.float32), np.full(4, float(obs), np.float32)


class FakeBatchFeatures(FakeFeatures):
    """Features of a batch of fake observations: each row holds its observation's value."""

    def batch(self, obs):
        values = np.asarray(obs["v"], np.float32)
        return np.full((len(values), 2), 0.3, np.float32), np.repeat(values[:, None], 4, axis=1)


def test_option_values_are_the_gates_q_of_each_option_per_state():
    q = GateQ(in_dim=4, n_options=3)
    with torch.no_grad():
        q.net[-1].bias.copy_(torch.tensor([0.1, 0.5, -0.2]))
    gate = gate_prior.Gate(FakeBatchFeatures(), q, ["follow", "stop", "go"], hold=5, gamma=0.9)
    values = gate_prior.option_values(gate, {"v": [0.0, 1.0]})
    assert values.shape == (2, 3)  # states x options, in the run's order
    assert values == pytest.approx(np.array([[0.1, 0.5, -0.2]] * 2))
    timed = gate_prior.Gate(FakeBatchFeatures(), GateQ(in_dim=6, n_options=2), ["follow", "stop"],
                            hold=5, gamma=0.9, max_steps=100)
    with pytest.raises(gate_prior.UserInputError, match="time-aware"):
        gate_prior.option_values(timed, {"v": [0.0]})


@pytest.fixture
def road(monkeypatch, tmp_path):
    """gate_prior's training on RoadEnv, its run folders under tmp_path/<root>/runs/screen."""
    monkeypatch.setattr(gate_prior, "DrivingEnv", RoadEnv)
    monkeypatch.setattr(gate_prior, "PriorFeatures", RoadFeatures)
    monkeypatch.setattr(gate_prior, "load_prior", lambda config: None)
    monkeypatch.setattr(gate_prior, "load_catalogue", lambda: {"road": RoadEnv.scenario})
    monkeypatch.setattr(RoadEnv, "resets", 0)
    monkeypatch.setattr(RoadEnv, "crash_at_reset", None)
    monkeypatch.setattr(RoadEnv, "splits", [])

    def start(root: str, *extra: str):
        monkeypatch.setattr(gate_prior, "PROJECT_ROOT", tmp_path / root)
        args = gate_prior.build_parser().parse_args(
            ["train", "road", "--name", "g", "--options", "follow", "stop", "go", "--steps", "400", "--warmup", "60",
             "--select-every", "120", "--select-episodes", "2", "--batch", "8", "--buffer", "30", "--n-step", "2",
             "--updates-per-decision", "1", "--override-cost", "0.01", *extra])
        args.func(args)
        return tmp_path / root / "runs" / "screen" / "g"

    return start


def run_record(run):
    """What a run leaves: its logs (without wall times) and the weights and steps of best.pt and last.pt."""
    progress = [{k: v for k, v in json.loads(line).items() if k != "wall_s"}
                for line in (run / "progress.jsonl").read_text().splitlines()]
    best, last = (torch.load(run / name, weights_only=False) for name in ("best.pt", "last.pt"))
    return {"evaluations": (run / "evaluations.csv").read_text(), "progress": progress,
            "best_steps": best["sim_steps"], "best_q": [t.tolist() for t in best["q"].values()],
            "last_q": [t.tolist() for t in last["q"].values()], "updates": last["training"]["updates"]}


@pytest.mark.parametrize("heads", ["1", "2"])
def test_a_killed_gate_run_resumes_exactly_as_if_it_had_not_stopped(road, heads):
    whole = run_record(road("whole", "--heads", heads))
    assert whole["updates"] > 0 and len(whole["evaluations"].splitlines()) >= 1 + 4  # header; step 0, at least two in between, the end
    resets_per_run = RoadEnv.resets
    RoadEnv.resets, RoadEnv.crash_at_reset = 0, resets_per_run * 2 // 3  # between two checkpoints
    with pytest.raises(KeyboardInterrupt):
        road("killed", "--heads", heads)
    run = gate_prior.PROJECT_ROOT / "runs" / "screen" / "g"
    checkpoint_steps = torch.load(run / "last.pt", weights_only=False)["sim_steps"]
    logged = [json.loads(line)["sim_steps"] for line in (run / "progress.jsonl").read_text().splitlines()]
    assert 0 < checkpoint_steps < max(logged)  # the kill fell after the checkpoint: these rows are done again
    RoadEnv.crash_at_reset = None
    gate_prior.resume(argparse.Namespace(run=str(run)))
    assert run_record(run) == whole
    with pytest.raises(gate_prior.UserInputError, match="already finished"):
        gate_prior.resume(argparse.Namespace(run=str(run)))


def test_a_missing_prior_file_is_refused_before_a_run_folder_is_made(road, tmp_path):
    with pytest.raises(gate_prior.UserInputError, match="--prior nowhere.pt: no such file"):
        road("missing", "--prior", "nowhere.pt")
    assert not (tmp_path / "missing" / "runs" / "screen" / "g").exists()


def test_a_run_gates_its_own_prior_and_older_runs_the_committed_one():
    assert gate_prior.prior_path({"scenario": "left_turn", "prior": "data/p.pt"}) == Path("data/p.pt")
    committed = gate_prior.CHECKPOINTS_DIR / "left_turn" / "prior.pt"
    assert gate_prior.prior_path({"scenario": "left_turn", "prior": None}) == committed
    assert gate_prior.prior_path({"scenario": "left_turn"}) == committed  # config.json from before --prior


def test_a_gate_run_killed_before_its_first_checkpoint_starts_again_in_its_folder(road):
    whole = run_record(road("whole"))
    RoadEnv.resets, RoadEnv.crash_at_reset = 0, 2  # during the first validation
    with pytest.raises(KeyboardInterrupt):
        road("killed")
    run = gate_prior.PROJECT_ROOT / "runs" / "screen" / "g"
    assert not (run / "last.pt").exists()
    RoadEnv.crash_at_reset = None
    gate_prior.resume(argparse.Namespace(run=str(run)))
    assert run_record(run) == whole


def test_training_into_an_existing_run_is_refused_and_resume_names_what_is_missing(road, tmp_path):
    road("whole")
    with pytest.raises(gate_prior.UserInputError, match="already exists.*resume"):
        road("whole")
    with pytest.raises(gate_prior.UserInputError, match="config.json: no such file"):
        gate_prior.resume(argparse.Namespace(run=str(tmp_path / "nowhere")))


def test_resuming_from_a_damaged_last_pt_is_refused_by_name(road):
    run = road("whole")
    (run / "last.pt").write_bytes((run / "last.pt").read_bytes()[:100])
    with pytest.raises(gate_prior.UserInputError, match="last.pt: cannot be read as a checkpoint"):
        gate_prior.resume(argparse.Namespace(run=str(run)))


def test_resuming_with_a_config_that_lacks_settings_names_them(road):
    run = road("whole")
    config = json.loads((run / "config.json").read_text())
    del config["heads"], config["gamma"]
    (run / "config.json").write_text(json.dumps(config))
    with pytest.raises(gate_prior.UserInputError, match="config.json: lacks gamma, heads"):
        gate_prior.resume(argparse.Namespace(run=str(run)))


def test_evaluate_refuses_a_missing_baseline_prior_before_driving_any_episode(monkeypatch):
    run = PROJECT_ROOT / "results" / "screen" / "gate_vote3"
    monkeypatch.setattr(gate_prior, "validate", lambda *a, **kw: pytest.fail("drove episodes"))
    args = gate_prior.build_parser().parse_args(["evaluate", str(run), "--against-prior", "nowhere.pt"])
    with pytest.raises(gate_prior.UserInputError, match="--against-prior nowhere.pt: no such file"):
        args.func(args)


def test_selection_takes_episodes_from_every_block_and_runs_from_before_start_at_zero():
    assert gate_prior.selection_seeds({"select_episodes": 3, "select_seeds": [0, 200]}) == [0, 1, 2, 200, 201, 202]
    assert gate_prior.selection_seeds({"select_episodes": 2}) == [0, 1]


def test_kept_validated_gates_are_the_ones_validated_and_best_pt_is_one_of_them(road):
    run = road("kept", "--keep-validated", "--select-seeds", "0", "7")
    rows = (run / "evaluations.csv").read_text().splitlines()[1:]
    steps = [int(row.split(",")[0]) for row in rows]
    kept = {int(f.stem.removeprefix("step_")): torch.load(f, weights_only=False)
            for f in (run / "validated").glob("step_*.pt")}
    assert sorted(kept) == steps
    best, last = (torch.load(run / name, weights_only=False) for name in ("best.pt", "last.pt"))
    same = [lambda a, b=b: all(torch.equal(a[k], b[k]) for k in a) for b in (best["q"], last["q"])]
    assert same[0](kept[best["sim_steps"]]["q"]) and same[1](kept[steps[-1]]["q"])
    assert kept[best["sim_steps"]]["config"]["select_seeds"] == [0, 7]
