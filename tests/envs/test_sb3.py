"""The env works with Stable-Baselines3 out of the box: SB3's own check_env on every scenario, and
PPO("MultiInputPolicy") trains on it (issue 14, item 7)."""
import warnings

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env

from dgmrl_sumo.envs import env_id
from dgmrl_sumo.envs.wrappers import SpeedBonus
from dgmrl_sumo.scenarios.catalogue import scenario_names

pytestmark = pytest.mark.slow  # SB3 on the SUMO env (make test-fast leaves it out)


@pytest.mark.parametrize("scenario", scenario_names())
def test_sb3_check_env_passes_on_every_scenario(scenario):
    env = gym.make(env_id(scenario), max_steps=30)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(env.unwrapped, warn=True)  # raises on any real incompatibility
    finally:
        env.close()
    # SB3 only guesses that the (7, N, ...) float graph arrays might be images; the BEV frames are a
    # proper channel-first uint8 image it takes as one
    assert not [w for w in caught if "observation bev" in str(w.message) or "space bev" in str(w.message)]


def test_sb3_ppo_multi_input_policy_trains(tmp_path):
    env = gym.make(env_id("roundabout_easy"), max_steps=60)
    model = PPO("MultiInputPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0, device="cpu", verbose=0)
    model.learn(total_timesteps=256)
    assert model.num_timesteps >= 256
    model.save(tmp_path / "ppo")
    obs, _ = env.reset(seed=0)
    action, _ = PPO.load(tmp_path / "ppo", device="cpu").predict(obs, deterministic=True)
    assert action.shape == (2,) and np.all(np.abs(action) <= 1.0)
    env.close()


def test_the_speed_bonus_wraps_the_registered_env_for_sb3():
    """What the trainers' env workers apply (env.speed_bonus) is a plain gymnasium wrapper."""
    env = SpeedBonus(gym.make(env_id("left_turn"), max_steps=5), bonus=0.01)
    check_env(env, warn=False)
    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.ones(2, np.float32))
    assert reward > info["task_reward"] == 0.0
    env.close()
