"""SumoVectorEnv: workers in processes, same-step autoreset, and recovery from a killed worker."""

import os
import signal
import time

import numpy as np
import pytest

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.envs.driving_env import DrivingEnv
from dgmrl_sumo.envs.vector import SumoVectorEnv

pytestmark = pytest.mark.slow  # SUMO env workers (make test-fast leaves it out)

KEYS = ("bev", "node_features", "adjacency", "node_mask")
SCENARIO = "roundabout_easy"
ACTION = np.array([0.2, 0.0], np.float32)


def row(obs, i):
    return {k: obs[k][i] for k in KEYS}


@pytest.fixture
def venv():
    env = SumoVectorEnv({"scenario": SCENARIO}, 2)
    yield env
    env.close()


@pytest.mark.slow
def test_killed_worker_is_restarted_and_the_other_env_goes_on(venv):
    obs, info = venv.reset(seed=5)
    assert [ri["episode_seed"] for ri in info["reset_info"]] == [5, 6]
    # the reference for env 1: the same seed and actions in this process
    ref = DrivingEnv(SCENARIO)
    ref_obs, _ = ref.reset(seed=6)
    for k in KEYS:
        np.testing.assert_array_equal(obs[k][1], ref_obs[k])
    actions = np.stack([ACTION, ACTION])
    for _ in range(5):
        obs, rewards, terms, truncs, infos = venv.step(actions)
        ref_obs, *_ = ref.step(ACTION)
        assert not (terms.any() or truncs.any() or infos["worker_restarted"].any())
    last0 = row(obs, 0)

    pids = venv.worker_pids()
    os.kill(pids[0], signal.SIGKILL)
    time.sleep(0.2)  # mid-episode: the worker is gone before the next step
    obs, rewards, terms, truncs, infos = venv.step(actions)
    ref_obs, *_ = ref.step(ACTION)
    assert truncs[0] and not terms[0] and rewards[0] == 0.0
    assert infos["worker_restarted"].tolist() == [True, False]
    assert not truncs[1] and not terms[1]
    # the finished episode's last observation is the one seen before the crash
    for k in KEYS:
        np.testing.assert_array_equal(infos["final_obs"][0][k], last0[k])
    # env 0 starts a valid new episode (fresh history), env 1 is exactly where it would be anyway
    new0 = row(obs, 0)
    assert venv.single_observation_space.contains(new0)
    np.testing.assert_array_equal(new0["bev"][0:3], new0["bev"][6:9])
    assert "episode_seed" in infos["infos"][0]["reset_info"]
    for k in KEYS:
        np.testing.assert_array_equal(obs[k][1], ref_obs[k])
    new_pids = venv.worker_pids()
    assert new_pids[0] != pids[0] and new_pids[1] == pids[1]

    for _ in range(5):  # and it keeps working
        obs, rewards, terms, truncs, infos = venv.step(actions)
        ref_obs, *_ = ref.step(ACTION)
        assert not infos["worker_restarted"].any()
        assert venv.observation_space.contains(obs)
    for k in KEYS:
        np.testing.assert_array_equal(obs[k][1], ref_obs[k])
    assert venv.restarts == [1, 0]

    # a worker killed while its step is in flight (step_async sent, step_wait not yet called)
    venv.step_async(actions)
    os.kill(venv.worker_pids()[1], signal.SIGKILL)
    obs, rewards, terms, truncs, infos = venv.step_wait()
    if not infos["worker_restarted"][1]:  # it had answered before the signal landed: seen next step
        obs, rewards, terms, truncs, infos = venv.step(actions)
    assert infos["worker_restarted"].tolist() == [False, True] and truncs[1]
    assert venv.observation_space.contains(obs) and venv.restarts == [1, 1]


def test_same_step_autoreset_with_explicit_episode_seeds():
    venv = SumoVectorEnv({"scenario": "left_turn", "max_steps": 4}, 2)
    try:
        obs, _ = venv.reset(seed=0)
        for _ in range(4):
            obs, rewards, terms, truncs, infos = venv.step(np.zeros((2, 2), np.float32))
        assert truncs.all() and not terms.any()
        for i in range(2):
            info = infos["infos"][i]
            assert info["timeout"] and info["episode_steps"] == 4
            final = infos["final_obs"][i]
            assert set(final) == set(KEYS)
            # obs[i] is already the first observation of the next episode (history padded)
            np.testing.assert_array_equal(obs["bev"][i][0:3], obs["bev"][i][6:9])
            # ...which is the reset of its explicit seed (so an episode can be replayed on resume)
            seed = info["reset_info"]["episode_seed"]
            ref_obs, _ = DrivingEnv("left_turn", max_steps=4).reset(seed=seed)
            for k in KEYS:
                np.testing.assert_array_equal(obs[k][i], ref_obs[k])
        # replay rebuilds episodes in progress
        seeds = [infos["infos"][i]["reset_info"]["episode_seed"] for i in range(2)]
        acts = [[np.array([0.5, 0.0], np.float32)] * 2, [np.array([-0.5, 0.0], np.float32)] * 3]
        robs, _ = venv.replay(seeds, acts)
        ref = DrivingEnv("left_turn", max_steps=4)
        for i in range(2):
            o, _ = ref.reset(seed=seeds[i])
            for a in acts[i]:
                o, *_ = ref.step(a)
            for k in KEYS:
                np.testing.assert_array_equal(robs[k][i], o[k])
    finally:
        venv.close()


def test_bad_options_fail_before_any_worker_starts():
    with pytest.raises(UserInputError, match="density"):
        SumoVectorEnv({"scenario": SCENARIO, "density": "extreme"}, 2)
