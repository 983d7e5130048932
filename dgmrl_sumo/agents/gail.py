"""GAIL (the paper's baseline [34]): a discriminator on (observation, action) whose output is PPO's reward.

D(s, a) = sigmoid(logit(s, a)) is the probability that (s, a) comes from the expert. It is trained
by binary cross-entropy, expert pairs (the recorded demonstrations) labelled 1 and the policy's
pairs from the latest rollout labelled 0, each minibatch holding as many expert pairs (drawn at
random) as policy pairs.

Reward (`gail.reward`):
  - "neg_log_one_minus_d" (default): r = -log(1 - D(s, a)) = softplus(logit) >= 0. Always positive,
    so it does not reward ending an episode early by crashing (the collision ends the episode);
  - "log_d": r = log D(s, a) = -softplus(-logit) <= 0, the other common form (it pays to end early).

The discriminator sees the action as the env executes it: (clip(a0, -1, 1), lane in {-1, 0, 1})
with the env's +-1/3 threshold, so two actions that drive the car the same way look the same (the
expert's recorded lane value is exactly -1, 0 or 1; a raw continuous a1 would give it away).
Its scene encoder is its own copy of the `encoder:` block's (the paper's GAIL: the BEV CNN).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from dgmrl_sumo.agents.common import graph_dims, make_adam, obs_spec
from dgmrl_sumo.core.config_section import ConfigSection
from dgmrl_sumo.core.device import resolve_device
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.models import EncoderConfig, build_encoder
from dgmrl_sumo.models.heads import mlp

FORMAT = "dgmrl_sumo.gail/1"
REWARDS = ("neg_log_one_minus_d", "log_d")
LANE_THRESHOLD = 1.0 / 3.0
REWARD_CHUNK = 256


@dataclass
class GAILConfig(ConfigSection):
    """The `gail:` block of a config (experiments/defaults.yaml documents each key)."""

    SECTION = "gail"

    enabled: bool = False
    disc_lr: float = 3e-4
    disc_epochs: int = 2
    minibatch_size: int = 64
    hidden: tuple[int, ...] = (256, 256)
    demo_episodes: int = 40
    reward: str = "neg_log_one_minus_d"
    env_reward_coef: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        self.hidden = tuple(int(h) for h in self.hidden)
        if self.reward not in REWARDS:
            raise UserInputError(f"gail.reward: unknown value {self.reward!r} (choose from {', '.join(REWARDS)})")
        for name in ("disc_epochs", "minibatch_size", "demo_episodes"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise UserInputError(f"gail.{name}: must be an integer >= 1, got {value!r}")
        if self.disc_lr <= 0:
            raise UserInputError("gail.disc_lr: must be > 0")


def executed_controls(actions: np.ndarray | torch.Tensor) -> torch.Tensor:
    """(clip(a0), lane change in {-1, 0, 1}) of actions (..., 2): what the env does with them."""
    a = torch.as_tensor(actions, dtype=torch.float32)
    speed = a[..., :1].clamp(-1.0, 1.0)
    lane = (a[..., 1:] > LANE_THRESHOLD).float() - (a[..., 1:] < -LANE_THRESHOLD).float()
    return torch.cat([speed, lane], dim=-1)


class DiscriminatorNet(nn.Module):
    """logit(s, a): scene encoder -> concat(features, executed controls) -> MLP -> (B,)."""

    def __init__(self, encoder_cfg: EncoderConfig, spec, act_dim: int, hidden: tuple[int, ...]) -> None:
        super().__init__()
        f_dim, n_nodes = graph_dims(spec)
        self.encoder = build_encoder(encoder_cfg, f_dim, n_nodes)
        self.head = mlp(self.encoder.out_dim + act_dim, 1, hidden)

    def forward(self, obs: Mapping[str, torch.Tensor], controls: torch.Tensor) -> torch.Tensor:
        return self.head(torch.cat([self.encoder(obs), controls], dim=-1)).squeeze(-1)


class GAILDiscriminator:
    """The discriminator, its optimiser and the expert pairs it is trained against.

    Args:
        obs_space: gymnasium Dict space (or ``{key: (shape, dtype)}``) of one observation.
        act_dim: action size (envs.spec.ACTION_DIM).
        encoder_cfg: its scene encoder.
        cfg: :class:`GAILConfig`.
        expert: ``{obs key: (N, ...), "actions": (N, act_dim)}`` (e.g. from load_demos), or None
            for a discriminator that only computes rewards (update then raises).
        device: "cpu", "cuda" or "auto".
    """

    def __init__(self, obs_space: Any, act_dim: int, encoder_cfg: EncoderConfig, cfg: GAILConfig | None = None,
                 expert: Mapping[str, np.ndarray] | None = None, device: str | torch.device = "cpu") -> None:
        self.spec = obs_spec(obs_space)
        self.act_dim = int(act_dim)
        self.encoder_cfg = encoder_cfg
        self.cfg = cfg or GAILConfig()
        self.device = resolve_device(device)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.cfg.seed + 23)
            self.net = DiscriminatorNet(encoder_cfg, self.spec, self.act_dim, self.cfg.hidden).to(self.device)
        self.obs_keys = tuple(self.net.encoder.obs_keys)
        self.opt = make_adam(self.net.parameters(), self.cfg.disc_lr)
        self.expert = None
        if expert is not None:
            self.set_expert(expert)

    def set_expert(self, expert: Mapping[str, np.ndarray]) -> None:
        """The expert pairs (only the observation keys the encoder reads are kept)."""
        missing = [k for k in (*self.obs_keys, "actions") if k not in expert]
        if missing:
            raise UserInputError(f"gail: the expert data lacks {', '.join(missing)}")
        for k in self.obs_keys:
            want = tuple(self.spec[k][0])
            if tuple(expert[k].shape[1:]) != want:
                raise UserInputError(f"gail: expert {k} has shape {tuple(expert[k].shape[1:])}, the env gives {want} "
                                     "(demonstrations recorded with other env settings?)")
        n = len(expert["actions"])
        if n < 1:
            raise UserInputError("gail: no expert pairs")
        self.expert = {k: np.asarray(expert[k]) for k in self.obs_keys}
        self.expert_controls = executed_controls(expert["actions"]).to(self.device)
        self.n_expert = n

    def _obs(self, obs: Mapping[str, np.ndarray], idx=None) -> dict[str, torch.Tensor]:
        out = {}
        for k in self.obs_keys:
            v = obs[k] if idx is None else obs[k][idx]
            out[k] = torch.from_numpy(np.ascontiguousarray(v, dtype=self.spec[k][1])).to(self.device)
        return out

    def logits(self, obs: Mapping[str, np.ndarray], actions: np.ndarray) -> torch.Tensor:
        """Discriminator logits of a batch of numpy (observation, action) pairs (no gradient)."""
        with torch.no_grad():
            return self.net(self._obs(obs), executed_controls(actions).to(self.device))

    def reward(self, obs: Mapping[str, np.ndarray], actions: np.ndarray) -> np.ndarray:
        """The GAIL reward of each pair, (N,) float32 (form: cfg.reward, see the module doc)."""
        n = len(actions)
        out = np.zeros(n, np.float32)
        for s in range(0, n, REWARD_CHUNK):
            sl = slice(s, s + REWARD_CHUNK)
            logit = self.logits({k: obs[k][sl] for k in self.obs_keys}, actions[sl])
            r = F.softplus(logit) if self.cfg.reward == "neg_log_one_minus_d" else -F.softplus(-logit)
            out[sl] = r.cpu().numpy()
        return out

    def prob_expert(self, obs: Mapping[str, np.ndarray], actions: np.ndarray) -> np.ndarray:
        """D(s, a) of a batch of pairs."""
        return torch.sigmoid(self.logits(obs, actions)).cpu().numpy()

    def update(self, obs: Mapping[str, np.ndarray], actions: np.ndarray, rng: np.random.Generator) -> dict[str, float]:
        """cfg.disc_epochs passes over the policy pairs (obs (N, ...), executed actions (N, 2)),
        each minibatch against as many random expert pairs. Mean loss and accuracies."""
        if self.expert is None:
            raise RuntimeError("GAILDiscriminator.update needs expert data (set_expert)")
        cfg = self.cfg
        n = len(actions)
        pol_controls = executed_controls(actions).to(self.device)
        sums = np.zeros(4)
        count = 0
        for _ in range(cfg.disc_epochs):
            perm = rng.permutation(n)
            for start in range(0, n, cfg.minibatch_size):
                idx = perm[start:start + cfg.minibatch_size]
                e_idx = rng.integers(0, self.n_expert, len(idx))
                pol, exp = self._obs(obs, idx), self._obs(self.expert, e_idx)
                both = {k: torch.cat([exp[k], pol[k]]) for k in self.obs_keys}
                controls = torch.cat([self.expert_controls[torch.from_numpy(e_idx).to(self.device)],
                                      pol_controls[torch.from_numpy(idx).to(self.device)]])
                labels = torch.cat([torch.ones(len(idx)), torch.zeros(len(idx))]).to(self.device)
                logit = self.net(both, controls)
                loss = F.binary_cross_entropy_with_logits(logit, labels)
                self.opt.zero_grad(set_to_none=True)
                loss.backward()
                self.opt.step()
                with torch.no_grad():
                    pred = (logit > 0).float()
                    m = len(idx)
                    stats = torch.stack([loss.detach(), pred[:m].mean(), 1.0 - pred[m:].mean(),
                                         torch.sigmoid(logit[m:]).mean()]).cpu().numpy()
                sums += stats
                count += 1
        mean = sums / max(count, 1)
        return {"disc_loss": float(mean[0]), "disc_expert_acc": float(mean[1]), "disc_policy_acc": float(mean[2]),
                "disc_policy_d": float(mean[3])}

    def state_dict(self) -> dict[str, Any]:
        """Network, optimiser and config (not the expert data: the run folder keeps the demos)."""
        return {"format": FORMAT, "config": self.cfg.to_dict(), "net": self.net.state_dict(),
                "opt": self.opt.state_dict()}

    def load_state_dict(self, sd: Mapping[str, Any]) -> None:
        if not isinstance(sd, Mapping) or sd.get("format") != FORMAT:
            raise UserInputError(f"checkpoint: not a GAIL discriminator state (format {FORMAT})")
        self.net.load_state_dict(sd["net"])
        self.opt.load_state_dict(sd["opt"])
