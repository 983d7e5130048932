"""Graph encoders over the 7-snapshot vehicle graph: STC-DGNN, static GCN, GCN + GRU.

Every encoder takes node features x (B, T, N, F), weighted adjacency (B, T, N, N) and a node
mask (B, T, N) (1 = real vehicle) and returns the node embeddings of the last snapshot,
(B, N, hidden). Padded nodes are zeroed on input, get no self loop and no edges, so they
never influence real nodes, and their output embedding is exactly 0.
"""

from __future__ import annotations

import math

import torch
from torch import nn


def normalized_adjacency(adj: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """D^-1/2 (A + I) D^-1/2 restricted to real nodes.

    adj (..., N, N) weighted adjacency; its diagonal is ignored (self loops have weight 1).
    mask (..., N) bool. Rows and columns of padded nodes are all zero, whatever adj holds there.
    """
    n = adj.shape[-1]
    eye = torch.eye(n, dtype=torch.bool, device=adj.device)
    pair = mask[..., :, None] & mask[..., None, :]
    a = torch.where(pair & ~eye, adj, 0.0) + torch.where(pair & eye, 1.0, 0.0)
    deg = a.sum(-1)
    d = torch.where(deg > 0, deg.clamp_min(1e-12).rsqrt(), 0.0)
    return d[..., :, None] * a * d[..., None, :]


def gcn_layer(a_norm: torch.Tensor, h: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """relu(A_norm H W); w is (in, out) shared or (..., in, out) per sample (broadcast matmul)."""
    return torch.relu(a_norm @ (h @ w))


def masked_mean(h: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean of node embeddings h (B, N, D) over real nodes (mask (B, N) bool); 0 if none."""
    m = mask.to(h.dtype)[..., None]
    return (h * m).sum(-2) / m.sum(-2).clamp_min(1.0)


def graph_readout(h: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Concatenation of the ego embedding (node 0) and the masked mean: (B, 2 D)."""
    return torch.cat([h[:, 0], masked_mean(h, mask)], dim=-1)


def _prepare(x: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    mask_b = mask > 0.5
    return torch.where(mask_b[..., None], x.float(), 0.0), mask_b


class EvolvingWeight(nn.Module):
    """One layer's GCN weight evolved by a GRU (EvolveGCN-H style, paper eq. 3).

    W_t = GRU(input=Z_t, hidden=W_{t-1}), with W_0 a trained parameter and the rows of W
    (in_dim of them, each of length out_dim) acting as the GRU batch; the GRU is the standard
    one (torch.nn.GRU equations). Z_t (in, out) summarises the current node embeddings
    H_t (N, in) by learned-query attention pooling: Z_t = H_t^T P_t,
    P_t = softmax over real nodes of (H_t Q / sqrt(in)), Q (in, out) trained. Column j of Z_t
    is a weighted mean of the real nodes' embeddings, so Z_t is invariant to node order and
    ignores padding.
    """

    def __init__(self, in_dim: int, out_dim: int) -> None:
        super().__init__()
        self.w0 = nn.Parameter(torch.empty(in_dim, out_dim))
        self.query = nn.Parameter(torch.empty(in_dim, out_dim))
        nn.init.xavier_uniform_(self.w0)
        nn.init.xavier_uniform_(self.query)
        # GRU parameters in torch.nn.GRU layout: gates (r, z, n) stacked along dim 0.
        bound = 1.0 / math.sqrt(out_dim)
        self.weight_ih = nn.Parameter(torch.empty(3 * out_dim, out_dim).uniform_(-bound, bound))
        self.weight_hh = nn.Parameter(torch.empty(3 * out_dim, out_dim).uniform_(-bound, bound))
        self.bias_ih = nn.Parameter(torch.empty(3 * out_dim).uniform_(-bound, bound))
        self.bias_hh = nn.Parameter(torch.empty(3 * out_dim).uniform_(-bound, bound))
        self.scale = 1.0 / math.sqrt(in_dim)
        self.out_dim = out_dim

    def pool(self, h: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Attention weights P (..., N, out) over the real nodes of h (..., N, in)."""
        scores = (h @ self.query) * self.scale
        # -1e9 rather than -inf: a graph with no real node gives zeros instead of NaN.
        scores = scores.masked_fill(~mask[..., None], -1e9)
        return torch.softmax(scores, dim=-2) * mask[..., None].to(h.dtype)

    def summarize(self, h: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """The GRU input Z = H^T P (..., in, out)."""
        return h.transpose(-1, -2) @ self.pool(h, mask)

    def forward(self, h_seq: torch.Tensor, mask_seq: torch.Tensor) -> torch.Tensor:
        """h_seq (B, T, N, in), mask_seq (B, T, N) -> per-sample weights W_1..W_T (B, T, in, out)."""
        b, _, _, i = h_seq.shape
        o = self.out_dim
        # The GRU input projection Z_t W_ih^T is computed as H_t^T (P_t W_ih^T): equal, and
        # cheaper while N < in; adding it inside baddbmm saves a pass over the gates.
        # Gates are kept as separate tensors (split once, outside the loop) and the updates
        # use addcmul / lerp: on CPU this runs ~1.5x faster than slicing one (.., 3 out) tensor
        # per step, whose backward zero-fills or concatenates full-size gradients.
        pw = self.pool(h_seq, mask_seq) @ self.weight_ih.t()  # (B, T, N, 3 out)
        pw_r, pw_z, pw_n = (p.unbind(1) for p in pw.split(o, dim=-1))
        ht = h_seq.transpose(-1, -2).unbind(1)  # T x (B, in, N)
        w_hr, w_hz, w_hn = self.weight_hh.split(o)
        b_r, b_z, _ = (self.bias_ih + self.bias_hh).split(o)
        b_in, b_hn = self.bias_ih[2 * o :], self.bias_hh[2 * o :]
        w = self.w0.expand(b, i, o)
        out = []
        for t in range(len(ht)):
            flat = w.reshape(b * i, o)
            r = torch.sigmoid(torch.baddbmm(torch.addmm(b_r, flat, w_hr.t()).view(b, i, o), ht[t], pw_r[t]))
            z = torch.sigmoid(torch.baddbmm(torch.addmm(b_z, flat, w_hz.t()).view(b, i, o), ht[t], pw_z[t]))
            gh_n = torch.addmm(b_hn, flat, w_hn.t()).view(b, i, o)
            n = torch.tanh(torch.addcmul(torch.baddbmm(b_in, ht[t], pw_n[t]), r, gh_n))
            w = torch.lerp(n, w, z)  # (1 - z) * n + z * w
            out.append(w)
        return torch.stack(out, dim=1)


class STCDGNN(nn.Module):
    """Spatial-temporal-coupled dynamic GNN (paper eqs. 3-4).

    Each of the layers has an evolving weight (see EvolvingWeight). At snapshot t, layer l
    computes W_t^l from W_{t-1}^l and H_t^l, then H_t^{l+1} = relu(A_norm_t H_t^l W_t^l),
    H_t^0 = X_t. Only the last snapshot's output embeddings are returned; the last layer is
    therefore only propagated at the last snapshot (its earlier outputs feed nothing).
    """

    def __init__(self, in_dim: int, hidden: int, layers: int = 2) -> None:
        super().__init__()
        dims = [in_dim] + [hidden] * layers
        self.weights = nn.ModuleList(EvolvingWeight(a, b) for a, b in zip(dims[:-1], dims[1:]))
        self.out_dim = hidden

    def forward(
        self,
        x: torch.Tensor,
        adj: torch.Tensor,
        mask: torch.Tensor,
        return_weights: bool = False,
    ) -> torch.Tensor | tuple[torch.Tensor, list[torch.Tensor]]:
        """Node embeddings of the last snapshot (B, N, hidden).

        With return_weights, also the evolved weights of each layer, each (B, T, in, out).
        """
        h, mask_b = _prepare(x, mask)
        a_norm = normalized_adjacency(adj.float(), mask_b)
        evolved = []
        last = len(self.weights) - 1
        for depth, layer in enumerate(self.weights):
            w = layer(h, mask_b)
            evolved.append(w)
            if depth < last:
                h = gcn_layer(a_norm, h, w)
            else:
                h = gcn_layer(a_norm[:, -1], h[:, -1], w[:, -1])
        return (h, evolved) if return_weights else h


class StaticGCN(nn.Module):
    """Plain GCN with trained static weights (no bias), applied to the LAST snapshot only.

    The paper's "GCN" ablation: no temporal information at all.
    """

    def __init__(self, in_dim: int, hidden: int, layers: int = 2) -> None:
        super().__init__()
        dims = [in_dim] + [hidden] * layers
        self.weights = nn.ParameterList(
            nn.Parameter(nn.init.xavier_uniform_(torch.empty(a, b))) for a, b in zip(dims[:-1], dims[1:])
        )
        self.out_dim = hidden

    def embed(self, x: torch.Tensor, adj: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """GCN on graphs of any leading shape: x (..., N, F) -> (..., N, hidden)."""
        h, mask_b = _prepare(x, mask)
        a_norm = normalized_adjacency(adj.float(), mask_b)
        for w in self.weights:
            h = gcn_layer(a_norm, h, w)
        return h

    def forward(self, x: torch.Tensor, adj: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Node embeddings (B, N, hidden) of the last snapshot."""
        return self.embed(x[:, -1], adj[:, -1], mask[:, -1])


class GCNGRU(nn.Module):
    """Static GCN on every snapshot, then a GRU over time per node slot (the "GCN+GRU" ablation).

    Node slot i is assumed to be the same vehicle in all snapshots (a slot that is empty at
    some step sees a zero embedding there). Output: the GRU's last output per node, zeroed for
    nodes that are padding in the last snapshot.
    """

    def __init__(self, in_dim: int, hidden: int, layers: int = 2) -> None:
        super().__init__()
        self.gcn = StaticGCN(in_dim, hidden, layers)
        self.gru = nn.GRU(hidden, hidden, batch_first=True)
        self.out_dim = hidden

    def forward(self, x: torch.Tensor, adj: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        h = self.gcn.embed(x, adj, mask)  # (B, T, N, H)
        b, t_len, n, d = h.shape
        seq = h.permute(0, 2, 1, 3).reshape(b * n, t_len, d)
        out, _ = self.gru(seq)
        out = out[:, -1].view(b, n, d)
        return out * (mask[:, -1] > 0.5).to(out.dtype)[..., None]


def make_graph_encoder(kind: str, in_dim: int, hidden: int, layers: int) -> nn.Module:
    """The graph encoder named by EncoderConfig.graph_encoder."""
    classes = {"stc_dgnn": STCDGNN, "gcn": StaticGCN, "gcn_gru": GCNGRU}
    return classes[kind](in_dim, hidden, layers)
