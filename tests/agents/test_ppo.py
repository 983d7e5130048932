"""PPO: GAE by hand (terminated vs truncated), the clipped update, the rollout buffer, save/load,
and the trainer's rollout on a stub vector env (truncated steps bootstrap from V(final obs))."""

import copy

import gymnasium as gym
import numpy as np
import pytest
from conftest import obs_space
from conftest import random_obs as shared_random_obs

from dgmrl_sumo.agents.common import load_checkpoint
from dgmrl_sumo.agents.ppo import PPOAgent, PPOConfig
from dgmrl_sumo.buffers.ppo_rollout import RolloutBuffer, compute_gae
from dgmrl_sumo.core.config import load_config, merge
from dgmrl_sumo.models import EncoderConfig
from dgmrl_sumo.training import on_policy as ppo_trainer

HW = 24
SPACE = obs_space(4, 3, HW)
ENC = EncoderConfig(modalities="image", cnn_channels=(4, 8), image_dim=8)




def random_obs(n, rng):
    return shared_random_obs(SPACE, n, rng)


def tiny_agent(**kw):
    return PPOAgent(SPACE, 2, ENC, PPOConfig(hidden=(16,), **kw))


def test_gae_by_hand_terminated_and_truncated():
    """Env 0: step 1 truncated (bootstraps from V(final obs) = 5), step 2 terminated (no bootstrap);
    env 1 never ends: the advantage runs through the whole rollout and bootstraps from the last value."""
    gamma, lam = 0.9, 0.8
    buf = RolloutBuffer(4, 2, SPACE, ("bev",), 2)
    rng = np.random.default_rng(0)
    rewards = [[1, 0], [0, 0], [2, 0], [1, 0]]
    values = [[1, 0], [2, 0], [3, 0], [4, 0]]
    term = [[0, 0], [0, 0], [1, 0], [0, 0]]
    trunc = [[0, 0], [1, 0], [0, 0], [0, 0]]
    final = [[0, 0], [5, 0], [99, 0], [0, 0]]  # 99: a terminated step's final value must be ignored
    for t in range(4):
        buf.add(random_obs(2, rng), np.zeros((2, 2)), np.zeros((2, 2)), np.zeros(2), values[t], rewards[t],
                rewards[t], np.array(term[t], bool), np.array(trunc[t], bool), final[t])
    assert buf.full
    last = np.array([10.0, 1.0])
    nxt = buf.next_values(last)
    np.testing.assert_allclose(nxt[:, 0], [2, 5, 4, 10])
    adv, ret = compute_gae(buf.rewards, buf.values, nxt, buf.terminated, buf.truncated, gamma, lam)
    # env 0: deltas 1 + .9*2 - 1 = 1.8, 0 + .9*5 - 2 = 2.5, 2 - 3 = -1, 1 + .9*10 - 4 = 6
    np.testing.assert_allclose(adv[:, 0], [1.8 + 0.72 * 2.5, 2.5, -1.0, 6.0], rtol=1e-6)
    np.testing.assert_allclose(ret[:, 0], [4.6, 4.5, 2.0, 10.0], rtol=1e-6)
    # env 1: delta only at the end (.9 * 1), carried back by gamma * lam = .72 per step
    np.testing.assert_allclose(adv[:, 1], [0.9 * 0.72 ** 3, 0.9 * 0.72 ** 2, 0.9 * 0.72, 0.9], rtol=1e-6)
    # the two ends differ: terminated discards the bootstrap, truncated keeps it
    adv_swapped, _ = compute_gae(buf.rewards, buf.values, nxt, buf.truncated, buf.terminated, gamma, lam)
    assert adv_swapped[1, 0] == pytest.approx(-2.0) and adv_swapped[2, 0] == pytest.approx(2 + 0.9 * 4 - 3)


