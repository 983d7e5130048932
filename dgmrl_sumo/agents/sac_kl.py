"""SAC with a V network, regularised towards an expert prior by KL (paper eqs. 13-19).

DGMRL and EPRL are this agent with different encoders (both/stc_dgnn/attention vs image).
Without a prior it is plain SAC (entropy form), used by the sac_lstm baseline.

Losses for a batch (s, a, r, s', d) with d = terminated (truncated steps bootstrap):

    Q_i:   (Q_i(s, a) - (r + gamma (1 - d) V_target(s')))^2                       (eq. 13)
    V:     1/2 (V(s) - [min_i Q_i(s, a~pi) - alpha P(s)])^2                       (eq. 14/18)
           (with a prior and kl_in_value=False, EPRL's tuned variant: without - alpha P(s))
    actor: alpha P(s) - min_i Q_i(s, a~pi)  (reparameterised a)                   (eq. 15/19)

with P(s) = KL(pi(.|s) || prior(.|s)) in closed form between diagonal Gaussians (prior mode) or
P(s) = log pi(a|s) (entropy mode). alpha is fixed (EPRL: 0.002) or tuned: to a KL budget
(``kl_budget``) in prior mode, to ``target_entropy`` in entropy mode (``auto_entropy``).

Actions. Prior mode: the policy is an unsquashed Gaussian whose mean is tanh-bounded (so the KL to
the Gaussian prior stays exact); sampled actions are clipped to [-1, 1] before they reach the env,
the buffer, and Q (Q is learned on the actions the env executed). Entropy mode: tanh-squashed
Gaussian (standard SAC, log-prob with the tanh correction); ``squash`` can override.

Shared encoder (speed; the method's losses are unchanged): one critic encoder is trained by the Q
and V losses and feeds Q1, Q2 and V; its polyak copy (with V's copy) is V_target. The actor reads
the critic features detached (as in SAC-AE / DrQ), so one update runs the encoder forward+backward
once on s and the target encoder forward once on s'. ``actor_encoder="separate"`` gives the actor
its own encoder (trained by the actor loss) instead. ``actor_encoder="shared"`` keeps one encoder
but lets the actor's KL term train it too (the -Q term stays detached, so the encoder is never
pushed to raise Q): the features then also carry what the prior's actions depend on, which the
sparse-reward critic losses alone may not teach, at the cost of one more actor-head forward. The
prior's mean/std can be cached per frame in the replay buffer (``buffer_extras()``,
``prior_stats()``): the prior is frozen, so cached values are exact and save the K member forwards
per update.

Starting from the prior (the recipe screening's tools, all off by default): ``residual`` makes the
policy the prior plus a learnt correction (PriorCorrectionHead, zero at the start: the untrained
policy is the prior, and acting reads the prior); ``actor_encoder="prior"`` makes the actor a copy
of the prior's first member; ``demo_kl`` adds the KL to the prior on the prior's own demonstration
states to every actor loss; ``pretrain_states="demos"`` takes the KL-only pre-training there.
``n_step`` > 1 gives the critics an n-step target, r_t + ... + gamma^(m-1) r_(t+m-1) + gamma^m
(1 - d) V_target(s_(t+m)) with m <= n (the buffer's window, cut at the episode's end).
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from dgmrl_sumo.agents.common import (
    graph_dims,
    load_modules,
    make_adam,
    obs_spec,
    obs_to_tensors,
    only_modules,
    polyak_update,
    set_requires_grad,
    spec_to_plain,
)
from dgmrl_sumo.agents.distributions import gaussian_log_prob, kl_diag_gaussians
from dgmrl_sumo.agents.prior import ExpertPrior
from dgmrl_sumo.buffers.replay import Batch
from dgmrl_sumo.core.config_section import ConfigSection
from dgmrl_sumo.core.device import resolve_device
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.models import EncoderConfig, build_encoder
from dgmrl_sumo.models.heads import GaussianPolicyHead, QHead, VHead, mlp

PRIOR_MEAN, PRIOR_STD = "prior_mean", "prior_std"
ACTOR_ENCODERS = ("detached", "shared", "separate", "prior")
WARMUP_POLICIES = ("random", "prior")
PRETRAIN_STATES = ("buffer", "demos")
LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0
# the networks act() reads (SACKL.nets names): the actor on the critic's encoder, or on its own
ACTING_NETS, ACTING_NETS_SEPARATE = ("encoder", "actor"), ("actor_encoder", "actor")


@dataclass
class SACKLConfig(ConfigSection):
    """The `sac:` block of a config, field for field (experiments/defaults.yaml documents each key;
    ``squash`` and ``seed`` are set by code). ``buffer_size``, ``warmup_steps``, ``warmup_policy``,
    ``updates_per_step``, ``n_step`` and ``use_prior`` are read by the trainer."""

    SECTION = "sac"

    lr: float = 5e-5
    actor_lr: float | None = None  # None: same as lr
    gamma: float = 0.99
    tau: float = 5e-3
    batch_size: int = 32
    buffer_size: int = 200_000
    warmup_steps: int = 5_000
    warmup_policy: str = "random"  # who acts during the warm-up: "random" (EPRL) or "prior" (IBRL-style)
    pretrain_updates: int = 0  # at the warm-up's end: updates in which the actor only imitates the prior
    pretrain_states: str = "buffer"  # where that imitation's KL is taken: "buffer" or "demos" (the expert's states)
    demo_kl: float = 0.0  # weight of KL(pi || prior) on a batch of expert-demonstration states in every actor loss
    residual: bool = False  # the actor corrects the prior: pi = N(prior mean + shift, prior std x scale), zero at the start
    updates_per_step: int = 1
    n_step: int = 1  # the critics' target: an n-step return from the buffer (1: the paper's one-step target)
    hidden: tuple[int, ...] = (256, 256)
    # critic features: "detached", or "shared" (KL trains them); "separate": its own encoder; "prior": a copy of
    # the expert prior's first member (its encoder and head), so that RL starts from a network that drives like it
    actor_encoder: str = "detached"
    alpha: float = 0.002  # the KL (or entropy) weight; the initial value when it is tuned
    kl_budget: float | None = None  # with a prior: tune alpha so that the KL stays near this (nats per step)
    kl_in_value: bool = True  # False: the KL regularises the actor only, V learns the task's value
    use_prior: bool = True
    auto_entropy: bool = True  # without a prior: tune alpha to target_entropy
    target_entropy: float | None = None  # None: -act_dim
    alpha_lr: float = 3e-4
    min_std: float = 1e-2
    grad_clip: float | None = None  # max grad norm per optimiser, None = off
    squash: bool | None = None  # None: True without a prior, False with one
    seed: int = 0

    def __post_init__(self) -> None:
        self.hidden = tuple(int(h) for h in self.hidden)
        if self.actor_encoder not in ACTOR_ENCODERS:
            raise UserInputError(f"sac.actor_encoder: unknown value {self.actor_encoder!r} "
                                 f"(choose from {', '.join(map(repr, ACTOR_ENCODERS))})")
        if self.warmup_policy not in WARMUP_POLICIES:
            raise UserInputError(f"sac.warmup_policy: unknown value {self.warmup_policy!r} "
                                 f"(choose from {', '.join(map(repr, WARMUP_POLICIES))})")
        if self.residual and not self.use_prior:
            raise UserInputError("sac.residual needs an expert prior (sac.use_prior: true)")
        if self.actor_encoder == "prior" and not self.use_prior:
            raise UserInputError("sac.actor_encoder prior needs an expert prior (sac.use_prior: true)")
        if (self.warmup_policy == "prior" or self.pretrain_updates) and not self.use_prior:
            raise UserInputError("sac.warmup_policy prior and sac.pretrain_updates need an expert prior (sac.use_prior: true)")
        if self.pretrain_states not in PRETRAIN_STATES:
            raise UserInputError(f"sac.pretrain_states: unknown value {self.pretrain_states!r} "
                                 f"(choose from {', '.join(map(repr, PRETRAIN_STATES))})")
        if self.demo_kl < 0:
            raise UserInputError(f"sac.demo_kl: must be >= 0, got {self.demo_kl}")
        if self.demo_kl > 0 and not self.use_prior:
            raise UserInputError("sac.demo_kl needs an expert prior (sac.use_prior: true)")
        if int(self.n_step) < 1:
            raise UserInputError(f"sac.n_step: must be >= 1, got {self.n_step!r}")
        if int(self.pretrain_updates) < 0:
            raise UserInputError(f"sac.pretrain_updates: must be >= 0, got {self.pretrain_updates!r}")
        if self.alpha < 0:
            raise UserInputError(f"sac.alpha: must be >= 0, got {self.alpha}")
        if self.alpha == 0 and (self.kl_budget is not None or (not self.use_prior and self.auto_entropy)):
            raise UserInputError("sac.alpha: must be > 0 when it is tuned (kl_budget, auto_entropy)")
        if self.kl_budget is not None and self.kl_budget <= 0:
            raise UserInputError(f"sac.kl_budget: must be > 0 or null, got {self.kl_budget}")
        if not 0 < self.tau <= 1 or not 0 <= self.gamma <= 1:
            raise UserInputError("sac: need 0 < tau <= 1 and 0 <= gamma <= 1")
        for name in ("batch_size", "buffer_size", "updates_per_step"):
            if int(getattr(self, name)) < 1:
                raise UserInputError(f"sac.{name}: must be >= 1, got {getattr(self, name)!r}")

    def tunes_alpha(self, with_prior: bool) -> bool:
        """Whether alpha is learned: to the KL budget with a prior, to the entropy target without."""
        return self.kl_budget is not None if with_prior else self.auto_entropy

    @classmethod
    def from_saved(cls, data: Mapping[str, Any], with_prior: bool) -> SACKLConfig:
        """A config saved in a checkpoint, also one from before the fields took the yaml's names
        (auto_alpha, kl_target)."""
        data = dict(data)
        if "auto_alpha" in data:
            auto, budget = data.pop("auto_alpha"), data.pop("kl_target", 1.0)
            data.update(use_prior=with_prior, kl_budget=budget if auto and with_prior else None,
                        auto_entropy=bool(auto) and not with_prior)
        return cls.from_dict(data)


class PriorCorrectionHead(nn.Module):
    """A policy on top of the prior: mean = prior mean + shift, std = prior std * exp(log-scale), where
    (shift, log-scale) come from an MLP on the features whose last layer starts at zero, so that the
    untrained policy is the prior itself (KL 0) and the KL to the prior measures the correction."""

    def __init__(self, in_dim: int, act_dim: int, hidden: tuple[int, ...]):
        super().__init__()
        self.net = mlp(in_dim, 2 * act_dim, hidden)
        nn.init.zeros_(self.net[-1].weight)
        nn.init.zeros_(self.net[-1].bias)

    def forward(self, features: torch.Tensor, prior_mean: torch.Tensor,
                prior_std: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        shift, log_scale = self.net(features).chunk(2, dim=-1)
        return prior_mean + shift, prior_std * log_scale.clamp(LOG_STD_MIN, 1.0).exp()


class SquashedGaussianHead(nn.Module):
    """(mean, std) of the pre-tanh Gaussian: unbounded mean, log-std clamped to [-5, 2]."""

    def __init__(self, in_dim: int, act_dim: int, hidden: tuple[int, ...]):
        super().__init__()
        self.net = mlp(in_dim, 2 * act_dim, hidden)

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_std = self.net(features).chunk(2, dim=-1)
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX).exp()


def prior_member_shape(prior: ExpertPrior | None) -> dict[str, Any]:
    """What an actor copied from the prior's members is built as: their encoder settings and head."""
    if prior is None:
        raise UserInputError("sac.actor_encoder prior: the agent needs its expert prior (or a saved actor_net)")
    if prior.cfg.mean_head == "residual":
        raise UserInputError("sac.actor_encoder prior: a prior with mean_head residual cannot be copied into the actor")
    return {"encoder": prior.encoder_cfg.to_dict(), "hidden": list(prior.cfg.hidden),
            "min_std": float(prior.cfg.min_std), "bounded_mean": prior.cfg.mean_head == "tanh"}


