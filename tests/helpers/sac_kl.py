"""A tiny SAC-KL set-up: observation space, encoder, prior and a fixed batch of random data."""
import numpy as np
import torch
from conftest import obs_space
from conftest import random_obs as shared_random_obs

from dgmrl_sumo.agents import ExpertPrior, PriorConfig
from dgmrl_sumo.buffers.replay import Batch
from dgmrl_sumo.models import EncoderConfig

N, F, HW, B = 5, 4, 24, 32
SPACE = obs_space(N, F, HW)
TINY = dict(cnn_channels=(4, 8), image_dim=16, graph_hidden=8, attention_heads=2, lstm_hidden=8)


def tiny_enc(**kw):
    return EncoderConfig(**{**TINY, **kw})


def random_obs(n, rng):
    return shared_random_obs(SPACE, n, rng)


def fixed_batch(seed=0, n=B):
    rng = np.random.default_rng(seed)
    t = lambda d: {k: torch.from_numpy(v) for k, v in d.items()}  # noqa: E731
    return Batch(obs=t(random_obs(n, rng)),
                 actions=torch.from_numpy(rng.uniform(-1, 1, (n, 2)).astype(np.float32)),
                 rewards=torch.from_numpy(rng.normal(size=n).astype(np.float32)),
                 next_obs=t(random_obs(n, rng)),
                 dones=torch.from_numpy((rng.random(n) < 0.2).astype(np.float32)))


def tiny_prior(seed=0, k=2):
    return ExpertPrior(SPACE, 2, tiny_enc(modalities="graph", graph_encoder="gcn"),
                       PriorConfig(members=k, hidden=(16,), seed=seed))
