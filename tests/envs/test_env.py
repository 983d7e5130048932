"""The gymnasium env through its public API: checker, rendering, determinism, seed splits,
history padding, action mapping and bad input."""

import math

import gymnasium as gym
import numpy as np
import pytest
from conftest import SHIPPED_SCENARIOS
from gymnasium.utils.env_checker import check_env

import dgmrl_sumo  # noqa: F401 - registers the env ids
from dgmrl_sumo.agents.factory import obs_keys_of
from dgmrl_sumo.core.config import load_config
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import NETWORKS_DIR
from dgmrl_sumo.envs import env_id
from dgmrl_sumo.envs.driving_env import DrivingEnv
from dgmrl_sumo.envs.spec import action_to_controls, controls_to_action
from dgmrl_sumo.perf.env import bench_env

pytestmark = pytest.mark.slow  # most tests reset SUMO episodes (make test-fast leaves it out)

RED = (255, 0, 0)
KEYS = ("bev", "node_features", "adjacency", "node_mask")


def registered_ids() -> list[str]:
    return sorted(eid for eid in gym.registry if eid.startswith("dgmrl_sumo/"))


def run_fixed(env, seed: int, actions: np.ndarray):
    """reset(seed) then the given actions; (list of observations, rewards, reset info)."""
    obs, info = env.reset(seed=seed)
    observations, rewards = [obs], []
    for a in actions:
        obs, r, terminated, truncated, _ = env.step(a)
        observations.append(obs)
        rewards.append(r)
        if terminated or truncated:
            break
    return observations, rewards, info


# ------------------------------------------------------------------------- registration / checker

def test_every_shipped_scenario_is_registered():
    ids = registered_ids()
    for name in SHIPPED_SCENARIOS:
        assert env_id(name) in ids


@pytest.mark.parametrize("eid", registered_ids())
def test_gymnasium_env_checker(eid):
    env = gym.make(eid)
    try:
        check_env(env.unwrapped, skip_render_check=True)
        obs, info = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        assert obs["bev"].shape == (9, 80, 80) and obs["bev"].dtype == np.uint8
        assert obs["node_features"].shape == (7, 10, 8) and obs["adjacency"].shape == (7, 10, 10)
        assert obs["node_mask"].shape == (7, 10) and obs["node_mask"][:, 0].min() == 1.0
        assert info["is_success"] is False and "traffic_seed" in info
        for _ in range(5):
            obs, r, terminated, truncated, info = env.step(env.action_space.sample())
            assert env.observation_space.contains(obs)
            assert r in (-1.0, 0.0, 1.0) and {"is_success", "collision", "traffic_seed"} <= set(info)
    finally:
        env.close()


def test_render_rgb_array_shows_the_ego_in_red_where_it_is():
    env = gym.make(env_id("left_turn"), render_mode="rgb_array")
    try:
        env.reset(seed=1)
        for _ in range(3):
            env.step(np.array([0.5, 0.0], np.float32))
        img = env.render()
        assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
        red = np.all(img == np.array(RED, np.uint8), axis=-1)
        assert red.sum() >= 4
        # the red blob is where the ego is: world -> picture pixels through the road layer's bounds
        base = env.unwrapped
        x0, y0, x1, y1 = base.road.bounds
        m = (x1 - x0) / img.shape[1]
        ex, ey = base.states.x[0], base.states.y[0]
        rows, cols = np.nonzero(red)
        assert abs(rows.mean() - (y1 - ey) / m) < 3 and abs(cols.mean() - (ex - x0) / m) < 3
        # without render_mode there is no picture
        plain = DrivingEnv("left_turn")
        assert plain.render() is None
    finally:
        env.close()


# --------------------------------------------------------------------------------- determinism

def test_same_seed_same_episode_other_seed_other_episode():
    actions = np.random.default_rng(42).uniform(-1, 1, (100, 2)).astype(np.float32)
    env = DrivingEnv("roundabout_medium")
    obs_a, rew_a, info_a = run_fixed(env, 7, actions)
    obs_c, rew_c, info_c = run_fixed(env, 8, actions)
    env_b = DrivingEnv("roundabout_medium")  # a fresh env object, same process
    obs_b, rew_b, info_b = run_fixed(env_b, 7, actions)
    assert len(obs_a) == len(obs_b) > 50
    assert rew_a == rew_b and info_a["traffic_seed"] == info_b["traffic_seed"]
    for oa, ob in zip(obs_a, obs_b):
        for k in KEYS:
            np.testing.assert_array_equal(oa[k], ob[k], err_msg=k)
    # the scene changes along the episode (the comparison above is not of constant arrays)
    assert not np.array_equal(obs_a[0]["bev"], obs_a[50]["bev"])
    assert (info_c["traffic_seed"], info_c["warmup_s"]) != (info_a["traffic_seed"], info_a["warmup_s"])
    n = min(len(obs_a), len(obs_c))
    assert any(not np.array_equal(obs_a[i][k], obs_c[i][k]) for i in range(n) for k in KEYS)


