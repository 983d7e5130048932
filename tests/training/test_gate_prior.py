"""The option gate of experiments/scripts/gate_prior.py (recipe screening): n-step targets over
options of different lengths, the untrained gate driving exactly like the prior, and an option that
ends the episode in one of its sub-steps keeping that step's reward and ending there; the time-aware
gate's clock and its terminal timeouts; a killed training run resuming exactly."""
import argparse
import importlib.util
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from dgmrl_sumo.core.paths import PROJECT_ROOT

spec = importlib.util.spec_from_file_location("gate_prior", PROJECT_ROOT / "experiments" / "scripts" / "gate_prior.py")
gate_prior = importlib.util.module_from_spec(spec)
spec.loader.exec_module(gate_prior)


def decision(feat_value: float, option: int, reward: float, steps: int, terminated: bool, next_value: float):
    return (np.full(3, feat_value, np.float32), option, reward, steps, terminated, np.full(3, next_value, np.float32))


def test_n_step_targets_discount_by_the_simulation_steps_each_option_took():
    gamma = 0.9
    replay = gate_prior.NStepReplay(capacity=10, dim=3, gamma=gamma, n_step=2)
    record = [decision(0, 0, 1.0, 5, False, 1), decision(1, 1, 2.0, 3, False, 2), decision(2, 0, 4.0, 2, True, 2)]
    replay.add_episode(record)
    assert replay.size == 3
    # first: two options (5 then 3 steps), bootstrapped from the state after the second
    assert replay.ret[0] == pytest.approx(1.0 + gamma ** 5 * 2.0)
    assert replay.discount[0] == pytest.approx(gamma ** 8)
    assert replay.next_feat[0][0] == 2
    # second: its window holds the terminal decision, so nothing is bootstrapped
    assert replay.ret[1] == pytest.approx(2.0 + gamma ** 3 * 4.0)
    assert replay.discount[1] == 0.0
    assert replay.ret[2] == pytest.approx(4.0) and replay.discount[2] == 0.0


def test_the_replay_is_a_ring_of_its_capacity():
    replay = gate_prior.NStepReplay(capacity=2, dim=3, gamma=0.9, n_step=1)
    replay.add_episode([decision(v, 0, v, 1, False, v + 1) for v in (0.0, 1.0, 2.0)])
    assert replay.size == 2
    assert sorted(replay.feat[:, 0].tolist()) == [1.0, 2.0]


class FakeFeatures:
    """Prior features of a fake observation (a step counter): the prior always asks for speed 0.3."""

    def __call__(self, obs):
        return np.array([0.3, 0.0], np.float32), np.full(4, float(obs), np.float32)


class FakeEnv:
    """Counts steps; the episode ends with the goal (+1) at step `goal_at`; records the actions it got."""

    def __init__(self, goal_at: int, truncate_at: int = 10_000) -> None:
        self.goal_at, self.truncate_at, self.t, self.actions = goal_at, truncate_at, 0, []

    def reset(self, seed=None):
        self.t, self.actions = 0, []
        return 0, {}

    def step(self, action):
        self.actions.append(np.asarray(action).copy())
        self.t += 1
        done = self.t == self.goal_at
        return self.t, float(done), done, self.t == self.truncate_at, {"is_success": done, "collision": False}


def test_the_untrained_gate_follows_the_prior_at_every_step():
    q = gate_prior.GateQ(in_dim=4, n_options=2)
    gate = gate_prior.Gate(FakeFeatures(), q, ["follow", "stop"], hold=5, gamma=0.99)
    env = FakeEnv(goal_at=12)
    result = gate.episode(env, seed=0)
    assert result["success"] and result["steps"] == 12 and result["overrides"] == 0
    assert result["decisions"] == 3  # 5 + 5 + 2 steps
    assert all(np.allclose(a, [0.3, 0.0]) for a in env.actions)


def test_an_option_that_reaches_the_goal_mid_hold_ends_there_with_its_reward():
    q = gate_prior.GateQ(in_dim=4, n_options=2)
    with torch.no_grad():
        q.net[-1].bias.copy_(torch.tensor([0.0, 1.0]))  # the gate now always stops
    gate = gate_prior.Gate(FakeFeatures(), q, ["follow", "stop"], hold=5, gamma=0.9)
    env = FakeEnv(goal_at=3)
    record: list = []
    result = gate.episode(env, seed=0, record=record)
    assert len(env.actions) == 3 and all(np.allclose(a, [-1.0, 0.0]) for a in env.actions)
    assert result["success"] and result["overrides"] == 1
    (_, option, reward, steps, terminated, _), = record
    assert option == 1 and steps == 3 and terminated
    assert reward == pytest.approx(0.9 ** 2)  # the goal's +1, discounted to the option's start


