"""sac.residual: the policy is the prior plus a learnt correction (the untrained policy is the prior
itself), and it is loaded with the run's prior wherever it acts. Also sac.actor_encoder prior: the
actor starts as a copy of the prior's first member."""

import argparse

import numpy as np
import pytest
import torch
from conftest import TINY as TINY_RUN
from helpers.sac_kl import SPACE, fixed_batch, random_obs, tiny_enc, tiny_prior

from dgmrl_sumo.agents import SACKL, SACKLConfig
from dgmrl_sumo.agents.common import obs_to_tensors
from dgmrl_sumo.agents.distributions import kl_diag_gaussians
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.drivers.learned import load_policy
from dgmrl_sumo.training import prior_pipeline as pipeline
from dgmrl_sumo.training.launch import main_train


def residual_agent(prior, **cfg):
    return SACKL(SPACE, 2, tiny_enc(modalities="image"),
                 SACKLConfig(lr=1e-3, hidden=(32, 32), seed=1, residual=True, **cfg), prior=prior)


def policy_and_prior(agent, prior, obs):
    t, _ = obs_to_tensors(obs, agent.obs_keys, agent.spec, agent.device)
    with torch.no_grad():
        return agent._policy(t), prior.distribution(obs)


def test_the_untrained_residual_policy_is_the_prior():
    prior = tiny_prior()
    agent = residual_agent(prior)
    obs = random_obs(16, np.random.default_rng(0))
    (mean, std), (p_mean, p_std) = policy_and_prior(agent, prior, obs)
    assert torch.equal(mean, p_mean) and torch.equal(std, p_std)
    assert np.array_equal(agent.act(obs, deterministic=True), prior.act(obs, deterministic=True))
    assert float(kl_diag_gaussians(mean, std, p_mean, p_std).abs().max()) == 0.0


def test_training_corrects_the_prior_and_the_kl_measures_the_correction():
    prior = tiny_prior()
    agent = residual_agent(prior, alpha=0.0)
    batch = fixed_batch()
    for _ in range(30):
        agent.update(batch)
    obs = random_obs(16, np.random.default_rng(0))
    (mean, std), (p_mean, p_std) = policy_and_prior(agent, prior, obs)
    assert not torch.allclose(mean, p_mean)
    kl = kl_diag_gaussians(mean, std, p_mean, p_std)
    assert float(kl.min()) > 0.0


def test_a_residual_export_acts_the_same_with_its_prior_and_refuses_without():
    prior = tiny_prior()
    agent = residual_agent(prior)
    for _ in range(10):
        agent.update(fixed_batch())
    obs = random_obs(8, np.random.default_rng(2))
    acting = SACKL.acting_state(agent.state_dict())
    loaded = SACKL.from_state_dict(acting, prior=prior, acting_only=True)
    assert np.array_equal(loaded.act(obs, deterministic=True), agent.act(obs, deterministic=True))
    with pytest.raises(RuntimeError, match="acting only"):
        loaded.update(fixed_batch())
    with pytest.raises(UserInputError, match="acts on its expert prior"):
        SACKL.from_state_dict(acting)


def test_a_prior_copied_actor_acts_as_the_priors_first_member():
    prior = tiny_prior()
    agent = SACKL(SPACE, 2, tiny_enc(modalities="image"), SACKLConfig(hidden=(32, 32), actor_encoder="prior"),
                  prior=prior)
    obs = random_obs(8, np.random.default_rng(3))
    t, _ = obs_to_tensors(obs, prior.obs_keys, prior.spec, prior.device)
    with torch.no_grad():
        member_mean, _ = prior.members[0](t)
    assert np.allclose(agent.act(obs, deterministic=True), member_mean.clamp(-1, 1).numpy())
    loaded = SACKL.from_state_dict(SACKL.acting_state(agent.state_dict()))  # no prior needed to act
    assert np.array_equal(loaded.act(obs, deterministic=True), agent.act(obs, deterministic=True))


@pytest.mark.parametrize("setting,message", [
    ({"residual": True, "use_prior": False}, "sac.residual needs an expert prior"),
    ({"actor_encoder": "prior", "use_prior": False}, "sac.actor_encoder prior needs an expert prior"),
])
def test_settings_without_a_prior_are_refused(setting, message):
    with pytest.raises(UserInputError, match=message):
        SACKLConfig(**setting)


@pytest.mark.slow
def test_a_residual_run_is_evaluated_with_its_own_prior(tmp_path, monkeypatch):
    monkeypatch.setattr(pipeline, "DATA_DIR", tmp_path / "data")
    run = tmp_path / "run"
    args = argparse.Namespace(scenario="left_turn", algo="eprl", seed=0, steps=120, out=str(run), resume=False,
                              device="cpu", config=None, quiet=True,
                              set=TINY_RUN + ["env.max_steps=60", "sac.warmup_steps=100", "sac.residual=true"])
    assert main_train(args) == 0
    policy = load_policy(run=run)
    assert policy.agent.prior is not None and policy.agent.cfg.residual
    (run / "prior.pt").unlink()
    with pytest.raises(UserInputError, match="prior.pt: missing"):
        load_policy(run=run)