def test_rollout_state_round_trip_mid_rollout():
    rng = np.random.default_rng(1)
    buf = RolloutBuffer(5, 1, SPACE, ("bev", "node_mask"), 2)
    for t in range(3):
        buf.add(random_obs(1, rng), rng.normal(size=(1, 2)), rng.uniform(-1, 1, (1, 2)), [t], [t], [t], [0],
                [False], [t == 1], [0.5])
    other = RolloutBuffer(5, 1, SPACE, ("bev", "node_mask"), 2)
    other.load_state_dict(copy.deepcopy(buf.state_dict()))
    assert other.pos == 3 and not other.full
    for name in ("raw_actions", "log_probs", "truncated", "final_values"):
        np.testing.assert_array_equal(getattr(other, name), getattr(buf, name))
    np.testing.assert_array_equal(other.obs["bev"], buf.obs["bev"])
    with pytest.raises(Exception, match="rollout"):
        RolloutBuffer(2, 1, SPACE, ("bev", "node_mask"), 2).load_state_dict(buf.state_dict())


def test_update_raises_logprob_of_advantaged_actions_and_clips():
    """Actions with a0 above the mean get a positive advantage: the policy mean moves up, by a step
    the clip keeps small."""
    rng = np.random.default_rng(0)
    agent = tiny_agent(lr=3e-3, epochs=4, minibatch_size=32, entropy_coef=0.0)
    obs = random_obs(128, rng)
    mean_before = agent.act(obs, deterministic=True)[:, 0].mean()
    raw, logp, values = agent.sample(obs)
    adv = raw[:, 0] - raw[:, 0].mean()
    stats = agent.update(obs, raw, logp, adv, values, rng)
    mean_after = agent.act(obs, deterministic=True)[:, 0].mean()
    assert mean_after > mean_before + 0.05
    assert set(stats) >= {"policy_loss", "value_loss", "entropy", "approx_kl", "clip_frac", "std"}
    assert 0 <= stats["clip_frac"] <= 1 and np.isfinite(stats["approx_kl"])
    # the value head regresses to the returns
    ret = np.full(128, 2.0, np.float32)
    for _ in range(15):
        raw, logp, _ = agent.sample(obs)
        agent.update(obs, raw, logp, np.zeros(128, np.float32), ret, rng)
    assert np.abs(agent.value(obs) - 2.0).mean() < 0.5


def test_actions_box_sampling_and_save_load_round_trip():
    rng = np.random.default_rng(2)
    agent = tiny_agent(init_log_std=1.0)
    obs = random_obs(64, rng)
    a = agent.act(obs)
    assert a.shape == (64, 2) and a.dtype == np.float32 and a.min() >= -1 and a.max() <= 1
    raw, logp, v = agent.sample(obs)
    assert np.abs(raw).max() > 1.0  # raw samples are not squashed; the env clips them
    assert logp.shape == (64,) and v.shape == (64,)
    single = agent.act({k: x[0] for k, x in obs.items()}, deterministic=True)
    np.testing.assert_allclose(single, agent.act(obs, deterministic=True)[0], atol=1e-6)
    agent.update(obs, raw, logp, rng.normal(size=64), v, rng)
    sd = copy.deepcopy(agent.state_dict())
    again = PPOAgent.from_state_dict(sd).eval()
    np.testing.assert_array_equal(again.act(obs, deterministic=True), agent.act(obs, deterministic=True))
    # the sampling generator is part of the state: both draw the same actions next
    np.testing.assert_array_equal(again.sample(obs)[0], agent.sample(obs)[0])
    with pytest.raises(Exception, match="PPO agent state"):
        PPOAgent.from_state_dict({"format": "nope"})
    with pytest.raises(Exception, match="ppo.minibatch_size"):
        PPOConfig.from_dict({"minibatch_size": 0})
    with pytest.raises(Exception, match="unknown key"):
        PPOConfig.from_dict({"lr2": 1.0})


