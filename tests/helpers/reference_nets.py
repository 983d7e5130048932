"""Plain reference forwards of the STC-DGNN and the BEV CNN, for equivalence tests of the fast ones.

The STC-DGNN here is paper eqs. 3-4 as written: batch-major, one Python step per snapshot, the GRU
equations spelled out, every layer propagated at every snapshot. The CNN takes the BEV as a plain
NCHW float tensor.
"""
from __future__ import annotations

import torch

from dgmrl_sumo.models.graph import normalized_adjacency


def reference_evolving_weight(layer, h: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """W_t = GRU(Z_t, W_{t-1}) step by step: h (B, T, N, in), mask (B, T, N) bool -> (B, T, in, out)."""
    b, steps, _, i = h.shape
    w = layer.w0.expand(b, i, layer.out_dim)
    out = []
    for t in range(steps):
        z = h[:, t].transpose(-1, -2) @ layer.pool(h[:, t], mask[:, t])
        i_r, i_z, i_n = (z @ layer.weight_ih.t() + layer.bias_ih).chunk(3, dim=-1)
        h_r, h_z, h_n = (w @ layer.weight_hh.t() + layer.bias_hh).chunk(3, dim=-1)
        r, u = torch.sigmoid(i_r + h_r), torch.sigmoid(i_z + h_z)
        n = torch.tanh(i_n + r * h_n)
        w = (1 - u) * n + u * w
        out.append(w)
    return torch.stack(out, dim=1)


def reference_stc_dgnn(net, x, adj, mask, return_weights: bool = False):
    """STCDGNN.forward's contract: last-snapshot node embeddings (B, N, hidden) [, weights (B, T, in, out)]."""
    m = mask > 0.5
    h = torch.where(m[..., None], x.float(), 0.0)
    a_norm = normalized_adjacency(adj.float(), m)
    weights = []
    for layer in net.weights:
        w = reference_evolving_weight(layer, h, m)
        weights.append(w)
        h = torch.relu(a_norm @ h @ w)
    return (h[:, -1], weights) if return_weights else h[:, -1]


def reference_bev_cnn(cnn, bev: torch.Tensor) -> torch.Tensor:
    """BevCNN.forward on the NCHW float image."""
    x = cnn.convs(bev.float() / 255.0).mean(dim=(2, 3))
    return torch.relu(cnn.fc(x))


def use_reference(encoder) -> None:
    """Make a SceneEncoder (in place) run the reference STC-DGNN and CNN forwards (after any deepcopy:
    the swapped forwards refer to these very modules)."""
    graph, cnn = encoder.graph, encoder.cnn
    if graph is not None and type(graph).__name__ == "STCDGNN":
        graph.forward = lambda *args, **kw: reference_stc_dgnn(graph, *args, **kw)
    if cnn is not None:
        cnn.forward = lambda bev: reference_bev_cnn(cnn, bev)
