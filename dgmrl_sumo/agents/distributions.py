"""Diagonal-Gaussian helpers: log-prob, closed-form KL, entropy, mixture moments (eqs. 11-12).

All functions take tensors whose last axis is the action axis and sum over it.
"""

from __future__ import annotations

import math

import torch

_LOG_2PI = math.log(2.0 * math.pi)


def gaussian_log_prob(x: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """log N(x; mean, diag(std^2)), summed over the last axis."""
    z = (x - mean) / std
    return (-0.5 * z.pow(2) - torch.log(std) - 0.5 * _LOG_2PI).sum(-1)


def gaussian_nll(x: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """Negative log-likelihood (eq. 10 with its constant d = log(2 pi)/2), per sample."""
    return -gaussian_log_prob(x, mean, std)


def gaussian_entropy(std: torch.Tensor) -> torch.Tensor:
    """Entropy of a diagonal Gaussian, summed over the last axis."""
    return (torch.log(std) + 0.5 * (1.0 + _LOG_2PI)).sum(-1)


def kl_diag_gaussians(mean_p: torch.Tensor, std_p: torch.Tensor,
                      mean_q: torch.Tensor, std_q: torch.Tensor) -> torch.Tensor:
    """KL(p || q) between diagonal Gaussians, summed over the last axis (eq. 16)."""
    var_ratio = (std_p / std_q).pow(2)
    diff = ((mean_p - mean_q) / std_q).pow(2)
    return 0.5 * (var_ratio + diff - 1.0 - torch.log(var_ratio)).sum(-1)


def mixture_moments(means: torch.Tensor, stds: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Moment-matched Gaussian of an equal-weight mixture of K diagonal Gaussians.

    ``means``/``stds``: (K, ..., A). Returns (mean, std) of shape (..., A) with
    mean = 1/K sum mu_i (eq. 11) and var = 1/K sum sigma_i^2 + 1/K sum mu_i^2 - mean^2 (eq. 12),
    the last bracket computed as the (never negative) spread 1/K sum (mu_i - mean)^2.
    """
    mean = means.mean(0)
    var = stds.pow(2).mean(0) + (means - mean).pow(2).mean(0)
    return mean, var.sqrt()
