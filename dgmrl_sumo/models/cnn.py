"""BEV image encoder (EPRL layout)."""

from __future__ import annotations

import torch
from torch import nn


class BevCNN(nn.Module):
    """Conv(k3, s3) then Conv(k3, s2) layers with ReLU, global average pool, Linear + ReLU.

    With the default channels (16, 64, 128, 256) this is EPRL's image encoder up to its
    Dense-128 layer. Input: uint8 (B, C, H, W) in [0, 255]; output (B, out_dim).
    Convolutions run in channels-last layout: on CPU their backward pass is ~2x faster.
    """

    def __init__(self, in_channels: int, channels: tuple[int, ...], out_dim: int) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        prev = in_channels
        for i, ch in enumerate(channels):
            layers += [nn.Conv2d(prev, ch, kernel_size=3, stride=3 if i == 0 else 2), nn.ReLU()]
            prev = ch
        self.convs = nn.Sequential(*layers).to(memory_format=torch.channels_last)
        self.fc = nn.Linear(prev, out_dim)
        self.out_dim = out_dim

    def forward(self, bev: torch.Tensor) -> torch.Tensor:
        if bev.dtype != torch.uint8:
            raise TypeError(f"bev must be uint8 (raw pixels), got {bev.dtype}")
        # One cast into the layout the convolutions run in: given NCHW input, the channels-last
        # convolution would copy it to channels-last itself, in the forward and again in the backward.
        x = bev.to(torch.float32, memory_format=torch.channels_last).mul_(1.0 / 255.0)
        x = self.convs(x).mean(dim=(2, 3))
        return torch.relu(self.fc(x))
