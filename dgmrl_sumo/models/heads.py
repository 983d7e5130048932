"""Actor and critic heads on top of a state feature."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

DEFAULT_HIDDEN = (256, 256)


def mlp(
    in_dim: int,
    out_dim: int,
    hidden: Sequence[int] = DEFAULT_HIDDEN,
    activation: type[nn.Module] = nn.ReLU,
) -> nn.Sequential:
    """Linear layers in_dim -> *hidden -> out_dim with `activation` between them (none at the end)."""
    dims = [in_dim, *hidden, out_dim]
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(dims[:-1], dims[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(dims) - 2:
            layers.append(activation())
    return nn.Sequential(*layers)


class GaussianPolicyHead(nn.Module):
    """Diagonal Gaussian policy: (mean, std), mean = tanh(linear) in [-1, 1] (or linear with
    bounded_mean=False), std = softplus(linear) + min_std.

    Samples are not squashed (the caller clips them to the box), which keeps the closed-form
    Gaussian KL to the expert prior exact. The expert prior uses a linear mean (EPRL): most expert
    labels sit exactly at the box's edge (cruising at 10 m/s, standing still), which tanh only
    reaches at infinity.
    """

    def __init__(
        self,
        in_dim: int,
        act_dim: int,
        hidden: Sequence[int] = DEFAULT_HIDDEN,
        min_std: float = 1e-2,
        bounded_mean: bool = True,
    ) -> None:
        super().__init__()
        if min_std < 0:
            raise ValueError(f"min_std must be >= 0, got {min_std}")
        if not hidden:
            raise ValueError("GaussianPolicyHead needs at least one hidden layer")
        self.trunk = nn.Sequential(mlp(in_dim, hidden[-1], hidden[:-1]), nn.ReLU())
        self.out = nn.Linear(hidden[-1], 2 * act_dim)
        self.min_std = min_std
        self.bounded_mean = bounded_mean

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, pre_std = self.out(self.trunk(features)).chunk(2, dim=-1)
        if self.bounded_mean:
            mean = torch.tanh(mean)
        return mean, nn.functional.softplus(pre_std) + self.min_std


class QHead(nn.Module):
    """Q(s, a): MLP on concat(features, action) -> (B,)."""

    def __init__(self, in_dim: int, act_dim: int, hidden: Sequence[int] = DEFAULT_HIDDEN) -> None:
        super().__init__()
        self.net = mlp(in_dim + act_dim, 1, hidden)

    def forward(self, features: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([features, action], dim=-1)).squeeze(-1)


class VHead(nn.Module):
    """V(s): MLP on the features -> (B,)."""

    def __init__(self, in_dim: int, hidden: Sequence[int] = DEFAULT_HIDDEN) -> None:
        super().__init__()
        self.net = mlp(in_dim, 1, hidden)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.net(features).squeeze(-1)
