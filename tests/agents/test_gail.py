"""GAIL discriminator: separates expert from random pairs, reward forms, executed controls, state."""

import copy

import numpy as np
import pytest

from dgmrl_sumo.agents.gail import GAILConfig, GAILDiscriminator, executed_controls
from dgmrl_sumo.models import EncoderConfig

HW = 24
SPACE = {"bev": ((9, HW, HW), np.uint8)}
ENC = EncoderConfig(modalities="image", cnn_channels=(4, 8), image_dim=8)




def scenes(n, rng):
    """Noise images with a bright block at the top or at the bottom; the expert drives fast
    (a0 ~ 0.7) in top scenes, slowly (a0 ~ -0.7) in bottom ones, and keeps its lane."""
    top = rng.random(n) < 0.5
    bev = rng.integers(0, 60, (n, 9, HW, HW)).astype(np.uint8)
    bev[top, :, : HW // 2] = 220
    bev[~top, :, HW // 2:] = 220
    expert_a = np.stack([np.where(top, 0.7, -0.7) + rng.normal(0, 0.05, n), np.zeros(n)], 1).astype(np.float32)
    return {"bev": bev}, expert_a, top


def test_executed_controls_match_the_env_mapping():
    a = np.array([[1.7, 0.2], [-0.3, 0.34], [0.1, -0.5], [-2.0, -0.2]], np.float32)
    np.testing.assert_allclose(executed_controls(a).numpy(), [[1, 0], [-0.3, 1], [0.1, -1], [-1, 0]], rtol=1e-6)


@pytest.mark.slow  # trains the discriminator for seconds
def test_discriminator_separates_expert_from_random_actions():
    rng = np.random.default_rng(0)
    obs, expert_a, _ = scenes(512, rng)
    disc = GAILDiscriminator(SPACE, 2, ENC, GAILConfig(disc_lr=3e-3, disc_epochs=1, minibatch_size=64, hidden=(32,)),
                             expert={**obs, "actions": expert_a})
    for _ in range(50):
        pol_obs, _, _ = scenes(256, rng)
        pol_a = rng.uniform(-1, 1, (256, 2)).astype(np.float32)
        stats = disc.update(pol_obs, pol_a, rng)
    assert set(stats) == {"disc_loss", "disc_expert_acc", "disc_policy_acc", "disc_policy_d"}
    # held-out pairs: expert actions in new scenes vs random actions
    test_obs, test_expert, bright = scenes(400, rng)
    random_a = rng.uniform(-1, 1, (400, 2)).astype(np.float32)
    d_expert = disc.prob_expert(test_obs, test_expert)
    d_random = disc.prob_expert(test_obs, random_a)
    accuracy = 0.5 * ((d_expert > 0.5).mean() + (d_random < 0.5).mean())
    assert accuracy > 0.8
    # it uses the scene: the expert's action of the other kind of scene looks less expert
    swapped = test_expert.copy()
    swapped[:, 0] *= -1
    assert disc.prob_expert(test_obs, swapped).mean() < d_expert.mean() - 0.3
    # the reward follows D: higher for expert pairs; -log(1 - D) exactly
    r_expert, r_random = disc.reward(test_obs, test_expert), disc.reward(test_obs, random_a)
    assert r_expert.mean() > r_random.mean() and r_random.min() >= 0
    np.testing.assert_allclose(r_expert, -np.log1p(-d_expert.astype(np.float64)), rtol=1e-3, atol=1e-4)


def test_log_d_reward_form_and_state_round_trip():
    rng = np.random.default_rng(1)
    obs, expert_a, _ = scenes(64, rng)
    cfg = GAILConfig(reward="log_d", hidden=(8,))
    disc = GAILDiscriminator(SPACE, 2, ENC, cfg, expert={**obs, "actions": expert_a})
    disc.update(obs, rng.uniform(-1, 1, (64, 2)).astype(np.float32), rng)
    r = disc.reward(obs, expert_a)
    assert r.max() <= 0
    np.testing.assert_allclose(r, np.log(disc.prob_expert(obs, expert_a)), rtol=1e-4, atol=1e-5)
    other = GAILDiscriminator(SPACE, 2, ENC, cfg)
    other.load_state_dict(copy.deepcopy(disc.state_dict()))
    np.testing.assert_array_equal(other.reward(obs, expert_a), r)
    with pytest.raises(RuntimeError, match="expert"):
        other.update(obs, expert_a, rng)
    with pytest.raises(Exception, match="gail.reward"):
        GAILConfig(reward="log")
    with pytest.raises(Exception, match="shape"):
        GAILDiscriminator(SPACE, 2, ENC, cfg, expert={"bev": obs["bev"][:, :3], "actions": expert_a})
