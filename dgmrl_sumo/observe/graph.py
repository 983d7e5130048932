"""Interaction graph snapshot around the ego (paper IV-A, eq. 2: a_ij = exp(-d_ij / tau))."""

from __future__ import annotations

import math

import numpy as np

FEATURES = ("forward", "left", "speed", "cos_rel_heading", "sin_rel_heading", "is_ego",
            "distance", "accel")
N_FEATURES = len(FEATURES)


class GraphBuilder:
    """Builds one graph snapshot: node 0 is the ego, then up to n_nodes - 1 other vehicles
    within `radius` metres of the ego's centre, nearest first; the rest is zero padding.

    States are (x, y, heading, speed, accel): centre position [m], heading [rad, counter-
    clockwise from +x], speed [m/s], acceleration [m/s^2]. Node features, all clipped to [0, 1]:
      0 forward offset in the ego frame (dx / radius + 1) / 2
      1 left offset in the ego frame    (dy / radius + 1) / 2
      2 speed / max_speed
      3 (cos(heading - ego heading) + 1) / 2
      4 (sin(heading - ego heading) + 1) / 2
      5 1 for the ego, 0 otherwise
      6 centre distance to the ego / radius
      7 (accel / max_accel + 1) / 2
    Adjacency a_ij = exp(-d_ij / tau) between real nodes i != j (centre distance), 0 on the
    diagonal and for padding. Mask: 1 real node, 0 padding.
    """

    def __init__(self, n_nodes: int = 10, radius: float = 40.0, tau: float = 10.0,
                 max_speed: float = 15.0, max_accel: float = 9.0):
        if n_nodes < 1:
            raise ValueError("n_nodes must be >= 1")
        self.n_nodes = int(n_nodes)
        self.radius = float(radius)
        self.tau = float(tau)
        self.max_speed = float(max_speed)
        self.max_accel = float(max_accel)
        self.n_features = N_FEATURES
        # per-column affine maps of the raw values (forward, left, speed, cos, sin, flag, dist,
        # accel) into [0, 1]: feature = raw * scale + shift
        self._scale = np.array([0.5 / radius, 0.5 / radius, 1.0 / max_speed, 0.5, 0.5, 1.0,
                                1.0 / radius, 0.5 / max_accel])
        self._shift = np.array([0.5, 0.5, 0.0, 0.5, 0.5, 0.0, 0.0, 0.5])

    def snapshot(self, ego_state, others=None, out=None):
        """(features (N, 8) float32, adjacency (N, N) float32, mask (N,) float32).

        With out = (features, adjacency, mask) arrays of those shapes, they are filled in place
        and returned.
        """
        nmax = self.n_nodes
        if out is None:
            feats = np.empty((nmax, N_FEATURES), dtype=np.float32)
            adj = np.empty((nmax, nmax), dtype=np.float32)
            mask = np.empty(nmax, dtype=np.float32)
        else:
            feats, adj, mask = out
        ego = np.asarray(ego_state, dtype=np.float64)[:5]
        eh = float(ego[2])
        if others is not None and len(others) and nmax > 1:
            oth = np.asarray(others, dtype=np.float64)
            if oth.ndim != 2:
                oth = oth.reshape(-1, 5)
            rel = oth[:, :2] - ego[:2]  # (M, 2) C-contiguous: viewed as complex x + iy
            z = rel.view(np.complex128)[:, 0]
            d = np.abs(z)
            order = np.argsort(d, kind="stable")[:nmax - 1]
            order = order[d[order] <= self.radius]
            n = len(order) + 1
            nodes = np.concatenate((ego[None], oth[order]))
            zn = np.zeros(n, dtype=np.complex128)
            zn[1:] = z[order]
        else:
            n = 1
            nodes = ego[None]
            zn = np.zeros(1, dtype=np.complex128)
        raw = np.empty((n, N_FEATURES))
        # ego-frame offsets: rotate x + iy by -heading -> forward + i * left
        np.multiply(zn, complex(math.cos(eh), -math.sin(eh)), out=raw[:, 0:2].view(np.complex128)[:, 0])
        raw[:, 2] = nodes[:, 3]
        rh = nodes[:, 2] - eh
        np.cos(rh, out=raw[:, 3])
        np.sin(rh, out=raw[:, 4])
        raw[:, 5] = 0.0
        raw[0, 5] = 1.0
        dist = np.abs(zn[:, None] - zn[None, :])  # (n, n) centre distances
        raw[:, 6] = dist[0]
        raw[:, 7] = nodes[:, 4]
        raw *= self._scale
        f = feats[:n]
        np.add(raw, self._shift, out=f, casting="same_kind")
        np.maximum(f, 0.0, out=f)  # (np.clip costs 3x more on arrays this small)
        np.minimum(f, 1.0, out=f)
        feats[n:] = 0.0
        if n < nmax:
            adj.fill(0.0)
        dist *= -1.0 / self.tau
        np.exp(dist, out=adj[:n, :n], casting="same_kind")
        adj.flat[::nmax + 1] = 0.0  # no self-loops (the GCN adds its own)
        mask[:n] = 1.0
        mask[n:] = 0.0
        return feats, adj, mask
