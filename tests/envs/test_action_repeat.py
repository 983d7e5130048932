"""env.action_repeat: one decision holds its action for k simulation steps of 0.1 s, and an
episode ends at the very sub-step its collision, goal or step cap happens, with that reward."""

import numpy as np
import pytest

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.envs.driving_env import DrivingEnv

pytestmark = pytest.mark.slow  # every test drives SUMO (make test-fast leaves it out)

GRAPH_KEYS = ("node_features", "adjacency", "node_mask")


def drive(env, action, seed):
    """(rewards, final info, final obs, decisions) of one episode at a constant action."""
    obs, _ = env.reset(seed=seed)
    rewards, decisions = [], 0
    while True:
        obs, reward, terminated, truncated, info = env.step(action)
        rewards.append(reward)
        decisions += 1
        if terminated or truncated:
            return rewards, info, obs, decisions


def test_a_repeated_action_ends_where_the_single_steps_end():
    """The same constant action, once per 0.1 s and once per 0.5 s: the same simulation, so the
    same outcome at the same simulation step, the same reward and the same last observation
    (the history stays at 0.1 s spacing). Both a collision and a success are covered."""
    single = DrivingEnv("left_turn", split="train", obs_keys=GRAPH_KEYS)
    repeated = DrivingEnv("left_turn", split="train", obs_keys=GRAPH_KEYS, action_repeat=5)
    seen = set()
    for seed in range(12):
        action = np.array([1.0, 0.0], np.float32)  # 10 m/s through the junction: crashes in some traffic
        r1, info1, obs1, n1 = drive(single, action, seed)
        r5, info5, obs5, n5 = drive(repeated, action, seed)
        assert info5["episode_steps"] == info1["episode_steps"] == n1
        assert n5 == -(-n1 // 5)
        assert sum(r5) == sum(r1) and r5[-1] == r1[-1] and not any(r5[:-1])
        assert info5["is_success"] == info1["is_success"] and info5["collision"] == info1["collision"]
        assert info5["sim_steps"] == n1 - 5 * (n5 - 1)
        for key in GRAPH_KEYS:
            np.testing.assert_array_equal(obs5[key], obs1[key])
        seen.add("collision" if info1["collision"] else "success" if info1["is_success"] else "timeout")
        if {"collision", "success"} <= seen:
            break
    assert {"collision", "success"} <= seen


def test_the_step_cap_truncates_inside_a_decision():
    env = DrivingEnv("left_turn", split="train", obs_keys=GRAPH_KEYS, action_repeat=5, max_steps=13)
    _, info, _, decisions = drive(env, np.array([-1.0, 0.0], np.float32), seed=0)  # stands still: times out
    assert info["timeout"] and info["episode_steps"] == 13 and decisions == 3 and info["sim_steps"] == 3


@pytest.mark.parametrize("bad", [0, -2, 1.5])
def test_a_bad_action_repeat_is_one_line(bad):
    with pytest.raises(UserInputError, match="action_repeat"):
        DrivingEnv("left_turn", action_repeat=bad)
