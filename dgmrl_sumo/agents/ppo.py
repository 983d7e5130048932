"""PPO (the paper's baseline [35]): clipped surrogate, GAE(lambda), entropy bonus, CNN on the BEV.

One scene encoder (the `encoder:` block; experiments/ppo.yaml uses the image CNN) is shared by the
actor and the critic, as in the Atari PPO of the original paper. The policy is a diagonal Gaussian
with a state-independent log-std (a parameter, initialised at `init_log_std`) and a linear mean;
samples are NOT squashed: the raw sample is what the log-prob and the ratio use, the env executes
it clipped to [-1, 1]. Deterministic actions are the clipped mean.

Per update, on a rollout of T steps x n envs (advantages from `dgmrl_sumo.buffers.ppo_rollout.compute_gae`):

    ratio   = exp(log pi(a|s) - log pi_old(a|s))
    policy  = mean(max(-A ratio, -A clip(ratio, 1 - clip, 1 + clip)))   (A normalised per minibatch)
    value   = 1/2 mean((V(s) - R)^2),  R = A + V_old
    loss    = policy + value_coef value - entropy_coef entropy

`epochs` passes over the rollout in shuffled minibatches, gradient norm clipped at max_grad_norm.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from dgmrl_sumo.agents.common import (
    graph_dims,
    load_modules,
    make_adam,
    obs_spec,
    obs_to_tensors,
    only_modules,
    spec_to_plain,
)
from dgmrl_sumo.agents.distributions import gaussian_entropy, gaussian_log_prob
from dgmrl_sumo.core.config_section import ConfigSection
from dgmrl_sumo.core.device import resolve_device
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.models import EncoderConfig, build_encoder
from dgmrl_sumo.models.heads import mlp

FORMAT = "dgmrl_sumo.ppo/1"
ACTING_NETS = ("encoder", "actor", "log_std")  # what act() reads (PPOAgent.nets names): not the critic


@dataclass
class PPOConfig(ConfigSection):
    """The `ppo:` block of a config (experiments/defaults.yaml documents each key)."""

    SECTION = "ppo"

    lr: float = 3e-4
    rollout_steps: int = 1024
    epochs: int = 4
    minibatch_size: int = 64
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip: float = 0.2
    entropy_coef: float = 0.01
    value_coef: float = 0.5
    max_grad_norm: float = 0.5
    hidden: tuple[int, ...] = (256, 256)
    init_log_std: float = -0.5
    seed: int = 0

    def __post_init__(self) -> None:
        self.hidden = tuple(int(h) for h in self.hidden)
        for name in ("rollout_steps", "epochs", "minibatch_size"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise UserInputError(f"ppo.{name}: must be an integer >= 1, got {value!r}")
        if not 0 <= self.gamma <= 1 or not 0 <= self.gae_lambda <= 1:
            raise UserInputError("ppo: gamma and gae_lambda must be in [0, 1]")
        if self.clip <= 0 or self.lr <= 0:
            raise UserInputError("ppo: clip and lr must be > 0")
        if not self.hidden:
            raise UserInputError("ppo.hidden: needs at least one layer")


class PPOAgent:
    """Actor-critic with a shared scene encoder, trained by PPO.

    Args:
        obs_space: gymnasium Dict space (or ``{key: (shape, dtype)}``) of one observation.
        act_dim: action size (envs.spec.ACTION_DIM).
        encoder_cfg: the scene encoder (the paper's PPO: modalities image, the BEV CNN).
        cfg: :class:`PPOConfig`.
        device: "cpu", "cuda" or "auto".
    """

    def __init__(self, obs_space: Any, act_dim: int, encoder_cfg: EncoderConfig | None = None,
                 cfg: PPOConfig | None = None, device: str | torch.device = "cpu") -> None:
        self.spec = obs_spec(obs_space)
        self.act_dim = int(act_dim)
        self.encoder_cfg = encoder_cfg or EncoderConfig(modalities="image")
        self.cfg = cfg or PPOConfig()
        self.device = resolve_device(device)
        f_dim, n_nodes = graph_dims(self.spec)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.cfg.seed)
            encoder = build_encoder(self.encoder_cfg, f_dim, n_nodes)
            d = encoder.out_dim
            self.nets = nn.ModuleDict({
                "encoder": encoder,
                "actor": mlp(d, self.act_dim, self.cfg.hidden, nn.Tanh),
                "critic": mlp(d, 1, self.cfg.hidden, nn.Tanh),
            })
            # small initial policy output: the first actions are ~N(0, std), not saturated
            with torch.no_grad():
                self.nets["actor"][-1].weight.mul_(0.01)
                self.nets["actor"][-1].bias.zero_()
        self.log_std = nn.Parameter(torch.full((self.act_dim,), float(self.cfg.init_log_std)))
        self.nets["log_std"] = nn.ParameterList([self.log_std])
        self.nets.to(self.device)
        self.log_std = self.nets["log_std"][0]
        self.params = list(self.nets.parameters())
        self.opt = make_adam(self.params, self.cfg.lr)
        self.obs_keys = tuple(encoder.obs_keys)
        self.generator = torch.Generator().manual_seed(self.cfg.seed + 11)  # action sampling
        self.n_updates = 0
        self.acting_only = False  # loaded from an acting_state: update() is refused

    # ------------------------------------------------------------------ networks
    def _forward(self, obs_t: Mapping[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        feat = self.nets["encoder"](obs_t)
        mean = self.nets["actor"](feat)
        std = self.log_std.exp().expand_as(mean)
        return mean, std, self.nets["critic"](feat).squeeze(-1)

    def _tensors(self, obs: Mapping[str, Any]):
        return obs_to_tensors(obs, self.obs_keys, self.spec, self.device)

    @torch.no_grad()
    def act(self, obs: Mapping[str, Any], deterministic: bool = False) -> np.ndarray:
        """Executed actions in [-1, 1]: batched (n, ...) -> (n, act_dim), one observation ->
        (act_dim,). Deterministic: the clipped mean; otherwise a clipped sample."""
        t, unbatched = self._tensors(obs)
        mean, std, _ = self._forward(t)
        a = mean if deterministic else mean + std * self._noise(mean.shape)
        a = a.clamp(-1.0, 1.0).cpu().numpy().astype(np.float32)
        return a[0] if unbatched else a

    def _noise(self, shape) -> torch.Tensor:
        return torch.randn(shape, generator=self.generator).to(self.device)

    @torch.no_grad()
    def sample(self, obs: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For a batch of observations: (raw sampled actions, their log-probs, values V(s))."""
        t, _ = self._tensors(obs)
        mean, std, value = self._forward(t)
        raw = mean + std * self._noise(mean.shape)
        logp = gaussian_log_prob(raw, mean, std)
        return (raw.cpu().numpy().astype(np.float32), logp.cpu().numpy().astype(np.float32),
                value.cpu().numpy().astype(np.float32))

    @torch.no_grad()
    def value(self, obs: Mapping[str, Any]) -> np.ndarray:
        """V(s) of a batch of observations."""
        t, _ = self._tensors(obs)
        return self._forward(t)[2].cpu().numpy().astype(np.float32)

    # ------------------------------------------------------------------ learning
    def update(self, obs: Mapping[str, np.ndarray], raw_actions: np.ndarray, old_log_probs: np.ndarray,
               advantages: np.ndarray, returns: np.ndarray, rng: np.random.Generator) -> dict[str, float]:
        """PPO epochs over flat arrays (N, ...); minibatch order from ``rng``. Mean losses."""
        if self.acting_only:
            raise RuntimeError("this agent was loaded from an export for acting: no critic, no optimiser")
        cfg, dev = self.cfg, self.device
        obs_t = {k: torch.from_numpy(np.ascontiguousarray(obs[k])).to(dev) for k in self.obs_keys}
        act_t, old_t, adv_t, ret_t = (torch.from_numpy(np.asarray(x, np.float32)).to(dev)
                                      for x in (raw_actions, old_log_probs, advantages, returns))
        n = len(adv_t)
        sums: dict[str, float] = {}
        count = 0
        for _ in range(cfg.epochs):
            perm = torch.from_numpy(rng.permutation(n)).to(dev)
            for start in range(0, n, cfg.minibatch_size):
                idx = perm[start:start + cfg.minibatch_size]
                mean, std, value = self._forward({k: v[idx] for k, v in obs_t.items()})
                logp = gaussian_log_prob(act_t[idx], mean, std)
                log_ratio = logp - old_t[idx]
                ratio = log_ratio.exp()
                adv = adv_t[idx]
                if len(idx) > 1:
                    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                policy_loss = torch.max(-adv * ratio, -adv * ratio.clamp(1 - cfg.clip, 1 + cfg.clip)).mean()
                value_loss = 0.5 * (value - ret_t[idx]).pow(2).mean()
                entropy = gaussian_entropy(std).mean()
                loss = policy_loss + cfg.value_coef * value_loss - cfg.entropy_coef * entropy
                self.opt.zero_grad(set_to_none=True)
                loss.backward()
                if cfg.max_grad_norm:
                    nn.utils.clip_grad_norm_(self.params, cfg.max_grad_norm)
                self.opt.step()
                with torch.no_grad():
                    stats = torch.stack([policy_loss, value_loss, entropy, ((ratio - 1) - log_ratio).mean(),
                                         ((ratio - 1).abs() > cfg.clip).float().mean()]).tolist()
                for k, v in zip(("policy_loss", "value_loss", "entropy", "approx_kl", "clip_frac"), stats):
                    sums[k] = sums.get(k, 0.0) + v
                count += 1
        self.n_updates += 1
        out = {k: v / max(count, 1) for k, v in sums.items()}
        out["std"] = float(self.log_std.detach().exp().mean())
        return out

    # ------------------------------------------------------------------ save / load
    def state_dict(self) -> dict[str, Any]:
        """Networks, optimiser, sampling RNG, update count, configs and the observation spec."""
        return {
            "format": FORMAT,
            "config": self.cfg.to_dict(),
            "encoder": self.encoder_cfg.to_dict(),
            "obs_spec": spec_to_plain(self.spec),
            "act_dim": self.act_dim,
            "nets": self.nets.state_dict(),
            "opt": self.opt.state_dict(),
            "generator": self.generator.get_state(),
            "n_updates": self.n_updates,
        }

    @staticmethod
    def acting_state(sd: Mapping[str, Any]) -> dict[str, Any]:
        """The part of a :meth:`state_dict` that act() reads: encoder, actor and log-std, configs and
        sampling RNG (no critic, no optimiser); from_state_dict loads it for acting only."""
        kept = {k: sd[k] for k in ("format", "config", "encoder", "obs_spec", "act_dim", "generator", "n_updates") if k in sd}
        return {**kept, "acting_only": True, "nets": only_modules(sd["nets"], ACTING_NETS)}

    def load_state_dict(self, sd: Mapping[str, Any]) -> None:
        """Restore everything :meth:`state_dict` wrote, or an :meth:`acting_state` (then acting only)."""
        self.acting_only = bool(sd.get("acting_only"))
        if self.acting_only:
            load_modules(self.nets, sd["nets"], ACTING_NETS)
        else:
            self.nets.load_state_dict(sd["nets"])
            self.opt.load_state_dict(sd["opt"])
        self.generator.set_state(sd["generator"].cpu())
        self.n_updates = int(sd["n_updates"])

    @classmethod
    def from_state_dict(cls, sd: Mapping[str, Any], device: str | torch.device = "cpu") -> PPOAgent:
        """Rebuild from :meth:`state_dict` alone (configs and spaces are inside)."""
        if not isinstance(sd, Mapping) or sd.get("format") != FORMAT:
            raise UserInputError(f"checkpoint: not a PPO agent state (format {FORMAT})")
        agent = cls(sd["obs_spec"], int(sd["act_dim"]), EncoderConfig.from_dict(sd["encoder"]),
                    PPOConfig(**sd["config"]), device)
        agent.load_state_dict(sd)
        return agent

    def train(self, mode: bool = True) -> PPOAgent:
        self.nets.train(mode)
        return self

    def eval(self) -> PPOAgent:
        return self.train(False)
