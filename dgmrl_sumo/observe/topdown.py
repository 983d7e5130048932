"""Whole-network top-down RGB picture (north up) for videos and GIFs."""

from __future__ import annotations

import math

import numpy as np
from PIL import Image, ImageDraw

from dgmrl_sumo.observe.road import RoadLayer, rasterise

_ROAD_CACHE: dict[tuple, tuple[Image.Image, float, RoadLayer]] = {}
_MAX_CACHED = 16


def _road_image(layer: RoadLayer, m_per_px: float, max_side_px: int) -> tuple[Image.Image, float]:
    """RGB road picture of the layer's extent at m_per_px (coarsened so that no side exceeds
    max_side_px) and the resolution used. Cached: treat the image as read-only."""
    key = (id(layer), layer.sha256, float(m_per_px), int(max_side_px))
    hit = _ROAD_CACHE.get(key)
    if hit is not None and hit[2] is layer:
        return hit[0], hit[1]
    x0, y0, x1, y1 = layer.bounds
    m = max(float(m_per_px), (x1 - x0) / max_side_px, (y1 - y0) / max_side_px)
    w = min(max_side_px, max(1, int(math.ceil((x1 - x0) / m - 1e-9))))
    h = min(max_side_px, max(1, int(math.ceil((y1 - y0) / m - 1e-9))))
    mask = rasterise(layer.quads, layer.junctions, x0, y1, m, (h, w))
    rgb = np.zeros((h, w, 3), dtype=np.uint8)
    rgb[mask > 0] = 128
    img = Image.fromarray(rgb, "RGB")
    if len(_ROAD_CACHE) >= _MAX_CACHED:
        _ROAD_CACHE.clear()
    _ROAD_CACHE[key] = (img, m, layer)
    return img, m


def _corners(poses: np.ndarray) -> np.ndarray:
    """(M, 4, 2) world corners of rectangles given as (x, y, heading, length, width) centres."""
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    hl, hw = poses[:, 3] / 2, poses[:, 4] / 2
    f = np.stack([c, s], axis=1)  # forward unit vector
    lft = np.stack([-s, c], axis=1)
    signs = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]], dtype=float)
    return (poses[:, None, :2] + signs[None, :, :1] * (hl[:, None, None] * f[:, None, :])
            + signs[None, :, 1:] * (hw[:, None, None] * lft[:, None, :]))


def render_topdown(road_layer: RoadLayer, ego_pose=None, others=None, route_shape=None,
                   m_per_px: float = 0.25, max_side_px: int = 800,
                   route_color=(0, 160, 255)) -> np.ndarray:
    """RGB uint8 (H, W, 3) of the whole network, north up, covering road_layer.bounds.

    Road (128,128,128) on black, the ego's route as a polyline (route_shape: (K, 2) world
    points, e.g. the concatenated lane shapes of the route), others white, ego red; poses are
    (x, y, heading, length, width) of vehicle centres. Resolution m_per_px, coarsened if a side
    would exceed max_side_px.
    """
    base, m = _road_image(road_layer, m_per_px, max_side_px)
    img = base.copy()
    draw = ImageDraw.Draw(img)
    x0, y1 = road_layer.x_min, road_layer.y_max

    def to_px(pts: np.ndarray) -> list[tuple[float, float]]:
        pts = np.asarray(pts, dtype=float).reshape(-1, 2)
        return list(zip(((pts[:, 0] - x0) / m - 0.5).tolist(),
                        ((y1 - pts[:, 1]) / m - 0.5).tolist()))

    if route_shape is not None and len(route_shape) >= 2:
        lw = max(1, int(round(1.0 / m)))  # about 1 m wide
        draw.line(to_px(route_shape), fill=tuple(route_color), width=lw, joint="curve")
    if others is not None and len(others):
        for quad in _corners(np.asarray(others, dtype=float).reshape(-1, 5)):
            draw.polygon(to_px(quad), fill=(255, 255, 255))
    if ego_pose is not None:
        quad = _corners(np.asarray(ego_pose, dtype=float).reshape(1, 5))[0]
        draw.polygon(to_px(quad), fill=(255, 0, 0))
    return np.asarray(img, dtype=np.uint8).copy()