class SACKL:
    """SAC (twin Q, V, target V, Gaussian policy) with KL(pi || prior) or entropy regulariser.

    Args:
        obs_space: gymnasium Dict space (or ``{key: (shape, dtype)}``) of one observation.
        act_dim: action size (envs.spec.ACTION_DIM).
        encoder_cfg: the scene encoder (DGMRL: both/stc_dgnn/attention; EPRL: image).
        cfg: :class:`SACKLConfig`.
        prior: a fitted :class:`ExpertPrior` (frozen here), or None for plain SAC.
        device: "cpu", "cuda" or "auto".
    """

    def __init__(self, obs_space: Any, act_dim: int, encoder_cfg: EncoderConfig | None = None,
                 cfg: SACKLConfig | None = None, prior: ExpertPrior | None = None,
                 device: str | torch.device = "cpu", actor_net: Mapping[str, Any] | None = None):
        self.spec = obs_spec(obs_space)
        self.act_dim = int(act_dim)
        self.encoder_cfg = encoder_cfg or EncoderConfig()
        self.cfg = cfg or SACKLConfig()
        self.device = resolve_device(device)
        self.prior = prior
        self.squash = (prior is None) if self.cfg.squash is None else bool(self.cfg.squash)
        if prior is not None and self.squash:
            raise UserInputError("sac.squash: the KL to the prior needs an unsquashed policy")
        if prior is not None:
            if prior.act_dim != self.act_dim:
                raise UserInputError(f"prior: act_dim {prior.act_dim} != {self.act_dim}")
            prior.to_device(self.device).eval()
            set_requires_grad([prior], False)
        cfg = self.cfg
        f_dim, n_nodes = graph_dims(self.spec)

        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(cfg.seed)
            self.encoder = build_encoder(self.encoder_cfg, f_dim, n_nodes)
            d = self.encoder.out_dim
            self.q1 = QHead(d, self.act_dim, cfg.hidden)
            self.q2 = QHead(d, self.act_dim, cfg.hidden)
            self.v = VHead(d, cfg.hidden)
            self.actor_encoder = (build_encoder(self.encoder_cfg, f_dim, n_nodes)
                                  if cfg.actor_encoder == "separate" else None)
            if self.squash:
                self.actor = SquashedGaussianHead(d, self.act_dim, cfg.hidden)
            else:
                self.actor = GaussianPolicyHead(d, self.act_dim, cfg.hidden, cfg.min_std)
        self.actor_net = None  # the prior-copied actor's shape (actor_encoder prior), saved with the agent
        if cfg.actor_encoder == "prior":
            self.actor_net = dict(actor_net) if actor_net is not None else prior_member_shape(prior)
            self.actor_encoder = build_encoder(EncoderConfig.from_dict(self.actor_net["encoder"]), f_dim, n_nodes)
            self.actor = GaussianPolicyHead(self.actor_encoder.out_dim, self.act_dim, tuple(self.actor_net["hidden"]),
                                            float(self.actor_net["min_std"]), bool(self.actor_net["bounded_mean"]))
            if prior is not None:  # a fresh agent starts as the prior's first member (a load overwrites it)
                self.actor_encoder.load_state_dict(prior.members[0].encoder.state_dict())
                self.actor.load_state_dict(prior.members[0].head.state_dict())
        if cfg.residual:
            if prior is None:
                raise UserInputError("sac.residual: the policy acts on its expert prior; load it with the run's prior.pt")
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(cfg.seed + 1)
                in_dim = self.actor_encoder.out_dim if self.actor_encoder is not None else d
                self.actor = PriorCorrectionHead(in_dim, self.act_dim, cfg.hidden)
        self.encoder_target = copy.deepcopy(self.encoder)
        self.v_target = copy.deepcopy(self.v)
        set_requires_grad([self.encoder_target, self.v_target], False)
        self.nets = nn.ModuleDict({
            "encoder": self.encoder, "q1": self.q1, "q2": self.q2, "v": self.v,
            "encoder_target": self.encoder_target, "v_target": self.v_target,
            "actor": self.actor})
        if self.actor_encoder is not None:
            self.nets["actor_encoder"] = self.actor_encoder
        self.nets.to(self.device)

        self.critic_params = [p for m in (self.encoder, self.q1, self.q2, self.v)
                              for p in m.parameters()]
        actor_mods = [self.actor] + ([self.actor_encoder] if self.actor_encoder else [])
        self.actor_params = [p for m in actor_mods for p in m.parameters()]
        self.critic_opt = make_adam(self.critic_params, cfg.lr)
        self.actor_opt = make_adam(self.actor_params, cfg.actor_lr or cfg.lr)
        self.auto_alpha = cfg.tunes_alpha(with_prior=prior is not None)
        self.log_alpha = torch.tensor(float(np.log(max(cfg.alpha, 1e-30))), device=self.device,
                                      requires_grad=self.auto_alpha)
        self._alpha_fixed = torch.tensor(float(cfg.alpha), device=self.device)
        self.alpha_opt = (torch.optim.Adam([self.log_alpha], lr=cfg.alpha_lr)
                          if self.auto_alpha else None)
        self.target_entropy = (float(-self.act_dim) if cfg.target_entropy is None
                               else float(cfg.target_entropy))
        actor_keys = set(self.actor_encoder.obs_keys) if self.actor_encoder is not None else set()
        if cfg.residual:
            actor_keys |= set(prior.obs_keys)
        self.obs_keys = tuple(k for k in self.spec if k in {*self.encoder.obs_keys, *actor_keys})
        self.generator = torch.Generator().manual_seed(cfg.seed + 7)  # act() sampling
        self.n_updates = 0
        self._acting_only = False  # set by from_state_dict: loaded without its prior, or from an acting_state

    def compile(self) -> SACKL:
        """torch.compile the graph encoders' forward (online, target, the actor's own): the STC-DGNN's
        many small elementwise ops fuse, the results stay equal within float tolerance. The first
        update and the first act() pay for compiling (one graph per batch size)."""
        for encoder in (self.encoder, self.encoder_target, self.actor_encoder):
            if encoder is not None and encoder.graph is not None:
                encoder.graph.forward = torch.compile(encoder.graph.forward, dynamic=False)
        return self

    # ------------------------------------------------------------------ helpers
    @property
    def alpha(self) -> float:
        """Current temperature (exactly cfg.alpha when fixed)."""
        return float(self.cfg.alpha) if not self.auto_alpha else float(self.log_alpha.detach().exp())

    def _alpha_t(self) -> torch.Tensor:
        if self.auto_alpha:
            return self.log_alpha.exp().detach()
        return self._alpha_fixed

    def _policy(self, obs_t: Mapping[str, torch.Tensor], feat: torch.Tensor | None = None,
                prior_dist: tuple[torch.Tensor, torch.Tensor] | None = None):
        """(mean, std) of the policy; `feat`: the critic's features when already computed;
        `prior_dist`: the prior's (mean, std) on these states when known (sac.residual needs them)."""
        if self.actor_encoder is not None:
            feat = self.actor_encoder(obs_t)
        elif feat is None:
            feat = self.encoder(obs_t)
        return self._head(feat, obs_t, prior_dist)

    def _head(self, feat: torch.Tensor, obs_t: Mapping[str, torch.Tensor],
              prior_dist: tuple[torch.Tensor, torch.Tensor] | None):
        if not self.cfg.residual:
            return self.actor(feat)
        if prior_dist is None:
            prior_dist = self.prior.distribution(obs_t)
        return self.actor(feat, *prior_dist)

    def _sample(self, mean: torch.Tensor, std: torch.Tensor, eps: torch.Tensor):
        """(action for Q and the env, its log-prob under the policy)."""
        u = mean + std * eps
        if self.squash:
            a = torch.tanh(u)
            # log(1 - tanh(u)^2) written stably
            corr = (2.0 * (np.log(2.0) - u - F.softplus(-2.0 * u))).sum(-1)
            return a, gaussian_log_prob(u, mean, std) - corr
        return u.clamp(-1.0, 1.0), gaussian_log_prob(u, mean, std)

    def buffer_extras(self) -> dict[str, tuple[int, ...]]:
        """Per-frame extras for ReplayBuffer(extras=...) to cache the prior ({} without one)."""
        return {} if self.prior is None else {PRIOR_MEAN: (self.act_dim,),
                                               PRIOR_STD: (self.act_dim,)}

    def prior_stats(self, obs: Mapping[str, Any]) -> dict[str, np.ndarray]:
        """Prior mean/std of a batch of numpy observations, for the buffer's extras."""
        if self.prior is None:
            return {}
        mean, std = self.prior.distribution(obs)
        return {PRIOR_MEAN: mean.cpu().numpy(), PRIOR_STD: std.cpu().numpy()}

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def act(self, obs: Mapping[str, Any], deterministic: bool = False) -> np.ndarray:
        """Actions in [-1, 1] for numpy observations: batched (n, ...) -> (n, act_dim),
        a single observation -> (act_dim,). Deterministic = the policy mean (tanh'd if squash)."""
        t, unbatched = obs_to_tensors(obs, self.obs_keys, self.spec, self.device)
        mean, std = self._policy(t)
        if deterministic:
            a = torch.tanh(mean) if self.squash else mean.clamp(-1.0, 1.0)
        else:
            eps = torch.randn(mean.shape, generator=self.generator).to(self.device)
            a, _ = self._sample(mean, std, eps)
        a = a.cpu().numpy().astype(np.float32)
        return a[0] if unbatched else a

    # ------------------------------------------------------------------ learning
    def _prior_dist(self, batch: Batch, obs: Mapping[str, torch.Tensor]):
        if PRIOR_MEAN in batch.extras and PRIOR_STD in batch.extras:
            return (batch.extras[PRIOR_MEAN].to(self.device),
                    batch.extras[PRIOR_STD].to(self.device))
        return self.prior.distribution(obs)

    def uses_demo_states(self) -> bool:
        """Whether update() wants a batch of expert-demonstration states (``demo_states``)."""
        return self.prior is not None and (self.cfg.demo_kl > 0 or (
            self.cfg.pretrain_updates > 0 and self.cfg.pretrain_states == "demos"))

    def _demo_kl(self, demo_states: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """KL(pi || prior) per state of a batch of demonstration states (their cached prior_mean/std)."""
        obs = {k: demo_states[k].to(self.device, non_blocking=True) for k in self.obs_keys}
        feat = None
        if self.actor_encoder is None:  # the critic's features: trained by this KL only when shared
            feat = self.encoder(obs)
            feat = feat if self.cfg.actor_encoder == "shared" else feat.detach()
        prior_dist = (demo_states[PRIOR_MEAN].to(self.device), demo_states[PRIOR_STD].to(self.device))
        mean, std = self._policy(obs, feat, prior_dist)
        return kl_diag_gaussians(mean, std, *prior_dist)

    def update(self, batch: Batch, imitate_prior: bool = False,
               demo_states: Mapping[str, torch.Tensor] | None = None) -> dict[str, float]:
        """One gradient step of critic (Q1, Q2, V, encoder), actor and alpha; polyak target.

        imitate_prior: the actor's loss is the KL to the prior alone (no Q term, alpha untouched),
        the critics learn as usual: the pre-training that starts the actor at the prior. That KL is
        taken on the batch's states, or on ``demo_states`` with ``pretrain_states: demos``.
        demo_states: expert-demonstration states with the prior's mean/std (keys: the agent's
        obs_keys, prior_mean, prior_std); outside the pre-training they add ``demo_kl`` times their
        KL to the actor's loss, which keeps the prior's stops where the expert stops."""
        if self._acting_only:
            raise RuntimeError("this agent was loaded for acting only (without its expert prior, or from an export)")
        dev = self.device
        keys = set(self.obs_keys) | (set(self.prior.obs_keys) if self.prior else set())
        obs = {k: batch.obs[k].to(dev, non_blocking=True) for k in keys if k in batch.obs}
        next_obs = {k: batch.next_obs[k].to(dev, non_blocking=True) for k in self.obs_keys}
        act = batch.actions.to(dev)
        rew = batch.rewards.to(dev).reshape(-1)
        done = batch.dones.to(dev).reshape(-1).float()
        alpha = self._alpha_t()

        feat = self.encoder(obs)
        with torch.no_grad():
            v_next = self.v_target(self.encoder_target(next_obs))
            discount = self.cfg.gamma if batch.discounts is None else batch.discounts.to(dev).reshape(-1)
            q_target = rew + discount * (1.0 - done) * v_next  # n-step batches: gamma^m and an m-step reward
        q1, q2 = self.q1(feat, act), self.q2(feat, act)
        q_loss = F.mse_loss(q1, q_target) + F.mse_loss(q2, q_target)

        prior_dist = self._prior_dist(batch, obs) if self.prior is not None else None
        mean, std = self._policy(obs, feat.detach(), prior_dist)
        a_pi, log_pi = self._sample(mean, std, torch.randn_like(mean))
        if self.prior is not None:
            p_mean, p_std = prior_dist
            if self.cfg.actor_encoder == "shared":  # the KL's gradient also reaches the encoder
                penalty = kl_diag_gaussians(*self._head(feat, obs, prior_dist), p_mean, p_std)
            else:
                penalty = kl_diag_gaussians(mean, std, p_mean, p_std)
        else:
            penalty = log_pi
        # Q heads frozen here: the actor loss moves only the actor; the V target is detached
        set_requires_grad([self.q1, self.q2], False)
        fd = feat.detach()
        q_pi = torch.min(self.q1(fd, a_pi), self.q2(fd, a_pi))
        set_requires_grad([self.q1, self.q2], True)
        in_value = self.prior is None or self.cfg.kl_in_value
        v_target = (q_pi - alpha * penalty if in_value else q_pi).detach()
        v = self.v(feat)
        v_loss = 0.5 * F.mse_loss(v, v_target)
        if imitate_prior:
            on_demos = demo_states is not None and self.cfg.pretrain_states == "demos"
            actor_loss = self._demo_kl(demo_states).mean() if on_demos else penalty.mean()
        else:
            actor_loss = (alpha * penalty - q_pi).mean()
            if demo_states is not None and self.cfg.demo_kl > 0:
                actor_loss = actor_loss + self.cfg.demo_kl * self._demo_kl(demo_states).mean()

        self.critic_opt.zero_grad(set_to_none=True)
        self.actor_opt.zero_grad(set_to_none=True)
        (q_loss + v_loss + actor_loss).backward()  # disjoint parameter sets: one backward
        if self.cfg.grad_clip:
            nn.utils.clip_grad_norm_(self.critic_params, self.cfg.grad_clip)
            nn.utils.clip_grad_norm_(self.actor_params, self.cfg.grad_clip)
        self.critic_opt.step()
        self.actor_opt.step()

        stats = [q_loss.detach(), v_loss.detach(), actor_loss.detach(), q1.detach().mean(),
                 penalty.detach().mean(), std.detach().mean()]
        if self.alpha_opt is not None and not imitate_prior:
            if self.prior is not None:  # raise alpha while the KL exceeds its budget
                alpha_loss = self.log_alpha * (self.cfg.kl_budget - penalty.detach().mean())
            else:
                alpha_loss = -self.log_alpha * (penalty.detach() + self.target_entropy).mean()
            self.alpha_opt.zero_grad(set_to_none=True)
            alpha_loss.backward()
            self.alpha_opt.step()
        polyak_update(self.encoder, self.encoder_target, self.cfg.tau)
        polyak_update(self.v, self.v_target, self.cfg.tau)
        self.n_updates += 1
        vals = torch.stack(stats).tolist()  # one device sync
        out = dict(zip(("q_loss", "v_loss", "actor_loss", "q_mean",
                        "kl" if self.prior is not None else "log_pi", "policy_std"), vals))
        out["alpha"] = self.alpha
        return out

    # ------------------------------------------------------------------ resume
    def state_dict(self) -> dict[str, Any]:
        """Networks, optimisers, alpha, act() RNG, update count and configs (the prior is not
        included: it is frozen and saved on its own)."""
        return {
            "format": "dgmrl_sumo.sac_kl/1",
            "config": self.cfg.to_dict(),
            "encoder": self.encoder_cfg.to_dict(),
            "obs_spec": spec_to_plain(self.spec),
            "act_dim": self.act_dim,
            "has_prior": self.prior is not None,
            **({"actor_net": dict(self.actor_net)} if self.actor_net is not None else {}),
            "nets": self.nets.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "alpha_opt": self.alpha_opt.state_dict() if self.alpha_opt else None,
            "log_alpha": self.log_alpha.detach().cpu(),
            "generator": self.generator.get_state(),
            "n_updates": self.n_updates,
        }

    @staticmethod
    def acting_state(sd: Mapping[str, Any]) -> dict[str, Any]:
        """The part of a :meth:`state_dict` that act() reads: the actor and the encoder it reads (the
        critic's, or its own with actor_encoder separate), configs and sampling RNG; no target
        encoder, Q1, Q2, V, target V or optimisers. from_state_dict loads it for acting only."""
        acting = ACTING_NETS_SEPARATE if any(k.startswith("actor_encoder.") for k in sd["nets"]) else ACTING_NETS
        kept = {k: sd[k] for k in ("format", "config", "encoder", "obs_spec", "act_dim", "has_prior", "actor_net", "log_alpha",
                                   "generator", "n_updates") if k in sd}
        return {**kept, "acting_only": True, "nets": only_modules(sd["nets"], acting)}

    def load_state_dict(self, sd: Mapping[str, Any]) -> None:
        """Restore everything :meth:`state_dict` wrote (same configs), or the acting part of it."""
        if bool(sd.get("has_prior")) != (self.prior is not None) and not self._acting_only:
            raise UserInputError("checkpoint: trained " + ("with" if sd.get("has_prior")
                                 else "without") + " an expert prior, this agent differs")
        if sd.get("acting_only"):
            if not self._acting_only:
                raise UserInputError("checkpoint: an export for acting (no critics, no optimisers): it cannot train")
            load_modules(self.nets, sd["nets"],
                         ACTING_NETS_SEPARATE if self.actor_encoder is not None else ACTING_NETS)
        else:
            self.nets.load_state_dict(sd["nets"])
            self.critic_opt.load_state_dict(sd["critic_opt"])
            self.actor_opt.load_state_dict(sd["actor_opt"])
            if self.alpha_opt is not None and sd.get("alpha_opt") is not None:
                self.alpha_opt.load_state_dict(sd["alpha_opt"])
        with torch.no_grad():
            self.log_alpha.copy_(sd["log_alpha"].to(self.device))
        self.generator.set_state(sd["generator"].cpu())
        self.n_updates = int(sd["n_updates"])

    @classmethod
    def from_state_dict(cls, sd: Mapping[str, Any], prior: ExpertPrior | None = None,
                        device: str | torch.device = "cpu", acting_only: bool = False) -> SACKL:
        """Rebuild an agent from :meth:`state_dict` alone (configs and spaces are inside).

        Pass the prior it was trained with to continue training; without it, an agent trained
        with a prior is loaded for acting only (``act`` works, ``update`` raises), as is an
        :meth:`acting_state`. ``acting_only``: for acting even with the prior (a ``residual``
        policy acts on its prior, so it is loaded with it)."""
        if not isinstance(sd, Mapping) or sd.get("format") != "dgmrl_sumo.sac_kl/1":
            raise UserInputError("checkpoint: not a SACKL state (format dgmrl_sumo.sac_kl/1)")
        cfg = SACKLConfig.from_saved(sd["config"], with_prior=bool(sd.get("has_prior")))
        without_its_prior = bool(sd.get("has_prior")) and prior is None
        acting_only = acting_only or without_its_prior or bool(sd.get("acting_only"))
        if without_its_prior:  # same (unsquashed) policy head as in training; update() is refused
            cfg = dataclasses.replace(cfg, squash=False)
        agent = cls(sd["obs_spec"], int(sd["act_dim"]), EncoderConfig.from_dict(sd["encoder"]),
                    cfg, prior, device, actor_net=sd.get("actor_net"))
        agent._acting_only = acting_only
        agent.load_state_dict(sd)
        return agent

    def train(self, mode: bool = True) -> SACKL:
        """Train/eval mode of all networks (the encoders have no dropout/batch-norm today)."""
        self.nets.train(mode)
        return self

    def eval(self) -> SACKL:
        return self.train(False)