def test_the_time_aware_gate_sees_its_clock_and_a_timeout_ends_its_targets():
    q = gate_prior.GateQ(in_dim=6, n_options=2)
    with torch.no_grad():
        q.net[-1].bias.copy_(torch.tensor([0.0, 1.0]))  # always stop: the episode times out
    gate = gate_prior.Gate(FakeFeatures(), q, ["follow", "stop"], hold=5, gamma=0.9, max_steps=12)
    env = FakeEnv(goal_at=100, truncate_at=12)
    record: list = []
    result = gate.episode(env, seed=0, record=record)
    assert result["timeout"] and not result["success"] and result["decisions"] == 3
    clocks = [feat[-2:].tolist() for feat, *_ in record]
    assert clocks == [pytest.approx([1.0, 0.0]), pytest.approx([1 - 5 / 12, 1 / 20]), pytest.approx([1 - 10 / 12, 2 / 20])]
    assert [ends for *_, ends, _ in record] == [False, False, True]
    untimed = gate_prior.Gate(FakeFeatures(), gate_prior.GateQ(in_dim=4, n_options=2), ["follow", "stop"], hold=5,
                              gamma=0.9)
    untimed_record: list = []
    untimed.episode(FakeEnv(goal_at=100, truncate_at=12), seed=0, record=untimed_record)
    assert untimed_record[-1][4] is False  # without the clock a timeout bootstraps


def test_the_decision_hook_sees_every_decision_with_its_option_and_the_steps_so_far():
    q = gate_prior.GateQ(in_dim=4, n_options=2)
    gate = gate_prior.Gate(FakeFeatures(), q, ["follow", "stop"], hold=5, gamma=0.99)
    seen: list = []
    result = gate.episode(FakeEnv(goal_at=12), seed=0, on_decision=lambda steps, option, env: seen.append((steps, option)))
    assert seen == [(5, "follow"), (10, "follow"), (12, "follow")]
    assert len(seen) == result["decisions"]


def test_the_override_cost_is_charged_to_overriding_decisions_only():
    q = gate_prior.GateQ(in_dim=4, n_options=2)
    with torch.no_grad():
        q.net[-1].bias.copy_(torch.tensor([0.0, 1.0]))  # always stop
    stopper = gate_prior.Gate(FakeFeatures(), q, ["follow", "stop"], hold=5, gamma=0.9, override_cost=0.25)
    record: list = []
    result = stopper.episode(FakeEnv(goal_at=7), seed=0, record=record)
    assert result["success"]  # the cost changes what is learned, not what the env reports
    assert [reward for _, _, reward, *_ in record] == pytest.approx([-0.25, 0.9 ** 1 - 0.25])
    follower = gate_prior.Gate(FakeFeatures(), gate_prior.GateQ(in_dim=4, n_options=2), ["follow", "stop"], hold=5,
                               gamma=0.9, override_cost=0.25)
    record = []
    follower.episode(FakeEnv(goal_at=7), seed=0, record=record)
    assert [reward for _, _, reward, *_ in record] == pytest.approx([0.0, 0.9 ** 1])


class FakeBatchFeatures(FakeFeatures):
    """Features of a batch of fake observations: each row holds its observation's value."""

    def batch(self, obs):
        values = np.asarray(obs["v"], np.float32)
        return np.full((len(values), 2), 0.3, np.float32), np.repeat(values[:, None], 4, axis=1)


def test_option_values_are_the_gates_q_of_each_option_per_state():
    q = gate_prior.GateQ(in_dim=4, n_options=3)
    with torch.no_grad():
        q.net[-1].bias.copy_(torch.tensor([0.1, 0.5, -0.2]))
    gate = gate_prior.Gate(FakeBatchFeatures(), q, ["follow", "stop", "go"], hold=5, gamma=0.9)
    values = gate_prior.option_values(gate, {"v": [0.0, 1.0]})
    assert values.shape == (2, 3)  # states x options, in the run's order
    assert values == pytest.approx(np.array([[0.1, 0.5, -0.2]] * 2))
    timed = gate_prior.Gate(FakeBatchFeatures(), gate_prior.GateQ(in_dim=6, n_options=2), ["follow", "stop"],
                            hold=5, gamma=0.9, max_steps=100)
    with pytest.raises(gate_prior.UserInputError, match="time-aware"):
        gate_prior.option_values(timed, {"v": [0.0]})


