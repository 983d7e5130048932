"""Learning algorithms: frame-deduplicated replay buffer, Gaussian helpers, the expert prior
ensemble (paper eqs. 8-12) and SAC with KL to the prior (eqs. 13-19; plain SAC without one)."""

from dgmrl_sumo.agents.distributions import (
    gaussian_entropy,
    gaussian_log_prob,
    gaussian_nll,
    kl_diag_gaussians,
    mixture_moments,
)
from dgmrl_sumo.agents.prior import ExpertPrior, PriorConfig
from dgmrl_sumo.agents.sac_kl import SACKL, SACKLConfig
from dgmrl_sumo.buffers.replay import Batch, ReplayBuffer

__all__ = [
    "Batch",
    "ExpertPrior",
    "PriorConfig",
    "ReplayBuffer",
    "SACKL",
    "SACKLConfig",
    "gaussian_entropy",
    "gaussian_log_prob",
    "gaussian_nll",
    "kl_diag_gaussians",
    "mixture_moments",
]
