"""The prior's pull on the expert's own states: sac.demo_kl (every actor loss) and
sac.pretrain_states demos (the actor's KL-only pre-training on demonstration states)."""

import argparse

import numpy as np
import pytest
import torch
from conftest import TINY as TINY_RUN
from conftest import obs_space, random_obs
from helpers.sac_kl import fixed_batch, tiny_enc, tiny_prior

from dgmrl_sumo.agents import SACKL, SACKLConfig
from dgmrl_sumo.agents.sac_kl import PRIOR_MEAN, PRIOR_STD
from dgmrl_sumo.buffers.demos import DemoStates, load_demos
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.training import prior_pipeline as pipeline
from dgmrl_sumo.training.launch import config_from_args
from dgmrl_sumo.training.off_policy import SACKLTrainer

SPACE = obs_space(5, 4, 24)


def demo_states(prior, n=16, seed=3):
    obs = random_obs(SPACE, n, np.random.default_rng(seed))
    mean, std = prior.distribution(obs)
    data = {**obs, "actions": np.zeros((n, 2), np.float32)}
    return DemoStates(data, tuple(obs), {PRIOR_MEAN: mean.numpy(), PRIOR_STD: std.numpy()})


def agent_with(prior, **cfg):
    return SACKL(SPACE, 2, tiny_enc(modalities="image"), SACKLConfig(lr=1e-3, hidden=(32, 32), seed=1, **cfg), prior=prior)


def demo_kl_of(agent, states):
    batch = states.sample(len(states), np.random.default_rng(0))
    with torch.no_grad():
        return float(agent._demo_kl(batch).mean())


def test_pretraining_on_demo_states_fits_the_prior_there_not_on_the_batch():
    prior = tiny_prior()
    states = demo_states(prior)
    # cached stats the untrained prior never gives: only the demo states' KL can teach them
    states.arrays[PRIOR_MEAN][:] = np.array([0.8, -0.5], np.float32)
    states.arrays[PRIOR_STD][:] = 0.2
    on_demos = agent_with(prior, pretrain_updates=1, pretrain_states="demos")
    on_buffer = agent_with(prior, pretrain_updates=1, pretrain_states="buffer")
    before = demo_kl_of(on_demos, states)
    assert before == pytest.approx(demo_kl_of(on_buffer, states))  # same seed, same start
    batch = fixed_batch()
    for i in range(60):
        demos = states.sample(16, np.random.default_rng(i))
        on_demos.update(batch, imitate_prior=True, demo_states=demos)
        on_buffer.update(batch, imitate_prior=True, demo_states=demos)
    assert demo_kl_of(on_demos, states) < 0.5 * before
    assert demo_kl_of(on_demos, states) < 0.5 * demo_kl_of(on_buffer, states)


def test_demo_kl_weight_adds_the_demo_states_kl_to_the_actor_loss():
    prior = tiny_prior()
    states = demo_states(prior)
    batch, demos = fixed_batch(), states.sample(16, np.random.default_rng(0))
    plain, off, on = agent_with(prior), agent_with(prior, demo_kl=0.0), agent_with(prior, demo_kl=2.0)
    kl = float(on._demo_kl(demos).mean().detach())
    torch.manual_seed(5)
    loss_plain = plain.update(batch)["actor_loss"]
    torch.manual_seed(5)
    loss_off = off.update(batch, demo_states=demos)["actor_loss"]
    torch.manual_seed(5)
    loss_on = on.update(batch, demo_states=demos)["actor_loss"]
    assert loss_off == pytest.approx(loss_plain)  # weight 0: the demo states change nothing
    assert loss_on == pytest.approx(loss_plain + 2.0 * kl, rel=1e-5)
    for name in ("actor",):
        for p, q in zip(plain.nets[name].parameters(), off.nets[name].parameters()):
            assert torch.equal(p, q)
    assert not all(torch.equal(p, q) for p, q in zip(plain.nets["actor"].parameters(), on.nets["actor"].parameters()))


def test_demo_states_sample_uniformly_with_their_extras():
    prior = tiny_prior()
    states = demo_states(prior, n=8)
    batch = states.sample(500, np.random.default_rng(1))
    assert batch["bev"].shape == (500, *SPACE["bev"][0]) and batch[PRIOR_MEAN].shape == (500, 2)
    # each sampled row carries its own state's prior mean
    rows = {tuple(np.round(m, 5)) for m in batch[PRIOR_MEAN].numpy()}
    assert len(rows) == 8
    with pytest.raises(ValueError, match="one row per state"):
        DemoStates({"actions": np.zeros((4, 2))}, (), {PRIOR_MEAN: np.zeros((3, 2))})


@pytest.mark.parametrize("setting,message", [
    ({"pretrain_states": "expert"}, "sac.pretrain_states: unknown value 'expert'"),
    ({"demo_kl": -1.0}, "sac.demo_kl: must be >= 0"),
    ({"demo_kl": 0.5, "use_prior": False}, "sac.demo_kl needs an expert prior"),
])
def test_bad_demo_settings_are_refused(setting, message):
    with pytest.raises(UserInputError, match=message):
        SACKLConfig(**setting)


@pytest.mark.slow
def test_a_run_with_demo_kl_trains_on_the_priors_demonstrations(tmp_path, monkeypatch):
    """The trainer hands every update a batch of the prior's own demonstration states with the
    prior's mean and std; pre-training on demos reads them too. (With sac.n_step the replay batches
    are n-step ones, each with its own discount.)"""
    monkeypatch.setattr(pipeline, "DATA_DIR", tmp_path / "data")
    args = argparse.Namespace(scenario="left_turn", algo="eprl", seed=0, steps=140, out=str(tmp_path / "run"),
                              resume=False, device="cpu", config=None, quiet=True,
                              set=TINY_RUN + ["env.max_steps=60", "sac.warmup_steps=100", "sac.demo_kl=1.0",
                                              "sac.pretrain_updates=3", "sac.pretrain_states=demos", "sac.n_step=4"])
    config, run_dir = config_from_args(args)
    seen, discounts = [], []
    real_update = SACKL.update

    def recording_update(self, batch, imitate_prior=False, demo_states=None):
        seen.append((imitate_prior, demo_states))
        discounts.append(batch.discounts)
        return real_update(self, batch, imitate_prior=imitate_prior, demo_states=demo_states)

    monkeypatch.setattr(SACKL, "update", recording_update)
    trainer = SACKLTrainer(config, run_dir, progress=False)
    trainer.run()
    assert [imitate for imitate, _ in seen[:3]] == [True] * 3 and len(seen) == 3 + 40
    assert all(d is not None and len(d[PRIOR_MEAN]) == config["sac"]["batch_size"] for _, d in seen)
    gamma = config["sac"]["gamma"]
    assert all(((d <= gamma + 1e-6) & (d >= gamma ** 4 - 1e-6)).all() for d in discounts)
    assert any((d < gamma - 1e-6).any() for d in discounts)  # some windows reach past their first step
    # the clean demonstrations first, then the pushed ones; each state with the prior's own mean
    clean = load_demos(pipeline.demos_path("left_turn"), episodes=config["prior"]["demo_episodes"])
    n = len(clean["actions"])
    states = trainer.demo_states
    assert len(states) > n
    mean, _ = trainer.agent.prior.distribution({k: clean[k] for k in trainer.agent.prior.obs_keys})
    assert np.allclose(states.arrays[PRIOR_MEAN][:n], mean.numpy(), atol=1e-6)
    assert np.array_equal(states.arrays["bev"][:n], clean["bev"])
