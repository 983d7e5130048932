"""The option gate over the expert prior (agents.gate): n-step targets over options of different
lengths, the untrained gate driving exactly like the prior, an option that ends the episode in one
of its sub-steps keeping that step's reward and ending there, the time-aware gate's clock and its
terminal timeouts, the unanimous ensemble, GateAgent acting step by step as Gate drives, and the
prior's outputs remembered by observation inside `remembering()`."""
import numpy as np
import pytest
import torch
from helpers.sac_kl import random_obs, tiny_prior

from dgmrl_sumo.agents.common import obs_to_tensors
from dgmrl_sumo.agents.gate import (
    Gate,
    GateAgent,
    GateConfig,
    GateQ,
    NStepReplay,
    PriorFeatures,
    make_gate_q,
    update,
)
from dgmrl_sumo.core.errors import UserInputError


def decision(feat_value: float, option: int, reward: float, steps: int, terminated: bool, next_value: float):
    return (np.full(3, feat_value, np.float32), option, reward, steps, terminated, np.full(3, next_value, np.float32))


def test_n_step_targets_discount_by_the_simulation_steps_each_option_took():
    gamma = 0.9
    replay = NStepReplay(capacity=10, dim=3, gamma=gamma, n_step=2)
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
    replay = NStepReplay(capacity=2, dim=3, gamma=0.9, n_step=1)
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
    q = GateQ(in_dim=4, n_options=2)
    gate = Gate(FakeFeatures(), q, ["follow", "stop"], hold=5, gamma=0.99)
    env = FakeEnv(goal_at=12)
    result = gate.episode(env, seed=0)
    assert result["success"] and result["steps"] == 12 and result["overrides"] == 0
    assert result["decisions"] == 3  # 5 + 5 + 2 steps
    assert all(np.allclose(a, [0.3, 0.0]) for a in env.actions)


def test_an_option_that_reaches_the_goal_mid_hold_ends_there_with_its_reward():
    q = GateQ(in_dim=4, n_options=2)
    with torch.no_grad():
        q.net[-1].bias.copy_(torch.tensor([0.0, 1.0]))  # the gate now always stops
    gate = Gate(FakeFeatures(), q, ["follow", "stop"], hold=5, gamma=0.9)
    env = FakeEnv(goal_at=3)
    record: list = []
    result = gate.episode(env, seed=0, record=record)
    assert len(env.actions) == 3 and all(np.allclose(a, [-1.0, 0.0]) for a in env.actions)
    assert result["success"] and result["overrides"] == 1
    (_, option, reward, steps, terminated, _), = record
    assert option == 1 and steps == 3 and terminated
    assert reward == pytest.approx(0.9 ** 2)  # the goal's +1, discounted to the option's start


def test_the_time_aware_gate_sees_its_clock_and_a_timeout_ends_its_targets():
    q = GateQ(in_dim=6, n_options=2)
    with torch.no_grad():
        q.net[-1].bias.copy_(torch.tensor([0.0, 1.0]))  # always stop: the episode times out
    gate = Gate(FakeFeatures(), q, ["follow", "stop"], hold=5, gamma=0.9, max_steps=12)
    env = FakeEnv(goal_at=100, truncate_at=12)
    record: list = []
    result = gate.episode(env, seed=0, record=record)
    assert result["timeout"] and not result["success"] and result["decisions"] == 3
    clocks = [feat[-2:].tolist() for feat, *_ in record]
    assert clocks == [pytest.approx([1.0, 0.0]), pytest.approx([1 - 5 / 12, 1 / 20]), pytest.approx([1 - 10 / 12, 2 / 20])]
    assert [ends for *_, ends, _ in record] == [False, False, True]
    untimed = Gate(FakeFeatures(), GateQ(in_dim=4, n_options=2), ["follow", "stop"], hold=5,
                              gamma=0.9)
    untimed_record: list = []
    untimed.episode(FakeEnv(goal_at=100, truncate_at=12), seed=0, record=untimed_record)
    assert untimed_record[-1][4] is False  # without the clock a timeout bootstraps


def test_the_decision_hook_sees_every_decision_with_its_option_and_the_steps_so_far():
    q = GateQ(in_dim=4, n_options=2)
    gate = Gate(FakeFeatures(), q, ["follow", "stop"], hold=5, gamma=0.99)
    seen: list = []
    result = gate.episode(FakeEnv(goal_at=12), seed=0, on_decision=lambda steps, option, env: seen.append((steps, option)))
    assert seen == [(5, "follow"), (10, "follow"), (12, "follow")]
    assert len(seen) == result["decisions"]