class RoadEnv:
    """A fake road for whole training runs: speed accumulates distance, the goal is 10 away, going
    flat out for 6 steps crashes on every third seed, 30 steps time out. `crash_at_reset` raises
    KeyboardInterrupt on that reset (counted over every RoadEnv), as a kill would stop the run."""

    scenario = SimpleNamespace(max_steps=30)
    resets = 0
    crash_at_reset: int | None = None

    def __init__(self, scenario, split="train") -> None:
        self.split = split

    def reset(self, seed=None):
        RoadEnv.resets += 1
        if RoadEnv.resets == RoadEnv.crash_at_reset:
            raise KeyboardInterrupt
        self.seed, self.t, self.distance, self.flat_out = seed, 0, 0.0, 0
        return (0, seed % 3), {}

    def step(self, action):
        speed = (float(action[0]) + 1.0) / 2.0
        self.t += 1
        self.distance += speed
        self.flat_out = self.flat_out + 1 if speed > 0.9 else 0
        crash = self.seed % 3 == 0 and self.flat_out >= 6
        goal = self.distance >= 10.0 and not crash
        info = {"is_success": goal, "collision": crash}
        return (self.t, self.seed % 3), float(goal) - float(crash), goal or crash, self.t >= 30, info

    def close(self) -> None:
        pass


class RoadFeatures:
    dim = 4

    def __init__(self, prior=None) -> None:
        pass

    def __call__(self, obs):
        t, kind = obs
        return np.array([0.3, 0.0], np.float32), np.array([t / 30, kind, 1 - t / 30, 0.5], np.float32)


@pytest.fixture
def road(monkeypatch, tmp_path):
    """gate_prior's training on RoadEnv, its run folders under tmp_path/<root>/runs/screen."""
    monkeypatch.setattr(gate_prior, "DrivingEnv", RoadEnv)
    monkeypatch.setattr(gate_prior, "PriorFeatures", RoadFeatures)
    monkeypatch.setattr(gate_prior, "load_prior", lambda config: None)
    monkeypatch.setattr(gate_prior, "load_catalogue", lambda: {"road": RoadEnv.scenario})
    monkeypatch.setattr(RoadEnv, "resets", 0)
    monkeypatch.setattr(RoadEnv, "crash_at_reset", None)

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


def biased_heads(biases: list[list[float]]):
    q = gate_prior.make_gate_q(in_dim=4, n_options=3, heads=len(biases))
    with torch.no_grad():
        for head, bias in zip(q.members(), biases, strict=True):
            head.net[-1].bias.copy_(torch.tensor(bias))
    return q


def test_the_ensemble_overrides_the_prior_only_where_every_head_picks_the_same_override():
    x = torch.zeros(1, 4)
    agree_stop = biased_heads([[0.0, 1.0, 0.5], [0.0, 2.0, 0.0], [0.1, 0.3, 0.2]])
    assert agree_stop(x).argmax(-1).item() == 1
    split = biased_heads([[0.0, 1.0, 0.5], [0.0, 0.0, 2.0], [0.1, 0.3, 0.2]])  # stop, go, stop
    assert split(x).argmax(-1).item() == 0
    one_follows = biased_heads([[0.0, 1.0, 0.5], [1.0, 0.0, 0.0], [0.1, 0.3, 0.2]])
    assert one_follows(x).argmax(-1).item() == 0
    assert one_follows.values(x)[0].tolist() == pytest.approx([1.1 / 3, 1.3 / 3, 0.7 / 3])
    gate = gate_prior.Gate(FakeFeatures(), split, ["follow", "stop", "go"], hold=5, gamma=0.9)
    env = FakeEnv(goal_at=7)
    assert gate.episode(env, seed=0)["overrides"] == 0
    assert all(np.allclose(a, [0.3, 0.0]) for a in env.actions)


def test_every_head_learns_from_a_batch_of_its_own():
    q = gate_prior.make_gate_q(in_dim=3, n_options=2, heads=2)
    target = gate_prior.make_gate_q(in_dim=3, n_options=2, heads=2)
    target.load_state_dict(q.state_dict())
    opt = torch.optim.Adam(q.parameters(), lr=1e-2)
    ones, zeros = torch.ones(4, 3), torch.zeros(4, dtype=torch.int64)
    rewarded = (ones, zeros, torch.ones(4), torch.zeros(4), ones)  # follow is worth 1
    unrewarded = (ones, zeros, torch.zeros(4), torch.zeros(4), ones)
    for _ in range(50):
        gate_prior.update(q, target, opt, [rewarded, unrewarded])
    first, second = (head(ones[:1])[0, 0].item() for head in q.members())
    assert first > 0.5 and abs(second) < 0.1
    with pytest.raises(ValueError):
        gate_prior.update(q, target, opt, [rewarded])  # one batch per head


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