@pytest.mark.parametrize("split", ["train", "test"])
def test_split_uses_its_traffic_seed_range(split):
    env = DrivingEnv("left_turn", split=split)
    lo, hi = env.scenario.seeds[split]
    other_lo, other_hi = env.scenario.seeds["test" if split == "train" else "train"]
    seen = set()
    for seed in range(12):
        _, info = env.reset(seed=seed)
        ts = info["traffic_seed"]
        assert lo <= ts < hi and not other_lo <= ts < other_hi
        seen.add(ts)
        _, _, _, _, step_info = env.step(env.action_space.sample())
        assert step_info["traffic_seed"] == ts
    assert len(seen) >= 3


# --------------------------------------------------------------------------------- history

def _assert_all_slots_equal(obs):
    for i in (1, 2):
        np.testing.assert_array_equal(obs["bev"][3 * i:3 * i + 3], obs["bev"][0:3])
    for k in ("node_features", "adjacency", "node_mask"):
        for t in range(1, 7):
            np.testing.assert_array_equal(obs[k][t], obs[k][0], err_msg=k)


def test_history_padding_at_reset_and_no_carry_over():
    env = DrivingEnv("left_turn", density="high")
    obs, _ = env.reset(seed=3)
    _assert_all_slots_equal(obs)
    first = obs
    obs1, *_ = env.step(np.array([1.0, 0.0], np.float32))
    # after one step: t-2 and t-1 still repeat the first frame, t is new; the graph shifts by one
    np.testing.assert_array_equal(obs1["bev"][0:3], first["bev"][6:9])
    np.testing.assert_array_equal(obs1["bev"][3:6], first["bev"][6:9])
    for k in ("node_features", "adjacency", "node_mask"):
        np.testing.assert_array_equal(obs1[k][:6], first[k][:6])
    changed = 0
    for _ in range(30):
        obs, _, terminated, truncated, _ = env.step(np.array([1.0, 0.0], np.float32))
        assert not (terminated or truncated)
        changed += not np.array_equal(obs["bev"][0:3], obs["bev"][6:9])
        changed += not np.array_equal(obs["node_features"][0], obs["node_features"][6])
    assert changed > 0  # the history really holds different moments
    # a new episode forgets the old one: equal to the same reset in a fresh env
    new, _ = env.reset(seed=11)
    _assert_all_slots_equal(new)
    fresh, _ = DrivingEnv("left_turn", density="high").reset(seed=11)
    for k in KEYS:
        np.testing.assert_array_equal(new[k], fresh[k])


def test_observations_are_not_shared_between_steps():
    env = DrivingEnv("roundabout_easy")
    obs0, _ = env.reset(seed=0)
    keep = {k: v.copy() for k, v in obs0.items()}
    obs0["bev"][:] = 7  # the caller scribbles on what it got
    obs1, *_ = env.step(np.array([0.0, 0.0], np.float32))
    np.testing.assert_array_equal(obs1["bev"][0:3], keep["bev"][6:9])
    assert obs1["bev"] is not obs0["bev"]


# ------------------------------------------------------------------------------- actions

def test_action_mapping():
    assert action_to_controls(np.array([-1.0, 0.0])) == (0.0, 0)
    assert action_to_controls(np.array([1.0, 0.5])) == (10.0, 1)
    assert action_to_controls([0.0, -0.5]) == (5.0, -1)
    assert action_to_controls([3.0, 0.3]) == (10.0, 0)  # clipped; 0.3 < 1/3 keeps the lane
    with pytest.raises(ValueError):
        action_to_controls([math.nan, 0.0])
    with pytest.raises(ValueError):
        action_to_controls([0.0, 0.0, 0.0])
    for speed, lane in [(0.0, 0), (2.5, 1), (7.5, -1), (10.0, 0)]:
        assert action_to_controls(controls_to_action(speed, lane)) == pytest.approx((speed, lane))


def test_ego_follows_the_speed_action():
    env = DrivingEnv("roundabout_easy", density="low")
    env.reset(seed=2)
    for _ in range(40):  # 4 s at the target: the ego decelerates to 2.5 m/s (6 m/s^2 limit)
        _, _, terminated, truncated, _ = env.step(np.array([-0.5, 0.0], np.float32))
        assert not (terminated or truncated)
    assert env.states.speed[0] == pytest.approx(2.5, abs=0.05)


