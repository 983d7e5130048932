"""Ego-centred, ego-rotated bird's-eye view (paper IV-C.1: 80x80 RGB, 0.4 m/px, 32 m x 32 m).

Image convention (size S = 80, c = S // 2 = 40):
    BEV pixel (row r, col k) shows the point at forward = (c - r) * m_per_px and
    left = (c - k) * m_per_px metres in the ego frame (ego centre, ego heading).
So the ego centre lies on the centre of pixel (40, 40); the ego points up (towards row 0), its
left is image left. Rows 0..79 span forward +16.0 .. -15.6 m, cols 0..79 left +16.0 .. -15.6 m.
A pixel is painted as a vehicle when its centre lies inside the vehicle's rectangle (closed).
Colours: road (128,128,128), background (0,0,0), others (255,255,255), ego (255,0,0) on top.
"""

from __future__ import annotations

import math

import numpy as np

from dgmrl_sumo.observe.road import RoadLayer

ROAD_GRAY = 128


class BevRenderer:
    """Renders (3, S, S) uint8 BEV frames around the ego from a RoadLayer.

    frame(ego_pose, others): ego_pose = (x, y, heading, length, width) of the ego's CENTRE,
    heading in radians counter-clockwise from +x; others = float array (M, 5) likewise.
    """

    def __init__(self, road_layer: RoadLayer, size_px: int = 80, m_per_px: float = 0.4):
        self.layer = road_layer
        self.size = int(size_px)
        self.m = float(m_per_px)
        self.c = self.size // 2
        s, c = self.size, self.c
        ratio = self.m / road_layer.m_per_px
        # zero padding around the road grid so that every BEV pixel of an ego standing anywhere
        # on the grid samples inside the padded array without bounds checks
        half_diag = (s / 2 + 1) * math.sqrt(2) * ratio
        self._pad = pad = int(math.ceil(half_diag)) + 2
        h, w = road_layer.mask.shape
        grid = np.zeros((h + 2 * pad, w + 2 * pad), dtype=np.uint8)
        grid[pad:pad + h, pad:pad + w] = road_layer.mask * np.uint8(ROAD_GRAY)
        self._grid = grid.ravel()
        self._gw = w + 2 * pad
        self._gh = h + 2 * pad
        self._h, self._w = h, w
        # BEV pixel centres in the ego frame, in road-grid pixels: rows (forward, left, 1)
        rr, kk = np.meshgrid(np.arange(s), np.arange(s), indexing="ij")
        # float32 flat indices are exact below 2**24 pixels (a 1.6 km square at 0.4 m/px)
        fdt = np.float32 if self._gw * self._gh < 2**24 else np.float64
        self._fl1 = np.stack([(c - rr).ravel() * ratio, (c - kk).ravel() * ratio,
                              np.ones(s * s)]).astype(fdt)
        self._rot = np.empty((2, 3), dtype=fdt)
        self._uv = np.empty((2, s * s), dtype=fdt)
        self._w2 = np.array([1.0, self._gw], dtype=fdt)
        self._flatf = np.empty(s * s, dtype=fdt)
        self._idx = np.empty(s * s, dtype=np.intp)
        self._windows: dict[int, np.ndarray] = {}
        self._rm = np.empty((3, 2))  # world (x, y) -> BEV (row, col): linear part + offset
        self._nab2m = np.array([-2.0 * self.m, 2.0 * self.m])
        self._cpad = 0
        self._ensure_canvas(25)

    # -- vehicle windows ------------------------------------------------------------------
    def _ensure_canvas(self, pad: int) -> None:
        """Vehicle canvas: the BEV plus a zero border of >= pad pixels, so that window pixels
        off the image need no bounds checks."""
        if pad <= self._cpad:
            return
        s = self.size
        p = max(pad, 2 * self._cpad)
        cw = s + 2 * p
        self._canvas2d = np.zeros((cw, cw), dtype=np.uint8)
        self._canvas = self._canvas2d.ravel()
        self._canvas_view = self._canvas2d[p:p + s, p:p + s]
        self._cpad, self._cw = p, cw
        self._cw1 = np.array([float(cw), 1.0])

    def _window(self, k: int) -> np.ndarray:
        """(3, (2k+1)^2) float32: offsets (DR, DC, 1) of a window's pixels from its centre."""
        win = self._windows.get(k)
        if win is None:
            d = np.arange(-k, k + 1, dtype=np.float64)
            dr, dc = np.meshgrid(d, d, indexing="ij")
            basis = np.stack([dr.ravel(), dc.ravel(), np.ones(dr.size)]).astype(np.float32)
            win = self._windows[k] = basis
        return win

    # -- rendering ------------------------------------------------------------------------
    def frame(self, ego_pose, others=None, out: np.ndarray | None = None) -> np.ndarray:
        """One BEV frame, uint8 (3, S, S). With out (uint8 (3, S, S), C-contiguous) it is
        filled in place and returned."""
        s, c, m = self.size, self.c, self.m
        ego = ego_pose.tolist() if isinstance(ego_pose, np.ndarray) else ego_pose
        ex, ey, eh, el, ew = (float(v) for v in ego[:5])
        if out is None:
            out = np.empty((3, s, s), dtype=np.uint8)
        flat = out.reshape(3, s * s)
        cos, sin = math.cos(eh), math.sin(eh)

        # road: one gather through the rotated pixel grid (nearest neighbour). uv = (col, row)
        # in the padded road grid = rot @ (forward, left, 1); floor; flat = row * gw + col.
        lay = self.layer
        inv = 1.0 / lay.m_per_px
        ue = (ex - lay.x_min) * inv
        ve = (lay.y_max - ey) * inv
        rot = self._rot
        rot[0, 0] = cos
        rot[0, 1] = -sin
        rot[0, 2] = ue + self._pad
        rot[1, 0] = -sin
        rot[1, 1] = -cos
        rot[1, 2] = ve + self._pad
        uv = self._uv
        np.matmul(rot, self._fl1, out=uv)
        if not (0.0 <= ue < self._w and 0.0 <= ve < self._h):
            # ego off the grid: clamp into the zero border
            np.clip(uv[0], 0.0, self._gw - 1, out=uv[0])
            np.clip(uv[1], 0.0, self._gh - 1, out=uv[1])
        np.floor(uv, out=uv)
        np.matmul(self._w2, uv, out=self._flatf)  # exact: integers below 2**24 (float32)
        idx = self._idx
        np.copyto(idx, self._flatf, casting="unsafe")
        self._grid.take(idx, out=flat[0], mode="clip")
        flat[1:] = flat[0]

        # other vehicles (white), each tested only inside a small window around its centre
        if others is not None and len(others):
            self._draw_others(np.asarray(others, dtype=np.float64), ex, ey, eh, cos, sin, out)

        # ego (red), axis-aligned in its own frame
        hl = int(math.floor(el * 0.5 / m + 1e-9))
        hw = int(math.floor(ew * 0.5 / m + 1e-9))
        r0, r1 = max(c - hl, 0), min(c + hl + 1, s)
        k0, k1 = max(c - hw, 0), min(c + hw + 1, s)
        out[0, r0:r1, k0:k1] = 255
        out[1:, r0:r1, k0:k1] = 0
        return out

    def _draw_others(self, oth, ex, ey, eh, cos, sin, out) -> None:
        s, m = self.size, self.m
        # continuous BEV (row, col) of each centre, minus the image's middle (s-1)/2:
        # row = c - forward / m, col = c - left / m
        rm = self._rm
        rm[0, 0] = -cos / m
        rm[1, 0] = -sin / m
        rm[0, 1] = sin / m
        rm[1, 1] = -cos / m
        shift = self.c - (s - 1) / 2
        rm[2, 0] = (ex * cos + ey * sin) / m + shift
        rm[2, 1] = (ey * cos - ex * sin) / m + shift
        rc = oth[:, :2] @ rm[:2]
        rc += rm[2]
        half = np.hypot(oth[:, 3], oth[:, 4]) * (0.5 / m)  # circumradius in BEV pixels
        arc = np.abs(rc)
        vis = np.maximum(arc[:, 0], arc[:, 1]) < half + s / 2
        n = int(np.count_nonzero(vis))  # (cheaper than vis.all() / vis.any() on a few elements)
        if n == 0:
            return
        if n < len(vis):
            ix = np.flatnonzero(vis)
            oth, rc, half = oth[ix], rc[ix], half[ix]
        rc += (s - 1) / 2
        k = int(max(half.tolist()) + 0.5)
        self._ensure_canvas(2 * k + 1)
        basis = self._window(k)
        r0c0 = np.rint(rc)
        nfrc = r0c0 - rc  # minus the sub-pixel offset of each centre
        cs = np.empty((n, 3))
        phi = oth[:, 2] - eh
        np.cos(phi, out=cs[:, 0])
        np.sin(phi, out=cs[:, 1])
        np.negative(cs[:, 0], out=cs[:, 2])
        nab = self._nab2m / np.maximum(oth[:, 3:5], 1e-3)  # (-m/(length/2), m/(width/2))
        # Rows of coef are affine functions of a window pixel's offset (DR, DC, 1):
        # block 0: u / (L/2) = -(cos*DR + sin*DC) * 2m/L + shift (sub-pixel offset),
        # block 1: v / (W/2) = (sin*DR - cos*DC) * 2m/W + shift, block 2: its canvas index.
        p, cw = self._cpad, self._cw
        coef = np.empty((3, n, 3))
        np.multiply(cs[:, 0:2], nab[:, :1], out=coef[0, :, :2])
        np.multiply(cs[:, 1:3], nab[:, 1:], out=coef[1, :, :2])
        np.multiply(coef[:2, :, 0], nfrc[:, 0], out=coef[:2, :, 2])
        coef[:2, :, 2] += coef[:2, :, 1] * nfrc[:, 1]
        coef[2, :, 0] = cw
        coef[2, :, 1] = 1.0
        np.matmul(r0c0, self._cw1, out=coef[2, :, 2])
        coef[2, :, 2] += p * cw + p
        uvw = np.matmul(coef.reshape(3 * n, 3).astype(np.float32), basis)
        uv = uvw[:2 * n]
        np.abs(uv, out=uv)
        idx = uvw[2 * n:]
        # pixels outside the rectangle go to canvas index 0, which lies in the hidden padding
        np.multiply(idx, np.maximum(uv[:n], uv[n:]) <= 1.0, out=idx)
        tgt = idx.astype(np.intp)  # exact: small integers in float32
        canvas = self._canvas
        canvas.fill(0)
        canvas[tgt] = 255
        np.bitwise_or(out, self._canvas_view, out=out)
