"""SACKL: critic learns on fixed data, KL pulls the policy to the prior, save/load round trip."""

import io
import shutil

import numpy as np
import pytest
import torch
from helpers.sac_kl import SPACE, TINY, B, fixed_batch, random_obs, tiny_enc, tiny_prior

from dgmrl_sumo.agents import SACKL, SACKLConfig
from dgmrl_sumo.agents.distributions import kl_diag_gaussians
from dgmrl_sumo.buffers.replay import ReplayBuffer
from dgmrl_sumo.perf.update import benchmark_updates


@pytest.mark.parametrize("enc,use_prior", [
    (dict(modalities="both", graph_encoder="stc_dgnn", fusion="attention"), True),
    (dict(modalities="image"), True),
    (dict(modalities="kinematic"), False),
])
def test_critic_loss_drops_on_fixed_data(enc, use_prior):
    torch.manual_seed(0)
    cfg = SACKLConfig(lr=1e-3, hidden=(32, 32), seed=1, auto_entropy=False)
    agent = SACKL(SPACE, 2, tiny_enc(**enc), cfg, prior=tiny_prior() if use_prior else None)
    batch = fixed_batch()
    losses = [agent.update(batch) for _ in range(100)]
    q = [x["q_loss"] for x in losses]
    assert np.all(np.isfinite(q))
    assert np.mean(q[-10:]) < 0.5 * np.mean(q[:10])
    assert ("kl" in losses[0]) == use_prior and ("log_pi" in losses[0]) == (not use_prior)
    assert agent.n_updates == 100 and losses[0]["alpha"] == pytest.approx(0.002)


def test_kl_pulls_policy_to_prior_and_uses_cached_stats():
    torch.manual_seed(0)
    prior = tiny_prior(seed=3)
    cfg = SACKLConfig(lr=3e-3, alpha=10.0, hidden=(32, 32), seed=2)
    agent = SACKL(SPACE, 2, tiny_enc(modalities="graph", graph_encoder="gcn"), cfg, prior=prior)
    batch = fixed_batch(1)
    batch.rewards.zero_()  # Q carries no signal: the KL term dominates the actor
    p_mean, p_std = prior.distribution(batch.obs)
    batch.extras = {"prior_mean": p_mean.clone(), "prior_std": p_std.clone()}

    def kl_now():
        with torch.no_grad():
            m, s = agent.actor(agent.encoder(batch.obs))
            return float(kl_diag_gaussians(m, s, p_mean, p_std).mean())

    before = kl_now()
    kls = [agent.update(batch)["kl"] for _ in range(150)]
    assert kls[0] == pytest.approx(before, rel=1e-4)
    assert kl_now() < 0.3 * before
    # the cached extras are used: a wildly wrong cache changes the reported KL
    batch.extras = {"prior_mean": p_mean + 5.0, "prior_std": p_std}
    assert agent.update(batch)["kl"] > 10 * kl_now()


def test_auto_alpha_follows_kl_budget_and_entropy_target():
    torch.manual_seed(0)
    batch = fixed_batch(2)
    enc = tiny_enc(modalities="graph", graph_encoder="gcn")
    hi = SACKL(SPACE, 2, enc, SACKLConfig(kl_budget=1e-4, alpha_lr=1e-2,
                                          hidden=(16,)), prior=tiny_prior())
    lo = SACKL(SPACE, 2, enc, SACKLConfig(kl_budget=1e4, alpha_lr=1e-2,
                                          hidden=(16,)), prior=tiny_prior())
    for _ in range(20):
        hi.update(batch)
        lo.update(batch)
    assert hi.alpha > 0.002 > lo.alpha  # KL above its budget raises alpha, below lowers it
    ent = SACKL(SPACE, 2, enc, SACKLConfig(auto_entropy=True, alpha=1.0, target_entropy=50.0,
                                           alpha_lr=1e-2, hidden=(16,)))
    for _ in range(20):
        ent.update(batch)
    assert ent.alpha > 1.0  # entropy below target: alpha grows


