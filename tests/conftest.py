"""Shared test set-up (one torch thread per test process: pytest-xdist runs two of them) and what
several test files use: the shipped scenarios, small observation spaces and random observations,
the tiny config of training tests (`from conftest import TINY`), and the campaign fixtures of
helpers/campaign.py.

The tests are laid out like the package (tests/agents/ tests dgmrl_sumo/agents/, ...; tests/project/
the contracts across it); code they share is in helpers/. This is the only conftest.py: one in a
sub-folder would take this one's place as the module `conftest` that tests import from."""
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402

torch.set_num_threads(1)

pytest.register_assert_rewrite("helpers")  # their asserts explain themselves as the tests' do
pytest_plugins = ["helpers.campaign"]  # its fixtures: tiny_prior, reference

# the scenarios this repository ships (tests of what ships; the code reads the catalogue)
SHIPPED_SCENARIOS = ("left_turn", "roundabout_easy", "roundabout_medium", "roundabout_hard")


def obs_space(n_nodes: int, n_features: int, hw: int) -> dict:
    """A small observation space {key: (shape, dtype)} with the env's layout (3 BEV frames, 7 snapshots)."""
    return {"bev": ((9, hw, hw), np.uint8), "node_features": ((7, n_nodes, n_features), np.float32),
            "adjacency": ((7, n_nodes, n_nodes), np.float32), "node_mask": ((7, n_nodes), np.float32)}


def random_obs(space: dict, n: int, rng: np.random.Generator) -> dict:
    """A batch of random observations of `space`: the first 3 nodes real, the others at random."""
    _, nodes, features = space["node_features"][0]
    hw = space["bev"][0][-1]
    mask = np.ones((n, 7, nodes), np.float32)
    mask[:, :, 3:] = rng.random((n, 7, nodes - 3)) > 0.5
    adj = rng.random((n, 7, nodes, nodes)).astype(np.float32) * mask[..., None] * mask[..., None, :]
    return {
        "bev": rng.integers(0, 256, (n, 9, hw, hw), dtype=np.uint8),
        "node_features": rng.random((n, 7, nodes, features), dtype=np.float32) * mask[..., None],
        "adjacency": adj,
        "node_mask": mask,
    }


# small networks and short runs for training tests (`--set` overrides); each test file adds its own
# step counts (warm-up, episode cap)
TINY = ["encoder.cnn_channels=[4,8,8,8]", "encoder.image_dim=16", "encoder.graph_hidden=8",
        "encoder.attention_heads=2", "torch_threads=1", "n_envs=1", "log.checkpoint_every=100",
        "sac.batch_size=8", "sac.hidden=[32,32]", "sac.buffer_size=1000",
        "prior.members=2", "prior.epochs=1", "prior.demo_episodes=2", "prior.hidden=[16]",
        "prior.dagger_rounds=1", "prior.dagger_episodes=1", "prior.pushed_episodes=1",
        "prior.encoder.cnn_channels=[4,8,8,8]", "prior.encoder.image_dim=16", "prior.encoder.graph_hidden=8",
        "prior.encoder.attention_heads=2", "ppo.rollout_steps=64", "ppo.minibatch_size=32", "ppo.epochs=2",
        "ppo.hidden=[16]"]
