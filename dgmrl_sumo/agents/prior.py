"""Expert prior: an ensemble of K Gaussian behaviour-cloning policies (paper eqs. 8-12).

Each member has its own scene encoder and Gaussian head, its own initialisation seed and its own
data order. Members are trained by Gaussian NLL (eq. 10) on expert actions with label noise
N(0, label_noise), Adam, and combined into one Gaussian by moment matching (eqs. 11-12): where the
members disagree (off the demonstrations) the mixture std grows, which loosens the KL pull on the
RL policy there.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from dgmrl_sumo.agents.common import (
    atomic_torch_save,
    graph_dims,
    load_checkpoint,
    make_adam,
    obs_spec,
    obs_to_tensors,
    spec_to_plain,
)
from dgmrl_sumo.agents.distributions import gaussian_nll, mixture_moments
from dgmrl_sumo.core.config_section import ConfigSection
from dgmrl_sumo.core.device import resolve_device
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.envs.spec import MAX_SPEED
from dgmrl_sumo.models import EncoderConfig, build_encoder
from dgmrl_sumo.models.heads import GaussianPolicyHead
from dgmrl_sumo.observe.graph import FEATURE_MAX_SPEED, SPEED_FEATURE

FORMAT = "dgmrl_sumo.prior/1"
MEAN_HEADS = ("linear", "tanh", "residual")


@dataclass
class PriorConfig(ConfigSection):
    """The ensemble's own settings of the `prior:` block, under the yaml's names (the block's data
    settings, PIPELINE_KEYS, belong to training.prior_pipeline)."""

    SECTION = "prior"

    members: int = 5  # K, the ensemble size (paper eqs. 11-12)
    lr: float = 3e-4
    batch_size: int = 64
    epochs: int = 8
    label_noise: float = 0.02  # EPRL: N(0, 0.1 m/s) on the speed, 0.02 in the normalised action
    min_std: float = 0.1  # EPRL: softplus std + 0.1 per member
    hidden: tuple[int, ...] = (256, 256)
    # "linear" (EPRL); "residual": linear + the ego's current speed, so that the head learns the
    # change of speed; "tanh" (priors saved before this setting existed)
    mean_head: str = "linear"
    seed: int = 0

    def __post_init__(self) -> None:
        self.hidden = tuple(int(h) for h in self.hidden)
        for name in ("members", "batch_size"):
            if int(getattr(self, name)) < 1:
                raise UserInputError(f"prior.{name}: must be >= 1, got {getattr(self, name)!r}")
        if self.epochs < 0 or self.lr <= 0 or self.label_noise < 0 or self.min_std < 0:
            raise UserInputError("prior: epochs, label_noise, min_std must be >= 0 and lr > 0")
        if self.mean_head not in MEAN_HEADS:
            raise UserInputError(f"prior.mean_head: unknown value {self.mean_head!r} (choose from {', '.join(MEAN_HEADS)})")


def prior_encoder_defaults() -> EncoderConfig:
    """The `prior.encoder` block's defaults: the policy encoder's with the static GCN graph encoder
    (the scenario's one prior, which every KL method and ablation shares)."""
    return EncoderConfig(graph_encoder="gcn")


class PriorMember(nn.Module):
    """One ensemble member: encoder -> Gaussian head."""

    def __init__(self, enc_cfg: EncoderConfig, spec, act_dim: int, cfg: PriorConfig):
        super().__init__()
        f_dim, n_nodes = graph_dims(spec)
        self.encoder = build_encoder(enc_cfg, f_dim, n_nodes)
        self.head = GaussianPolicyHead(self.encoder.out_dim, act_dim, cfg.hidden, cfg.min_std,
                                       bounded_mean=cfg.mean_head == "tanh")

        self.residual = cfg.mean_head == "residual"
        self.obs_keys = tuple(sorted({*self.encoder.obs_keys, *(("node_features",) if self.residual else ())}))

    def forward(self, obs: Mapping[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        mean, std = self.head(self.encoder(obs))
        if self.residual:
            mean = mean + current_action(obs["node_features"], mean.shape[-1])
        return mean, std


def current_action(node_features: torch.Tensor, act_dim: int) -> torch.Tensor:
    """The action that asks for the ego's current speed and keeps its lane, (B, act_dim)."""
    speed = node_features[:, -1, 0, SPEED_FEATURE].float() * FEATURE_MAX_SPEED
    base = torch.zeros(speed.shape[0], act_dim, dtype=speed.dtype, device=speed.device)
    base[:, 0] = speed * (2.0 / MAX_SPEED) - 1.0
    return base


class ExpertPrior(nn.Module):
    """K-member Gaussian ensemble; ``distribution(obs)`` is the moment-matched mixture.

    Args:
        obs_space: gymnasium Dict space (or ``{key: (shape, dtype)}``) of one observation.
        act_dim: action size.
        encoder_cfg: encoder of every member (default: prior_encoder_defaults(), the `prior.encoder` block's).
        cfg: :class:`PriorConfig`.
        device: "cpu", "cuda" or "auto".
    """

    def __init__(self, obs_space: Any, act_dim: int, encoder_cfg: EncoderConfig | None = None,
                 cfg: PriorConfig | None = None, device: str | torch.device = "cpu"):
        super().__init__()
        self.spec = obs_spec(obs_space)
        self.act_dim = int(act_dim)
        self.encoder_cfg = encoder_cfg or prior_encoder_defaults()
        self.cfg = cfg or PriorConfig()
        self.device = resolve_device(device)
        members = []
        for i in range(self.cfg.members):
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(self._member_seed(i))
                members.append(PriorMember(self.encoder_cfg, self.spec, self.act_dim, self.cfg))
        self.members = nn.ModuleList(members)
        self.obs_keys = self.members[0].obs_keys
        self.fit_metrics: dict[str, Any] = {}
        self.to(self.device)

    def _member_seed(self, i: int) -> int:
        return int(self.cfg.seed) * 1000 + 17 * i + 1

    def to_device(self, device: str | torch.device) -> ExpertPrior:
        """Move the members and make inputs follow (use this, not ``.to``)."""
        self.device = resolve_device(device)
        return self.to(self.device)

    # ------------------------------------------------------------------ inference
    def member_distributions(self, obs: Mapping[str, torch.Tensor]):
        """Stacked (means, stds) of all members, each (K, B, act_dim)."""
        outs = [m(obs) for m in self.members]
        return torch.stack([o[0] for o in outs]), torch.stack([o[1] for o in outs])

    def distribution(self, obs: Mapping[str, Any]) -> tuple[torch.Tensor, torch.Tensor]:
        """Mixture (mean, std), each (B, act_dim), for a batch of observations (no grad)."""
        t, _ = obs_to_tensors(obs, self.obs_keys, self.spec, self.device)
        with torch.no_grad():
            return mixture_moments(*self.member_distributions(t))

    def act(self, obs: Mapping[str, Any], deterministic: bool = True,
            generator: torch.Generator | None = None) -> np.ndarray:
        """Actions clipped to [-1, 1]: the mixture mean, or a sample of the moment-matched
        Gaussian. Unbatched obs give (act_dim,), batched (n, act_dim)."""
        t, unbatched = obs_to_tensors(obs, self.obs_keys, self.spec, self.device)
        mean, std = self.distribution(t)
        if deterministic:
            a = mean
        else:
            eps = torch.randn(mean.shape, generator=generator).to(mean.device)
            a = mean + std * eps
        a = a.clamp(-1.0, 1.0).cpu().numpy()
        return a[0] if unbatched else a

    # ------------------------------------------------------------------ training
    def _check_dataset(self, dataset: Mapping[str, np.ndarray]) -> int:
        missing = [k for k in (*self.obs_keys, "actions") if k not in dataset]
        if missing:
            raise UserInputError(f"dataset: missing keys {missing} (has {sorted(dataset)})")
        n = len(dataset["actions"])
        if n < 2:
            raise UserInputError(f"dataset: needs at least 2 samples, has {n}")
        if np.shape(dataset["actions"])[1:] != (self.act_dim,):
            raise UserInputError(f"dataset: actions have shape {np.shape(dataset['actions'])}, "
                                 f"expected (n, {self.act_dim})")
        for k in self.obs_keys:
            if np.shape(dataset[k]) != (n, *self.spec[k][0]):
                raise UserInputError(f"dataset: '{k}' has shape {np.shape(dataset[k])}, "
                                     f"expected {(n, *self.spec[k][0])}")
        return n

    @torch.no_grad()
    def nll(self, data: Mapping[str, torch.Tensor], idx: np.ndarray,
            batch: int = 256) -> tuple[float, list[float]]:
        """Mean NLL of the mixture and of each member on ``data[idx]`` (tensors, no noise)."""
        was_training = self.training
        self.eval()
        mix, per = 0.0, np.zeros(len(self.members))
        for s in range(0, len(idx), batch):
            j = torch.as_tensor(idx[s:s + batch], device=self.device)
            obs = {k: data[k][j] for k in self.obs_keys}
            a = data["actions"][j]
            means, stds = self.member_distributions(obs)
            m, sd = mixture_moments(means, stds)
            mix += float(gaussian_nll(a, m, sd).sum())
            per += gaussian_nll(a[None], means, stds).sum(-1).cpu().numpy()
        self.train(was_training)
        return mix / len(idx), (per / len(idx)).tolist()

    def fit_step(self, member: nn.Module, opt: torch.optim.Optimizer, obs: Mapping[str, torch.Tensor],
                 actions: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """One gradient step of one member on a minibatch: Gaussian NLL of the noisy labels (eq. 10)."""
        mean, std = member(obs)
        noisy = (actions + self.cfg.label_noise * noise).clamp(-1.0, 1.0)  # labels stay valid actions
        loss = gaussian_nll(noisy, mean, std).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        return loss.detach()

    def fit(self, dataset: Mapping[str, np.ndarray], epochs: int | None = None,
            val_fraction: float = 0.1,
            progress: Callable[[int, int, float], None] | None = None) -> dict[str, Any]:
        """Train every member by Gaussian NLL with label noise (eq. 10).

        ``dataset``: numpy arrays, observation keys + ``actions`` (n, act_dim), as demos stores.
        A ``val_fraction`` of the samples (same split for all members) is held out.
        ``progress(member, epoch, train_loss)`` is called after each epoch.
        Returns ``train_nll`` / ``val_nll`` (mixture, without label noise), the per-member
        values, and ``history`` (per member, the noisy training loss of each epoch).
        """
        n = self._check_dataset(dataset)
        epochs = self.cfg.epochs if epochs is None else int(epochs)
        if not 0.0 <= val_fraction < 1.0:
            raise UserInputError(f"val_fraction: must be in [0, 1), got {val_fraction}")
        split_rng = np.random.default_rng(self.cfg.seed)
        perm = split_rng.permutation(n)
        n_val = int(round(n * val_fraction))
        if val_fraction > 0:
            n_val = min(max(n_val, 1), n - 1)
        val_idx, train_idx = np.sort(perm[:n_val]), np.sort(perm[n_val:])
        data = {k: torch.from_numpy(np.ascontiguousarray(dataset[k], self.spec[k][1]))
                .to(self.device) for k in self.obs_keys}
        data["actions"] = torch.as_tensor(np.asarray(dataset["actions"], np.float32),
                                          device=self.device)
        bs = self.cfg.batch_size
        history = []
        self.train()
        for i, member in enumerate(self.members):
            rng = np.random.default_rng(self._member_seed(i))  # own data order
            gen = torch.Generator().manual_seed(self._member_seed(i))  # own label noise
            opt = make_adam(member.parameters(), self.cfg.lr)
            member_hist = []
            for epoch in range(epochs):
                order = rng.permutation(train_idx)
                total, count = 0.0, 0
                for s in range(0, len(order), bs):
                    j = torch.as_tensor(order[s:s + bs], device=self.device)
                    obs = {k: data[k][j] for k in self.obs_keys}
                    a = data["actions"][j]
                    noise = torch.randn(a.shape, generator=gen).to(self.device)
                    loss = self.fit_step(member, opt, obs, a, noise)
                    total += float(loss) * len(j)
                    count += len(j)
                member_hist.append(total / max(count, 1))
                if progress is not None:
                    progress(i, epoch, member_hist[-1])
            history.append(member_hist)
        self.eval()
        train_nll, train_members = self.nll(data, train_idx)
        metrics: dict[str, Any] = {
            "n_train": int(len(train_idx)), "n_val": int(len(val_idx)), "epochs": epochs,
            "train_nll": train_nll, "train_nll_members": train_members, "history": history,
        }
        if len(val_idx):
            metrics["val_nll"], metrics["val_nll_members"] = self.nll(data, val_idx)
        self.fit_metrics = metrics
        return metrics

    # ------------------------------------------------------------------ files
    def save(self, path: str | os.PathLike) -> None:
        """Write config + member weights atomically (tmp file + os.replace)."""
        atomic_torch_save({
            "format": FORMAT,
            "act_dim": self.act_dim,
            "obs_spec": spec_to_plain(self.spec),
            "encoder": self.encoder_cfg.to_dict(),
            "config": self.cfg.to_dict(),
            "members": [{k: v.detach().cpu() for k, v in m.state_dict().items()}
                        for m in self.members],
            "fit_metrics": _plain(self.fit_metrics),
        }, path)

    @classmethod
    def load(cls, path: str | os.PathLike, device: str | torch.device = "cpu") -> ExpertPrior:
        """Rebuild a saved prior (in eval mode) on ``device``."""
        ck = load_checkpoint(path)
        if not isinstance(ck, dict) or ck.get("format") != FORMAT:
            raise UserInputError(f"{path}: not an expert-prior file (format {FORMAT})")
        config = {"mean_head": "tanh", **ck["config"]}  # files from before mean_head: tanh means
        if "k" in config:  # files from before the field took the yaml's name
            config["members"] = config.pop("k")
        prior = cls(ck["obs_spec"], ck["act_dim"], EncoderConfig.from_dict(ck["encoder"]),
                    PriorConfig.from_dict(config), device)
        for m, sd in zip(prior.members, ck["members"]):
            m.load_state_dict(sd)
        prior.fit_metrics = ck.get("fit_metrics", {})
        prior.eval()
        return prior


def _plain(x: Any) -> Any:
    """Metrics as plain python types (weights_only loading accepts them)."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    return x