def test_actions_in_box_and_shapes():
    rng = np.random.default_rng(0)
    for prior in (tiny_prior(), None):
        agent = SACKL(SPACE, 2, tiny_enc(modalities="graph", graph_encoder="gcn"),
                      SACKLConfig(hidden=(16,), min_std=2.0), prior=prior)
        obs = random_obs(64, rng)
        a = agent.act(obs)
        assert a.shape == (64, 2) and a.dtype == np.float32
        assert a.min() >= -1 and a.max() <= 1 and np.abs(a).max() > 0.9  # wide std: clipped
        single = agent.act({k: v[0] for k, v in obs.items()}, deterministic=True)
        assert single.shape == (2,)
        np.testing.assert_allclose(single, agent.act(obs, deterministic=True)[0], atol=1e-6)
    with pytest.raises(Exception, match="squash"):
        SACKL(SPACE, 2, tiny_enc(modalities="graph"), SACKLConfig(squash=True),
              prior=tiny_prior())


def test_state_dict_round_trip_resumes_exactly():
    torch.manual_seed(0)
    enc = tiny_enc(modalities="both", graph_encoder="stc_dgnn", fusion="attention")
    cfg = SACKLConfig(lr=1e-3, hidden=(16, 16), kl_budget=1.0, seed=4)
    prior = tiny_prior()
    agent = SACKL(SPACE, 2, enc, cfg, prior=prior)
    batch = fixed_batch(3)
    for _ in range(5):
        agent.update(batch)
    buf = io.BytesIO()
    torch.save(agent.state_dict(), buf)
    buf.seek(0)
    sd = torch.load(buf, weights_only=True)

    other = SACKL(SPACE, 2, enc, SACKLConfig(lr=1e-3, hidden=(16, 16), kl_budget=1.0, seed=9),
                  prior=prior)
    obs = random_obs(8, np.random.default_rng(5))
    assert not np.allclose(other.act(obs, deterministic=True), agent.act(obs, deterministic=True))
    other.load_state_dict(sd)
    np.testing.assert_array_equal(other.act(obs, deterministic=True),
                                  agent.act(obs, deterministic=True))
    np.testing.assert_array_equal(other.act(obs), agent.act(obs))  # act() RNG restored too
    assert other.alpha == agent.alpha and other.n_updates == 5
    rebuilt = SACKL.from_state_dict(sd, prior=prior)
    assert rebuilt.cfg == agent.cfg and rebuilt.encoder_cfg == agent.encoder_cfg
    np.testing.assert_array_equal(rebuilt.act(obs, deterministic=True),
                                  agent.act(obs, deterministic=True))
    actor_only = SACKL.from_state_dict(sd)  # no prior: for evaluation
    np.testing.assert_array_equal(actor_only.act(obs, deterministic=True),
                                  agent.act(obs, deterministic=True))
    with pytest.raises(RuntimeError, match="acting only"):
        actor_only.update(batch)
    # one more update from the same torch RNG state: identical (optimiser state restored)
    torch.manual_seed(11)
    a = agent.update(batch)
    torch.manual_seed(11)
    b = other.update(batch)
    assert a == b
    for (n1, p1), (_, p2) in zip(agent.nets.named_parameters(), other.nets.named_parameters()):
        assert torch.equal(p1, p2), n1
    with pytest.raises(Exception, match="prior"):
        SACKL(SPACE, 2, enc, cfg).load_state_dict(sd)