class StubVectorEnv:
    """A deterministic stand-in for SumoVectorEnv: episodes of env i last 3 + i steps, env 0's end
    by termination (reward 1), env 1's by truncation; bev pixels count the steps."""

    def __init__(self, n_envs):
        self.num_envs = n_envs
        self.single_observation_space = gym.spaces.Dict({
            k: gym.spaces.Box(0, 255 if dt == np.uint8 else 1, shape, dtype=dt) for k, (shape, dt) in SPACE.items()})
        self.t = np.zeros(n_envs, int)
        self.seeds = list(range(n_envs))

    def _obs(self):
        obs = {k: np.zeros((self.num_envs,) + shape, dt) for k, (shape, dt) in SPACE.items()}
        for i in range(self.num_envs):
            obs["bev"][i] = 10 * self.t[i] + 50 * i
        return obs

    def reset(self, seed=None):
        self.t[:] = 0
        return self._obs(), {"reset_info": [{"episode_seed": s} for s in self.seeds]}

    def replay(self, seeds, actions):
        self.t[:] = [len(a) for a in actions]
        return self._obs(), {}

    def step_async(self, actions):
        self.actions = actions

    def step_wait(self):
        n = self.num_envs
        self.t += 1
        ends = self.t >= 3 + np.arange(n)
        terms, truncs = ends & (np.arange(n) == 0), ends & (np.arange(n) == 1)
        final = self._obs()
        infos = {"final_obs": [None] * n, "infos": []}
        for i in range(n):
            info = {"is_success": bool(terms[i])}
            if ends[i]:
                infos["final_obs"][i] = {k: v[i].copy() for k, v in final.items()}
                self.t[i] = 0
                info["reset_info"] = {"episode_seed": 100 + i}
            infos["infos"].append(info)
        return self._obs(), terms.astype(np.float32), terms, truncs, infos

    def close(self):
        pass


def test_trainer_rollout_bootstraps_truncated_steps_from_final_obs(tmp_path):
    config = load_config("ppo")
    config = merge(config, {"device": "cpu", "n_envs": 2, "total_steps": 24, "torch_threads": 1,
                            "encoder": {"cnn_channels": [4, 8], "image_dim": 8},
                            "ppo": {"rollout_steps": 6, "minibatch_size": 6, "hidden": [8]},
                            "env": {"speed_bonus": 0.0}}, "test")

    class StubTrainer(ppo_trainer.PPOTrainer):
        def _make_env(self):
            return StubVectorEnv(2)

        def _update(self):
            r = self.rollout
            final_obs = {k: np.zeros((1,) + shape, dt) for k, (shape, dt) in SPACE.items()}
            final_obs["bev"][:] = 10 * 4 + 50  # env 1's last observation of an episode (t = 4)
            seen.append({"truncated": r.truncated.copy(), "terminated": r.terminated.copy(),
                         "final_values": r.final_values.copy(), "rewards": r.rewards.copy(),
                         "v_final": float(self.agent.value(final_obs)[0])})
            super()._update()

    seen = []
    trainer = StubTrainer(config, tmp_path / "run", progress=False)
    result = trainer.run()
    assert result["steps"] == 24 and len(seen) == 2  # 12 vector steps, rollouts of 6
    first, second = seen
    np.testing.assert_array_equal(first["terminated"][:, 0], [0, 0, 1, 0, 0, 1])
    np.testing.assert_array_equal(first["rewards"][:, 0], [0, 0, 1, 0, 0, 1])
    np.testing.assert_array_equal(first["truncated"][:, 1], [0, 0, 0, 1, 0, 0])
    np.testing.assert_array_equal(second["truncated"][:, 1], [0, 1, 0, 0, 0, 1])
    # a truncated step bootstraps from V(its final observation), under the rollout's own policy
    assert first["final_values"][3, 1] == pytest.approx(first["v_final"], abs=1e-6)
    assert second["final_values"][1, 1] == pytest.approx(second["v_final"], abs=1e-6)
    assert first["v_final"] != second["v_final"]  # the update changed the critic in between
    assert not first["final_values"][:, 0].any()  # env 0 only terminates: never bootstrapped
    log = (tmp_path / "run" / "training_log.csv").read_text().splitlines()
    assert log[0].startswith("step,episode,return") and len(log) - 1 == 4 + 3  # env 0: 4 episodes, env 1: 3
    # the run stopped right after both envs ended an episode and a rollout: empty histories load
    ck = load_checkpoint(tmp_path / "run" / "checkpoints" / "last.pt")
    assert ck["rollout"]["pos"] == 0 and [len(a) for a in ck["ep_actions"]] == [0, 0]
    config["total_steps"] = 30
    resumed = StubTrainer(config, tmp_path / "run", resume=True, progress=False)
    assert resumed.run()["steps"] == 30 and resumed.episodes == 7 + 1 and resumed.rollout.pos == 3
