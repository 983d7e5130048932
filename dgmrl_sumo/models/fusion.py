"""Fusion of the image feature with the graph node embeddings (paper III-B)."""

from __future__ import annotations

import torch
from torch import nn

from dgmrl_sumo.models.graph import graph_readout


class CrossAttentionFusion(nn.Module):
    """Multi-head cross attention (paper eqs. 5-7), image queries the graph nodes.

    Query: the image feature (B, image_dim), projected by W^Q inside nn.MultiheadAttention;
    keys and values: the node embeddings (B, N, node_dim), projected by W^K, W^V to image_dim;
    padded nodes are excluded through key_padding_mask; W^R maps the heads back to image_dim.
    Output: concat(image feature, attended graph feature), (B, 2 * image_dim).
    """

    def __init__(self, image_dim: int, node_dim: int, heads: int) -> None:
        super().__init__()
        self.attn = nn.MultiheadAttention(image_dim, heads, kdim=node_dim, vdim=node_dim, batch_first=True)
        self.out_dim = 2 * image_dim

    def forward(self, image: torch.Tensor, nodes: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """image (B, image_dim), nodes (B, N, node_dim), mask (B, N) bool (True = real)."""
        padding = ~mask
        # A graph without any real node would make every key masked (NaN); keep node 0,
        # whose embedding is then zero.
        padding[:, 0] &= mask.any(dim=-1)
        attended, _ = self.attn(image[:, None, :], nodes, nodes, key_padding_mask=padding, need_weights=False)
        return torch.cat([image, attended[:, 0]], dim=-1)


class ConcatFusion(nn.Module):
    """concat(image feature, ego node embedding, masked mean of node embeddings)."""

    def __init__(self, image_dim: int, node_dim: int) -> None:
        super().__init__()
        self.out_dim = image_dim + 2 * node_dim

    def forward(self, image: torch.Tensor, nodes: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return torch.cat([image, graph_readout(nodes, mask)], dim=-1)