def test_update_from_replay_buffer():
    rng = np.random.default_rng(0)
    agent = SACKL(SPACE, 2, tiny_enc(modalities="both"), SACKLConfig(hidden=(16,)),
                  prior=tiny_prior())
    buf = ReplayBuffer(100, SPACE, 2, n_envs=2, extras=agent.buffer_extras())
    obs = random_obs(2, rng)
    for _ in range(10):
        nxt = random_obs(2, rng)
        nxt = {k: np.concatenate([obs[k][:, 3 if k == "bev" else 1:],
                                  v[:, -3 if k == "bev" else -1:]], 1) for k, v in nxt.items()}
        buf.add(obs, agent.act(obs), np.zeros(2), nxt, np.zeros(2, bool), np.zeros(2, bool),
                obs_extras=agent.prior_stats(obs), next_extras=agent.prior_stats(nxt))
        obs = nxt
    batch = buf.sample(8, rng)
    p_mean, p_std = agent.prior.distribution(batch.obs)
    torch.testing.assert_close(batch.extras["prior_mean"], p_mean)
    torch.testing.assert_close(batch.extras["prior_std"], p_std)
    out = agent.update(batch)
    assert np.isfinite(list(out.values())).all()


@pytest.mark.parametrize("kl_in_value", [True, False])
def test_reported_losses_are_the_paper_equations(kl_in_value):
    """q/v/actor losses of one update equal eqs. 13, 18 and 19 written out by hand (without the KL
    in V's target for EPRL's tuned variant)."""
    torch.manual_seed(0)
    prior = tiny_prior()
    agent = SACKL(SPACE, 2, tiny_enc(modalities="graph", graph_encoder="gcn"),
                  SACKLConfig(hidden=(16,), alpha=0.5, min_std=0.3, kl_in_value=kl_in_value), prior=prior)
    batch = fixed_batch(4)
    with torch.no_grad():
        for p in agent.v_target.parameters():  # make V_target differ from V
            p.add_(0.1)
        feat = agent.encoder(batch.obs)
        v_next = agent.v_target(agent.encoder_target(batch.next_obs))
        y = batch.rewards + 0.99 * (1 - batch.dones) * v_next
        q_loss = ((agent.q1(feat, batch.actions) - y) ** 2).mean() + \
            ((agent.q2(feat, batch.actions) - y) ** 2).mean()
        torch.manual_seed(7)
        mean, std = agent.actor(feat)
        a = (mean + std * torch.randn_like(mean)).clamp(-1, 1)
        pm, ps = prior.distribution(batch.obs)
        kl = kl_diag_gaussians(mean, std, pm, ps)
        qmin = torch.min(agent.q1(feat, a), agent.q2(feat, a))
        v_loss = 0.5 * ((agent.v(feat) - (qmin - 0.5 * kl * kl_in_value)) ** 2).mean()
        actor_loss = (0.5 * kl - qmin).mean()
    torch.manual_seed(7)
    out = agent.update(batch)
    assert out["q_loss"] == pytest.approx(float(q_loss), rel=1e-5)
    assert out["v_loss"] == pytest.approx(float(v_loss), rel=1e-5)
    assert out["actor_loss"] == pytest.approx(float(actor_loss), rel=1e-5)
    assert out["kl"] == pytest.approx(float(kl.mean()), rel=1e-5)


def test_n_step_batch_bootstraps_with_its_own_discounts():
    """An n-step batch's target is r + discounts (1 - d) V_target(s'), not r + gamma (...)."""
    torch.manual_seed(0)
    agent = SACKL(SPACE, 2, tiny_enc(modalities="graph", graph_encoder="gcn"),
                  SACKLConfig(hidden=(16,), n_step=3), prior=tiny_prior())
    batch = fixed_batch(4, n=4)
    batch.discounts = torch.tensor([0.99 ** 3, 0.99, 0.0, 0.5])
    with torch.no_grad():
        for p in agent.v_target.parameters():
            p.add_(0.3)  # a V_target far from zero, so the discount shows in the loss
        feat = agent.encoder(batch.obs)
        v_next = agent.v_target(agent.encoder_target(batch.next_obs))
        y = batch.rewards + batch.discounts * (1 - batch.dones) * v_next
        q_loss = ((agent.q1(feat, batch.actions) - y) ** 2).mean() + ((agent.q2(feat, batch.actions) - y) ** 2).mean()
    assert agent.update(batch)["q_loss"] == pytest.approx(float(q_loss), rel=1e-5)


