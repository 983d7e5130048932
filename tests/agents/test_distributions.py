"""Closed-form Gaussian KL, log-prob and mixture moments against sampling."""

import math

import torch

from dgmrl_sumo.agents.distributions import (
    gaussian_entropy,
    gaussian_log_prob,
    kl_diag_gaussians,
    mixture_moments,
)


def test_log_prob_matches_torch_normal():
    g = torch.Generator().manual_seed(0)
    mean, std = torch.randn(5, 2, generator=g), torch.rand(5, 2, generator=g) + 0.1
    x = torch.randn(5, 2, generator=g)
    ref = torch.distributions.Normal(mean, std).log_prob(x).sum(-1)
    torch.testing.assert_close(gaussian_log_prob(x, mean, std), ref)
    torch.testing.assert_close(gaussian_entropy(std),
                               torch.distributions.Normal(mean, std).entropy().sum(-1))


def test_kl_matches_monte_carlo():
    g = torch.Generator().manual_seed(1)
    mp, sp = torch.tensor([[0.3, -0.5], [0.0, 0.9]]), torch.tensor([[0.2, 0.7], [1.0, 0.3]])
    mq, sq = torch.tensor([[-0.1, 0.2], [0.5, 0.8]]), torch.tensor([[0.5, 0.4], [0.6, 0.5]])
    kl = kl_diag_gaussians(mp, sp, mq, sq)
    x = mp + sp * torch.randn((400_000, 2, 2), generator=g)
    mc = (gaussian_log_prob(x, mp, sp) - gaussian_log_prob(x, mq, sq)).mean(0)
    assert kl.shape == (2,)
    torch.testing.assert_close(kl, mc, atol=0.02, rtol=0.01)
    assert torch.all(kl > 0)
    torch.testing.assert_close(kl_diag_gaussians(mp, sp, mp, sp), torch.zeros(2))
    # an asymmetric pair: KL(p||q) != KL(q||p), so the argument order is tested
    assert not torch.allclose(kl, kl_diag_gaussians(mq, sq, mp, sp), atol=1e-3)


def test_mixture_moments_formula_and_sampling():
    g = torch.Generator().manual_seed(2)
    K, B, A = 5, 3, 2
    means = torch.randn(K, B, A, generator=g)
    stds = torch.rand(K, B, A, generator=g) * 0.5 + 0.05
    mean, std = mixture_moments(means, stds)
    # eqs. 11-12 written literally
    mu = means.sum(0) / K
    var = (stds**2).sum(0) / K + ((means**2).sum(0) / K - mu**2)
    torch.testing.assert_close(mean, mu)
    torch.testing.assert_close(std, var.sqrt(), rtol=1e-5, atol=1e-6)
    # sample the mixture: pick a member uniformly, then its Gaussian
    n = 300_000
    k = torch.randint(0, K, (n,), generator=g)
    x = means[k] + stds[k] * torch.randn(n, B, A, generator=g)
    torch.testing.assert_close(mean, x.mean(0), atol=0.01, rtol=0)
    torch.testing.assert_close(std, x.std(0), atol=0.01, rtol=0)
    # one member (or identical members): the member itself
    m1, s1 = mixture_moments(means[:1], stds[:1])
    torch.testing.assert_close(m1, means[0])
    torch.testing.assert_close(s1, stds[0])
    _, same_s = mixture_moments(means[:1].expand(K, B, A), stds[:1].expand(K, B, A))
    torch.testing.assert_close(same_s, stds[0])
    assert math.isfinite(float(std.sum()))