def test_the_override_cost_is_charged_to_overriding_decisions_only():
    q = GateQ(in_dim=4, n_options=2)
    with torch.no_grad():
        q.net[-1].bias.copy_(torch.tensor([0.0, 1.0]))  # always stop
    stopper = Gate(FakeFeatures(), q, ["follow", "stop"], hold=5, gamma=0.9, override_cost=0.25)
    record: list = []
    result = stopper.episode(FakeEnv(goal_at=7), seed=0, record=record)
    assert result["success"]  # the cost changes what is learned, not what the env reports
    assert [reward for _, _, reward, *_ in record] == pytest.approx([-0.25, 0.9 ** 1 - 0.25])
    follower = Gate(FakeFeatures(), GateQ(in_dim=4, n_options=2), ["follow", "stop"], hold=5,
                               gamma=0.9, override_cost=0.25)
    record = []
    follower.episode(FakeEnv(goal_at=7), seed=0, record=record)
    assert [reward for _, _, reward, *_ in record] == pytest.approx([0.0, 0.9 ** 1])


def biased_heads(biases: list[list[float]]):
    q = make_gate_q(in_dim=4, n_options=3, heads=len(biases))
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
    gate = Gate(FakeFeatures(), split, ["follow", "stop", "go"], hold=5, gamma=0.9)
    env = FakeEnv(goal_at=7)
    assert gate.episode(env, seed=0)["overrides"] == 0
    assert all(np.allclose(a, [0.3, 0.0]) for a in env.actions)


def test_every_head_learns_from_a_batch_of_its_own():
    q = make_gate_q(in_dim=3, n_options=2, heads=2)
    target = make_gate_q(in_dim=3, n_options=2, heads=2)
    target.load_state_dict(q.state_dict())
    opt = torch.optim.Adam(q.parameters(), lr=1e-2)
    ones, zeros = torch.ones(4, 3), torch.zeros(4, dtype=torch.int64)
    rewarded = (ones, zeros, torch.ones(4), torch.zeros(4), ones)  # follow is worth 1
    unrewarded = (ones, zeros, torch.zeros(4), torch.zeros(4), ones)
    for _ in range(50):
        update(q, target, opt, [rewarded, unrewarded])
    first, second = (head(ones[:1])[0, 0].item() for head in q.members())
    assert first > 0.5 and abs(second) < 0.1
    with pytest.raises(ValueError):
        update(q, target, opt, [rewarded])  # one batch per head




class StopBetween(torch.nn.Module):
    """A gate's Q that stops while the fake observation (the step count, feature 0) lies in [low, high)
    and, with a clock, also while more than half of the episode is left."""

    def __init__(self, low: float, high: float, timed: bool = False) -> None:
        super().__init__()
        self.low, self.high, self.timed = low, high, timed

    def forward(self, x):
        stop = (x[:, 0] >= self.low) & (x[:, 0] < self.high)
        if self.timed:
            stop = stop | (x[:, -2] > 0.5)
        return torch.stack([(~stop).float(), stop.float()], dim=-1)


def drive_step_by_step(agent: GateAgent, env) -> list:
    obs, _ = env.reset(seed=0)
    agent.reset()
    while True:
        obs, _, terminated, truncated, _ = env.step(agent.act(obs))
        if terminated or truncated:
            return env.actions


@pytest.mark.parametrize("timed", [False, True])
def test_the_gate_agent_acts_step_by_step_exactly_as_the_gate_drives_an_episode(timed):
    gate = Gate(FakeFeatures(), StopBetween(4, 9, timed), ["follow", "stop"], hold=5, gamma=0.9,
                max_steps=40 if timed else None)
    by_options = FakeEnv(goal_at=23)
    result = gate.episode(by_options, seed=0)
    assert 0 < result["overrides"] < result["decisions"]  # it follows and it stops
    agent = GateAgent(gate, spec={})
    step_by_step = drive_step_by_step(agent, FakeEnv(goal_at=23))
    assert np.array_equal(np.array(step_by_step), np.array(by_options.actions))
    assert (agent.decisions, agent.overrides) == (result["decisions"], result["overrides"])
    again = drive_step_by_step(agent, FakeEnv(goal_at=23))  # reset() starts a fresh episode
    assert np.array_equal(np.array(again), np.array(by_options.actions))


