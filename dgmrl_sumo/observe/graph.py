"""Interaction graph snapshot around the ego (paper IV-A, eq. 2: a_ij = exp(-d_ij / tau))."""

from __future__ import annotations

import math

import numpy as np

FEATURES = ("forward", "left", "speed", "cos_rel_heading", "sin_rel_heading", "is_ego",
            "distance", "accel")
N_FEATURES = len(FEATURES)
SPEED_FEATURE = FEATURES.index("speed")
FEATURE_MAX_SPEED = 15.0  # m/s at speed feature 1


class GraphBuilder:
    """Builds one graph snapshot: node 0 is the ego, then up to n_nodes - 1 other vehicles
    within `radius` metres of the ego's centre (the nearest ones); the rest is zero padding.

    Slots: without vehicle ids the others fill slots 1, 2, ... nearest first. With `ids` (one per
    row of `others`) a vehicle keeps its slot from one snapshot to the next, so that recurrences over
    the 7-step history (GCN+GRU, the kinematic LSTM) follow each vehicle: a vehicle that leaves
    frees its slot, newcomers take the free slots nearest first. `reset_slots()` forgets every
    vehicle (the env calls it at each episode's start). Padding may then sit between real nodes.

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
                 max_speed: float = FEATURE_MAX_SPEED, max_accel: float = 9.0):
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
        self._slot_of: dict[str, int] = {}  # vehicle id -> slot, across the snapshots of an episode

    def slots(self) -> dict[str, int]:
        """{vehicle id: slot} of the last snapshot built with ids (the ego, slot 0, not included)."""
        return dict(self._slot_of)

    def reset_slots(self) -> None:
        """Forget the slot of every vehicle (start of an episode)."""
        self._slot_of = {}

    def _slots(self, ids: list[str]) -> np.ndarray:
        """Slots of the chosen vehicles (nearest first): kept where a vehicle had one, else the
        lowest free slot."""
        old = self._slot_of
        kept = {v: old[v] for v in ids if v in old}
        free = iter(sorted(set(range(1, self.n_nodes)) - set(kept.values())))
        self._slot_of = {v: kept[v] if v in kept else next(free) for v in ids}
        return np.array([0] + [self._slot_of[v] for v in ids], dtype=np.intp)

    def snapshot(self, ego_state, others=None, out=None, ids=None):
        """(features (N, 8) float32, adjacency (N, N) float32, mask (N,) float32).

        With out = (features, adjacency, mask) arrays of those shapes, they are filled in place
        and returned. `ids`: the vehicle id of each row of `others` (slot identity, see the class).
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
            chosen = [ids[i] for i in order] if ids is not None else None
            n = len(order) + 1
            nodes = np.concatenate((ego[None], oth[order]))
            zn = np.zeros(n, dtype=np.complex128)
            zn[1:] = z[order]
        else:
            n = 1
            nodes = ego[None]
            zn = np.zeros(1, dtype=np.complex128)
            chosen = []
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
        raw += self._shift
        np.maximum(raw, 0.0, out=raw)  # (np.clip costs 3x more on arrays this small)
        np.minimum(raw, 1.0, out=raw)
        dist *= -1.0 / self.tau
        np.exp(dist, out=dist)
        if ids is None:  # nearest first: the real nodes are slots 0 .. n - 1
            feats[:n] = raw
            feats[n:] = 0.0
            if n < nmax:
                adj.fill(0.0)
            adj[:n, :n] = dist
            mask[:n] = 1.0
            mask[n:] = 0.0
        else:
            slots = self._slots(chosen)
            feats.fill(0.0)
            feats[slots] = raw
            adj.fill(0.0)
            adj[np.ix_(slots, slots)] = dist
            mask.fill(0.0)
            mask[slots] = 1.0
        adj.flat[::nmax + 1] = 0.0  # no self-loops (the GCN adds its own)
        return feats, adj, mask