# ------------------------------------------------------------------------------- bad input

@pytest.mark.parametrize("kwargs, needle", [
    ({"scenario": "no_such_scenario"}, "scenario: unknown value"),
    ({"split": "validation"}, "split: unknown value"),
    ({"density": "extreme"}, "density: unknown value"),
    ({"ego_driver": "robot"}, "ego_driver: unknown value"),
    ({"render_mode": "human"}, "render_mode: unknown value"),
    ({"max_steps": 0}, "max_steps"),
])
def test_bad_options_raise_user_errors(kwargs, needle):
    with pytest.raises(UserInputError, match=needle):
        DrivingEnv(**kwargs)


@pytest.mark.parametrize("content", ["truncated", "empty", "text", "missing"])
def test_broken_net_file_is_named_in_the_error(tmp_path, content):
    bad = tmp_path / f"broken_{content}.net.xml"
    good = (NETWORKS_DIR / "left_turn.net.xml").read_bytes()
    if content == "truncated":
        bad.write_bytes(good[: len(good) // 3])
    elif content == "empty":
        bad.write_bytes(b"")
    elif content == "text":
        bad.write_text("this is not a network\n")
    with pytest.raises(UserInputError) as err:
        DrivingEnv("left_turn", net=str(bad))
    assert bad.name in str(err.value)
    # the process (and its libsumo) is still usable afterwards
    env = DrivingEnv("left_turn")
    env.reset(seed=0)
    env.step(env.action_space.sample())


def test_broken_routes_file_is_named_in_the_error(tmp_path):
    bad = tmp_path / "bad.rou.xml"
    bad.write_text('<routes>\n  <flow id="f" from="nowhere" to="north_out" begin="0" end="9" '
                   'probability="0.1"/>\n</routes>\n')
    with pytest.raises(UserInputError) as err:
        DrivingEnv("left_turn", routes=str(bad))
    assert "bad.rou.xml" in str(err.value)


def test_step_before_reset_and_after_the_end():
    env = DrivingEnv("left_turn", max_steps=3)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2, np.float32))
    env.reset(seed=0)
    for _ in range(3):
        _, r, terminated, truncated, info = env.step(np.zeros(2, np.float32))
    assert truncated and not terminated and info["timeout"] and info["episode_steps"] == 3
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2, np.float32))


def test_two_envs_in_one_process_are_refused_clearly():
    a = DrivingEnv("left_turn")
    b = DrivingEnv("roundabout_easy")
    a.reset(seed=0)
    b.reset(seed=0)  # replaces a's simulation (libsumo: one per process)
    with pytest.raises(RuntimeError, match="one per process"):
        a.step(np.zeros(2, np.float32))
    b.step(np.zeros(2, np.float32))


def test_bench_env_reports_rates():
    result = bench_env("left_turn", steps=60, workers=1, seed=0)
    assert result["steps"] == 60 and result["steps_per_s"] > 0 and result["sumo_steps_per_s"] > 0
    assert result["env_over_sumo"] == pytest.approx(result["steps_per_s"] / result["sumo_steps_per_s"], abs=1e-3)
    assert "load_1min" in result and "vector_speedup" not in result
    with pytest.raises(UserInputError, match="--steps"):
        bench_env("left_turn", steps=0)


# ------------------------------------------------------------------------- observation keys per method

def test_an_env_builds_only_the_keys_asked_for():
    actions = np.tile(np.array([[0.6, 0.0]], np.float32), (30, 1))
    full, _, _ = run_fixed(DrivingEnv("left_turn", split="test"), 3, actions)
    env = DrivingEnv("left_turn", split="test", obs_keys=("node_mask", "node_features"))
    assert tuple(env.observation_space.spaces) == ("node_features", "node_mask")  # in the documented order
    part, _, _ = run_fixed(env, 3, actions)
    assert len(part) == len(full) and all(set(o) == {"node_features", "node_mask"} for o in part)
    for a, b in zip(part, full):  # the same traffic and graphs without drawing the BEV
        np.testing.assert_array_equal(a["node_features"], b["node_features"])
        assert env.observation_space.contains(a)
    with pytest.raises(UserInputError, match="obs_keys"):
        DrivingEnv("left_turn", obs_keys=("bev", "lidar"))


def test_each_method_asks_the_env_for_what_it_reads():
    assert obs_keys_of(load_config("sac_lstm")) == ("node_features", "node_mask")
    assert obs_keys_of(load_config("ppo")) == ("bev", "node_features")  # image encoder + the speed bonus
    assert obs_keys_of(load_config("dgmrl")) == KEYS
    assert obs_keys_of(load_config("eprl")) == KEYS  # the image policy's prior reads the graph too
