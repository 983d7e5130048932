"""experiments/scripts/gate_prior.py, which drives and inspects gate runs of either layout: option
values on demo states, the prior a screening run gates, bad input refused before any episode."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest
import torch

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


def test_a_run_gates_its_own_prior_and_older_runs_the_committed_one():
    assert gate_prior.prior_path({"scenario": "left_turn", "prior": "data/p.pt"}) == Path("data/p.pt")
    committed = gate_prior.CHECKPOINTS_DIR / "left_turn" / "prior.pt"
    assert gate_prior.prior_path({"scenario": "left_turn", "prior": None}) == committed
    assert gate_prior.prior_path({"scenario": "left_turn"}) == committed  # config.json from before --prior


def test_evaluate_refuses_a_missing_baseline_prior_before_driving_any_episode(monkeypatch):
    run = PROJECT_ROOT / "results" / "screen" / "gate_vote3"
    monkeypatch.setattr(gate_prior, "validate", lambda *a, **kw: pytest.fail("drove episodes"))
    args = gate_prior.build_parser().parse_args(["evaluate", str(run), "--against-prior", "nowhere.pt"])
    with pytest.raises(gate_prior.UserInputError, match="--against-prior nowhere.pt: no such file"):
        args.func(args)


def test_a_folder_that_is_no_gate_run_is_refused_by_name(tmp_path):
    with pytest.raises(gate_prior.UserInputError, match="not a gate run folder"):
        gate_prior.load_gate(str(tmp_path))
    (tmp_path / "config.json").write_text("{}")
    with pytest.raises(gate_prior.UserInputError, match="best.pt: no such file"):
        gate_prior.load_gate(str(tmp_path))
