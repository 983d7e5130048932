"""The learners on the training device: update, act, and a checkpoint that moves between devices.

Marked `cuda`: `gpu-check` runs them with DGMRL_TEST_DEVICE=cuda on a GPU machine. Without that
variable they run on CUDA where there is one, else on the CPU, so that every `make test` runs the
code the GPU runs, the device aside.
"""
import io
import os

import numpy as np
import pytest
import torch
from conftest import obs_space, random_obs

from dgmrl_sumo.agents import SACKL, ExpertPrior, PriorConfig, SACKLConfig
from dgmrl_sumo.agents.ppo import PPOAgent, PPOConfig
from dgmrl_sumo.buffers.replay import ReplayBuffer
from dgmrl_sumo.core.device import resolve_device
from dgmrl_sumo.models import EncoderConfig

pytestmark = pytest.mark.cuda

SPACE = obs_space(5, 4, 24)
ENCODER = EncoderConfig(modalities="both", graph_encoder="stc_dgnn", fusion="attention", cnn_channels=(4, 8),
                        image_dim=16, graph_hidden=8, attention_heads=2, lstm_hidden=8)


@pytest.fixture
def device() -> torch.device:
    return resolve_device(os.environ.get("DGMRL_TEST_DEVICE") or "auto")


def to_cpu(state):
    """A state dict as a checkpoint file hands it back, loaded on the CPU."""
    buffer = io.BytesIO()
    torch.save(state, buffer)
    buffer.seek(0)
    return torch.load(buffer, map_location="cpu", weights_only=False)


def prior_on(device, members=2):
    return ExpertPrior(SPACE, 2, EncoderConfig(modalities="graph", graph_encoder="gcn", graph_hidden=8),
                       PriorConfig(members=members, hidden=(16,)), device)


def test_sac_kl_learns_from_the_replay_buffer_and_its_checkpoint_acts_alike_on_the_cpu(device):
    rng = np.random.default_rng(0)
    agent = SACKL(SPACE, 2, ENCODER, SACKLConfig(hidden=(16,), batch_size=8), prior_on(device), device)
    assert {p.device.type for p in agent.nets.parameters()} == {device.type}
    buffer = ReplayBuffer(100, SPACE, 2, n_envs=1, extras=agent.buffer_extras())
    obs = random_obs(SPACE, 1, rng)
    for _ in range(12):
        nxt = random_obs(SPACE, 1, rng)
        nxt = {k: np.concatenate([obs[k][:, 3 if k == "bev" else 1:], v[:, -3 if k == "bev" else -1:]], 1)
               for k, v in nxt.items()}
        buffer.add(obs, agent.act(obs), np.zeros(1), nxt, np.zeros(1, bool), np.zeros(1, bool),
                   obs_extras=agent.prior_stats(obs), next_extras=agent.prior_stats(nxt))
        obs = nxt
    for _ in range(3):
        losses = agent.update(buffer.sample(8, rng))
    assert np.isfinite(list(losses.values())).all()
    probe = random_obs(SPACE, 4, rng)
    here = agent.act(probe, deterministic=True)
    assert here.shape == (4, 2) and here.dtype == np.float32 and np.abs(here).max() <= 1
    moved = SACKL.from_state_dict(to_cpu(agent.state_dict()), device="cpu")  # acting only, as evaluation loads it
    np.testing.assert_allclose(moved.act(probe, deterministic=True), here, atol=1e-4)


def test_prior_fits_on_the_device_and_loads_on_the_cpu(device, tmp_path):
    rng = np.random.default_rng(1)
    prior = prior_on(device, members=1)
    obs = {k: torch.from_numpy(v).to(device) for k, v in random_obs(SPACE, 16, rng).items() if k in prior.obs_keys}
    actions = torch.rand(16, 2, device=device) * 2 - 1
    member = prior.members[0]
    opt = torch.optim.Adam(member.parameters(), lr=1e-2)
    losses = [float(prior.fit_step(member, opt, obs, actions, torch.zeros_like(actions))) for _ in range(20)]
    assert np.isfinite(losses).all() and losses[-1] < losses[0]
    prior.save(tmp_path / "prior.pt")
    loaded = ExpertPrior.load(tmp_path / "prior.pt", device="cpu")
    probe = random_obs(SPACE, 4, rng)
    np.testing.assert_allclose(loaded.act(probe), prior.act(probe), atol=1e-4)


def test_ppo_updates_on_the_device_and_its_state_moves_to_the_cpu(device):
    rng = np.random.default_rng(2)
    agent = PPOAgent(SPACE, 2, EncoderConfig(modalities="image", cnn_channels=(4, 8), image_dim=8),
                     PPOConfig(hidden=(16,), minibatch_size=16, epochs=1), device)
    obs = random_obs(SPACE, 32, rng)
    raw, logp, value = agent.sample(obs)
    stats = agent.update(obs, raw, logp, rng.normal(size=32), value, rng)
    assert np.isfinite(list(stats.values())).all()
    moved = PPOAgent.from_state_dict(to_cpu(agent.state_dict()), device="cpu")
    np.testing.assert_allclose(moved.act(obs, deterministic=True), agent.act(obs, deterministic=True), atol=1e-4)