def test_target_is_polyak_average_and_benchmark_runs():
    torch.manual_seed(0)
    agent = SACKL(SPACE, 2, tiny_enc(modalities="graph", graph_encoder="gcn"),
                  SACKLConfig(hidden=(16,), tau=0.25, lr=1e-2))
    old_t = [p.clone() for p in agent.v_target.parameters()]
    agent.update(fixed_batch(5))
    for p_new, p_t, p_old in zip(agent.v.parameters(), agent.v_target.parameters(), old_t):
        torch.testing.assert_close(p_t, 0.75 * p_old + 0.25 * p_new)
    assert not any(p.requires_grad for p in agent.encoder_target.parameters())

    tiny = {k: list(v) if isinstance(v, tuple) else v for k, v in TINY.items()}
    r = benchmark_updates("eprl", {"encoder": tiny, "sac": {"hidden": [8]}, "prior": {"hidden": [8], "encoder": tiny}},
                          SPACE, batch_size=4, n_updates=2, prior_members=2, repeats=1)
    assert r["updates_per_s"] > 0 and r["prior_cached"] and r["prior_members"] == 2


def test_squashed_log_prob_matches_torch():
    agent = SACKL(SPACE, 2, tiny_enc(modalities="kinematic"), SACKLConfig(hidden=(8,)))
    assert agent.squash
    g = torch.Generator().manual_seed(0)
    mean, std = torch.randn(6, 2, generator=g), torch.rand(6, 2, generator=g) + 0.2
    eps = torch.randn(6, 2, generator=g)
    a, logp = agent._sample(mean, std, eps)
    dist = torch.distributions.TransformedDistribution(
        torch.distributions.Normal(mean, std), [torch.distributions.TanhTransform()])
    torch.testing.assert_close(a, torch.tanh(mean + std * eps))
    torch.testing.assert_close(logp, dist.log_prob(a.clamp(-0.999999, 0.999999)).sum(-1),
                               rtol=1e-4, atol=1e-3)


@pytest.mark.slow  # compiles for seconds
@pytest.mark.skipif(shutil.which("g++") is None and shutil.which("c++") is None,
                    reason="torch.compile on the CPU needs a C++ compiler")
def test_compiled_graph_encoder_learns_the_same_as_eager():
    """`compile: true` is a speed option only: the same updates and actions within float tolerance.
    (One graph layer and one batch size: each more costs the suite a minute of C++ compiling.)"""
    enc = tiny_enc(modalities="both", graph_encoder="stc_dgnn", fusion="attention", graph_layers=1)
    cfg = SACKLConfig(lr=1e-3, hidden=(32, 32), seed=1)
    eager = SACKL(SPACE, 2, enc, cfg, prior=tiny_prior())
    compiled = SACKL(SPACE, 2, enc, cfg, prior=tiny_prior()).compile()
    for seed in range(3):
        batch = fixed_batch(seed)
        torch.manual_seed(seed)  # the same policy sample for both
        a = eager.update(batch)
        torch.manual_seed(seed)
        b = compiled.update(batch)
        assert a == pytest.approx(b, rel=1e-4, abs=1e-5)
        # the gradients of this update (Adam's steps would magnify float noise in near-zero ones)
        for (name, p), (_, q) in zip(eager.nets.named_parameters(), compiled.nets.named_parameters()):
            if p.grad is not None:
                torch.testing.assert_close(q.grad, p.grad, rtol=1e-3, atol=1e-6, msg=lambda m, name=name: f"{name}: {m}")
    obs = random_obs(B, np.random.default_rng(9))  # the updates' batch size: no other graph to compile
    np.testing.assert_allclose(compiled.act(obs, deterministic=True), eager.act(obs, deterministic=True), atol=1e-5)