def test_a_gate_state_loads_only_as_a_gate_and_only_with_its_prior():
    q = make_gate_q(in_dim=4, n_options=2, heads=2)
    state = GateAgent.state(GateConfig(heads=2), q, sim_steps=123)
    assert state["sim_steps"] == 123 and state["config"]["options"] == ["follow", "stop"]
    with pytest.raises(UserInputError, match="acts on its expert prior"):
        GateAgent.from_state_dict(state)
    with pytest.raises(UserInputError, match="not a gate state"):
        GateAgent.from_state_dict({"format": "dgmrl_sumo.sac_kl/1"})


@pytest.mark.parametrize("section, message", [
    ({"options": ["stop", "follow"]}, "gate.options: must start with follow"),
    ({"options": ["follow", "fly"]}, "gate.options"),
    ({"hold": 0}, "gate.hold: must be an integer >= 1"),
    ({"gamma": 1.5}, "gate.gamma: must be a finite number in"),
    ({"epsilon": float("nan")}, "gate.epsilon"),
    ({"override_cost": float("inf")}, "gate.override_cost"),
    ({"warmup_steps": -1}, "gate.warmup_steps"),
    ({"colour": 1}, "gate.colour: unknown key"),
])
def test_bad_gate_settings_are_refused_by_name(section, message):
    with pytest.raises(UserInputError, match=message):
        GateConfig.from_dict(section)


def test_inside_remembering_the_prior_runs_once_per_observation_and_gives_what_it_gave():
    prior = tiny_prior()  # reads the graph keys, not the bird's-eye view
    batched = random_obs(3, np.random.default_rng(0))
    first, second, third = ({k: v[i] for k, v in batched.items()} for i in range(3))
    features = PriorFeatures(prior)
    fresh = [features(o) for o in (first, second, third)]
    forward_passes = []
    features.batch = lambda obs, run=features.batch: forward_passes.append(1) or run(obs)
    with features.remembering() as memo:
        outputs = [features(o) for o in (first, second, first, third, second)]
        assert (memo.memo_hits, memo.memo_misses, len(forward_passes)) == (2, 3, 3)
    for got, want in zip(outputs, [fresh[0], fresh[1], fresh[0], fresh[2], fresh[1]]):
        assert all(np.array_equal(g, w) for g, w in zip(got, want))
    outputs[0][1][0] += 1.0  # what a caller does with an output never reaches the memo
    with features.remembering() as memo:  # a later block reuses what earlier ones kept
        other_view = {**first, "bev": first["bev"] + 1}  # a key the prior does not read
        moved = {**first, "node_features": first["node_features"] + 0.5}
        again = [features(o) for o in (third, other_view, moved)]
        assert np.array_equal(again[1][1], fresh[0][1])
        assert (memo.memo_hits, memo.memo_misses, len(forward_passes)) == (2, 1, 4)
    features(first)  # outside a block every call runs the prior
    assert len(forward_passes) == 5


def test_remembering_keeps_at_most_its_limit_of_observations():
    batched = random_obs(2, np.random.default_rng(1))
    first, second = ({k: v[i] for k, v in batched.items()} for i in range(2))
    features = PriorFeatures(tiny_prior())
    features.MEMO_LIMIT = 1
    with features.remembering() as memo:
        for o in (first, second, first, second):
            features(o)
    assert (memo.memo_hits, memo.memo_misses) == (1, 3)  # the second was never kept


def test_following_the_slowest_member_takes_its_speed_and_keeps_the_features():
    prior = tiny_prior()
    obs = random_obs(4, np.random.default_rng(2))
    mean_action, mean_feat = PriorFeatures(prior).batch(obs)
    slow_action, slow_feat = PriorFeatures(prior, "slowest_member").batch(obs)
    t, _ = obs_to_tensors(obs, prior.obs_keys, prior.spec, prior.device)
    with torch.no_grad():
        member_means = prior.member_distributions(t)[0]  # (K, B, act_dim)
    slowest = member_means[:, :, 0].min(dim=0).values.clamp(-1, 1).numpy()
    np.testing.assert_allclose(slow_action[:, 0], slowest, rtol=1e-6)
    np.testing.assert_allclose(slow_action[:, 1:], mean_action[:, 1:], rtol=1e-6)  # the lane stays the mixture's
    assert (slow_action[:, 0] <= mean_action[:, 0] + 1e-7).all() and (slow_action[:, 0] < mean_action[:, 0]).any()
    np.testing.assert_array_equal(slow_feat, mean_feat)
    with pytest.raises(UserInputError, match="gate.follow_action: must be one of mixture_mean, slowest_member, auto"):
        GateConfig.from_dict({"follow_action": "fastest"})
