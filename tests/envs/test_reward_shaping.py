"""The speed bonus (env.speed_bonus, the EPRL code's baselines' shaping): x ego speed / 10 m/s per
step, the speed of the observation the step ended in. For a finished episode that is its last
observation, not the next episode's first (the vector env resets finished episodes in the same step)."""
import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from dgmrl_sumo.core.config import load_config
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.envs.spec import ACTION_DIM
from dgmrl_sumo.envs.vector import SumoVectorEnv
from dgmrl_sumo.envs.wrappers import SpeedBonus, shaped_reward
from dgmrl_sumo.observe.graph import FEATURE_MAX_SPEED, N_FEATURES, SPEED_FEATURE
from dgmrl_sumo.training import base
from dgmrl_sumo.training.launch import make_trainer

N_NODES = 3
EPISODE_STEPS = 4
BONUS = 0.01


def observation(speed_feature: float) -> dict[str, np.ndarray]:
    features = np.zeros((7, N_NODES, N_FEATURES), np.float32)
    features[:, 0, SPEED_FEATURE] = speed_feature
    return {"node_features": features, "node_mask": np.ones((7, N_NODES), np.float32)}


def speed_of_step(k: int) -> float:
    """The ego speed feature after decision k of an episode (0: its first observation)."""
    return 0.1 + 0.2 * k


class FakeDrivingEnv(gym.Env):
    """Episodes that reach the goal (+1) at their 4th step; the ego speed feature grows each step."""

    observation_space = spaces.Dict({
        "node_features": spaces.Box(0.0, 1.0, (7, N_NODES, N_FEATURES), np.float32),
        "node_mask": spaces.Box(0.0, 1.0, (7, N_NODES), np.float32)})
    action_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.steps = 0
        return observation(speed_of_step(0)), {}

    def step(self, action):
        self.steps += 1
        done = self.steps == EPISODE_STEPS
        return observation(speed_of_step(self.steps)), float(done), done, False, {"is_success": done}


class FakeVectorEnv:
    """SumoVectorEnv's interface and same-step resets over FakeDrivingEnvs in this process (its
    workers wrap their env in SpeedBonus as SumoVectorEnv's do): a finished episode's last
    observation is only in infos["final_obs"]."""

    def __init__(self, env_kwargs: dict, n_envs: int, speed_bonus: float = 0.0) -> None:
        self.envs = [SpeedBonus(FakeDrivingEnv(), speed_bonus) if speed_bonus else FakeDrivingEnv()
                     for _ in range(n_envs)]
        self.single_observation_space = FakeDrivingEnv.observation_space

    @staticmethod
    def _batch(observations):
        return {k: np.stack([o[k] for o in observations]) for k in observations[0]}

    def reset(self, seed=None):
        observations = [env.reset(seed=seed)[0] for env in self.envs]
        return self._batch(observations), {"reset_info": [{"episode_seed": 0}] * len(self.envs)}

    def step_async(self, actions) -> None:
        self.actions = actions

    def step_wait(self):
        observations, rewards, terms, infos = [], [], [], []
        for env, action in zip(self.envs, self.actions):
            obs, reward, terminated, _, info = env.step(action)
            if terminated:
                info = dict(info, final_obs=obs, reset_info={"episode_seed": 1})
                obs, _ = env.reset()
            observations.append(obs)
            rewards.append(reward)
            terms.append(terminated)
            infos.append(info)
        n = len(self.envs)
        return (self._batch(observations), np.array(rewards, np.float32), np.array(terms), np.zeros(n, bool),
                {"final_obs": [info.get("final_obs") for info in infos], "infos": infos})

    def close(self) -> None:
        pass


def expected_reward(task_reward: float, speed_feature: float) -> np.float32:
    speed = np.float32(speed_feature) * np.float32(FEATURE_MAX_SPEED)
    return np.float32(task_reward) + np.float32(BONUS) * speed / np.float32(10.0)


@pytest.fixture
def fake_env(monkeypatch):
    monkeypatch.setattr(base, "SumoVectorEnv", FakeVectorEnv)


TINY = {"device": "cpu", "torch_threads": 1, "env": {"speed_bonus": BONUS}, "log": {"checkpoint_every": 10**6},
        "encoder": {"modalities": "kinematic", "lstm_hidden": 8}, "ppo": {"rollout_steps": 64, "hidden": [8]},
        "sac": {"hidden": [8], "buffer_size": 64}}


@pytest.mark.parametrize("method", ["ppo", "sac_lstm"])
def test_a_finished_episode_is_rewarded_by_its_last_speed(method, fake_env, tmp_path):
    """What the learner stores (PPO's rollout, SAC's replay buffer) and the training log's returns:
    the terminal step's bonus is that of the episode's last observation."""
    trainer = make_trainer(load_config(method, TINY), tmp_path / "run", progress=False)
    trainer.run(total_steps=2 * EPISODE_STEPS)
    episode = [expected_reward(float(k == EPISODE_STEPS), speed_of_step(k)) for k in range(1, EPISODE_STEPS + 1)]
    if method == "ppo":
        stored = trainer.rollout.rewards[:, 0]
    else:  # the buffer's frame slots also hold each episode's first frame, which no reward reaches
        stored = trainer.buffer.rewards[trainer.buffer.rewards != 0]
    np.testing.assert_array_equal(stored[:2 * EPISODE_STEPS], np.array(episode * 2, np.float32))
    assert [row["return"] for row in trainer.log.rows] == [round(float(np.sum(episode, dtype=np.float64)), 4)] * 2
    if method == "ppo":  # GAIL takes the bonus out of the rollout's rewards again: it needs the env's own
        np.testing.assert_array_equal(trainer.rollout.env_rewards[:EPISODE_STEPS, 0], [0, 0, 0, 1])


def test_speed_bonus_wrapper_keeps_the_task_reward():
    env = SpeedBonus(FakeDrivingEnv(), BONUS)
    env.reset(seed=0)
    for k in range(1, EPISODE_STEPS + 1):
        _, reward, terminated, _, info = env.step(np.zeros(ACTION_DIM, np.float32))
        assert reward == expected_reward(float(terminated), speed_of_step(k)) and info["task_reward"] == float(terminated)


def test_speed_bonus_needs_the_ego_speed():
    class ImageOnly(FakeDrivingEnv):
        observation_space = spaces.Dict({"bev": spaces.Box(0, 255, (9, 8, 8), np.uint8)})

    with pytest.raises(UserInputError, match="node_features"):
        SpeedBonus(ImageOnly(), BONUS)


@pytest.mark.slow
def test_sumo_workers_shape_a_finished_episode_by_its_last_observation():
    """SumoVectorEnv applies SpeedBonus in its workers, before the same-step reset."""
    venv = SumoVectorEnv({"scenario": "left_turn", "max_steps": 3, "obs_keys": ("node_features",)}, 1,
                         speed_bonus=BONUS)
    try:
        venv.reset(seed=0)
        for _ in range(3):
            obs, rewards, terms, truncs, infos = venv.step(np.ones((1, ACTION_DIM), np.float32))
        assert truncs[0] and not terms[0]
        last = infos["final_obs"][0]["node_features"]
        assert not np.array_equal(last, obs["node_features"][0])  # the next episode's first observation
        assert rewards[0] == shaped_reward(infos["infos"][0]["task_reward"], last, BONUS) > 0
    finally:
        venv.close()
