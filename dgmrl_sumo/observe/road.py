"""Static road layer: every lane (internal junction lanes included) and junction shape of a SUMO
.net.xml rasterised once into a world grid.

Grid convention (shared by the BEV and the top-down renderer):
    pixel (row r, col c) covers the square whose centre is the world point
        x = x_min + (c + 0.5) * m_per_px,   y = y_max - (r + 0.5) * m_per_px,
    i.e. row 0 is the northern edge and columns grow eastwards.
"""

from __future__ import annotations

import hashlib
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.files import atomic_file

_FORMAT_VERSION = 1
_DEFAULT_LANE_WIDTH = 3.2  # SUMO's default when a lane has no width attribute
# Lanes that only these classes may use are not drawn as road (sidewalks, bike lanes).
_NON_ROAD_CLASSES = {"pedestrian", "bicycle"}

_MEMORY_CACHE: dict[tuple, RoadLayer] = {}


@dataclass(frozen=True, eq=False)
class RoadLayer:
    """A rasterised road layer (treat as immutable; the arrays are read-only).

    mask: uint8 (H, W), 1 = road, 0 = background. x_min/y_max: world coordinates of the grid's
    north-west corner. quads: float64 (Q, 4, 2) convex lane pieces in world metres; junctions:
    list of (k, 2) junction outlines. Both are kept so other resolutions can be rasterised.
    """

    mask: np.ndarray
    x_min: float
    y_max: float
    m_per_px: float
    quads: np.ndarray
    junctions: list[np.ndarray] = field(default_factory=list)
    sha256: str = ""

    @property
    def shape(self) -> tuple[int, int]:
        return self.mask.shape

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of the grid in world metres."""
        h, w = self.mask.shape
        return (self.x_min, self.y_max - h * self.m_per_px, self.x_min + w * self.m_per_px,
                self.y_max)

    def world_to_px(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Grid (row, col) of the pixel containing world point(s) (ints; may be off the grid)."""
        col = np.floor((np.asarray(x, dtype=float) - self.x_min) / self.m_per_px).astype(np.intp)
        row = np.floor((self.y_max - np.asarray(y, dtype=float)) / self.m_per_px).astype(np.intp)
        return row, col

    def is_road(self, x, y) -> np.ndarray:
        """True where world point(s) (x, y) fall on a road pixel; False outside the grid."""
        row, col = self.world_to_px(x, y)
        h, w = self.mask.shape
        inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
        out = np.zeros(np.shape(row), dtype=bool)
        out[inside] = self.mask[row[inside], col[inside]] > 0
        return out

    @classmethod
    def from_net(cls, net_path, m_per_px: float = 0.4, margin_m: float = 10.0,
                 disk_cache: bool = True) -> RoadLayer:
        """Rasterise (or fetch from cache) the road layer of a SUMO .net.xml.

        Cached in-process by (sha256 of the file's bytes, m_per_px, margin_m) and, with
        disk_cache, as an .npz under $DGMRL_CACHE or ~/.cache/dgmrl_sumo (written atomically).
        """
        path = Path(net_path)
        try:
            data = path.read_bytes()
        except OSError as e:
            raise UserInputError(f"{path}: cannot read net file ({e.strerror or e})") from None
        if m_per_px <= 0:
            raise UserInputError(f"m_per_px: must be > 0, got {m_per_px}")
        sha = hashlib.sha256(data).hexdigest()
        key = (sha, float(m_per_px), float(margin_m))
        layer = _MEMORY_CACHE.get(key)
        if layer is not None:
            return layer
        cache_file = _cache_path(key) if disk_cache else None
        if cache_file is not None:
            layer = _load_cached(cache_file, sha)
        if layer is None:
            quads, junctions = parse_net_shapes(data, str(path))
            layer = _build(quads, junctions, m_per_px, margin_m, sha)
            if cache_file is not None:
                _save_cached(cache_file, layer)
        _MEMORY_CACHE[key] = layer
        return layer


def clear_memory_cache() -> None:
    """Forget the in-process road layers (tests, long-lived tools)."""
    _MEMORY_CACHE.clear()


# ----------------------------------------------------------------------------------- parsing

def _parse_shape(text: str, where: str) -> np.ndarray:
    try:
        if text.count(",") == len(text.split()):  # plain "x,y x,y ..." (the usual case)
            pts = np.array(text.replace(",", " ").split(), dtype=float).reshape(-1, 2)
        else:  # "x,y,z" points
            pts = np.array([[float(v) for v in p.split(",")[:2]] for p in text.split()])
    except ValueError:
        raise UserInputError(f"{where}: malformed shape '{text[:60]}'") from None
    if pts.ndim != 2 or pts.shape[1] != 2 or not np.all(np.isfinite(pts)):
        raise UserInputError(f"{where}: malformed shape '{text[:60]}'")
    return pts


def lanes_quads(shapes: list[np.ndarray], widths) -> np.ndarray:
    """Convex pieces covering lanes (centre-line shapes with widths), all lanes at once: one
    rectangle per segment plus one quad at each interior vertex that fills the gap between
    consecutive segments (bevel join). Returns (Q, 4, 2) world coordinates."""
    if not shapes:
        return np.empty((0, 4, 2))
    pts = np.concatenate(shapes, axis=0)
    lane = np.repeat(np.arange(len(shapes)), [len(sh) for sh in shapes])
    d = pts[1:] - pts[:-1]
    seg_len = np.hypot(d[:, 0], d[:, 1])
    keep = (lane[1:] == lane[:-1]) & (seg_len > 1e-6)  # skip lane breaks, zero-length pieces
    p0, p1, d, seg_len = pts[:-1][keep], pts[1:][keep], d[keep], seg_len[keep]
    seg_lane = lane[:-1][keep]
    half = 0.5 * np.asarray(widths, dtype=float)[seg_lane]
    off = np.stack([-d[:, 1], d[:, 0]], axis=1) * (half / seg_len)[:, None]
    segs = np.stack([p0 + off, p1 + off, p1 - off, p0 - off], axis=1)
    # consecutive kept segments of one lane meet at the start point of the second one
    nxt = seg_lane[1:] == seg_lane[:-1]
    v, o0, o1 = p0[1:][nxt], off[:-1][nxt], off[1:][nxt]
    # points on a circle at angles a0, a1, a0+pi, a1+pi: convex, covers both bevel wedges
    joins = np.stack([v + o0, v + o1, v - o0, v - o1], axis=1)
    return np.concatenate([segs, joins], axis=0)


def lane_quads(shape: np.ndarray, width: float) -> np.ndarray:
    """lanes_quads for a single lane."""
    return lanes_quads([np.asarray(shape, dtype=float)], [width])


def _is_road_lane(lane: ET.Element) -> bool:
    allow = lane.get("allow")
    if allow is not None:
        classes = set(allow.split())
        return bool(classes) and not classes <= _NON_ROAD_CLASSES
    return True


def parse_net_shapes(data: bytes, where: str = "net") -> tuple[np.ndarray, list[np.ndarray]]:
    """Lane quads (Q,4,2) and junction outlines of a .net.xml given as bytes.

    Entities are never resolved: a file with a DOCTYPE/ENTITY declaration is refused.
    """
    head = data[:200_000]
    if b"<!ENTITY" in head or b"<!DOCTYPE" in head:
        raise UserInputError(f"{where}: DOCTYPE/ENTITY declarations are not allowed in net files")
    try:
        root = ET.fromstring(data)
    except ET.ParseError as e:
        raise UserInputError(f"{where}: not valid XML ({e})") from None
    if root.tag != "net":
        raise UserInputError(f"{where}: root element is <{root.tag}>, expected <net>")
    shapes, widths = [], []
    for edge in root.iter("edge"):
        if edge.get("function") in ("walkingarea", "crossing"):
            continue
        for lane in edge.iter("lane"):
            lane_id = lane.get("id", "?")
            text = lane.get("shape")
            if not text:
                raise UserInputError(f"{where}: lane '{lane_id}' has no shape")
            if not _is_road_lane(lane):
                continue
            try:
                width = float(lane.get("width", _DEFAULT_LANE_WIDTH))
            except ValueError:
                raise UserInputError(f"{where}: lane '{lane_id}' has a non-numeric width") from None
            shape = _parse_shape(text, f"{where}: lane '{lane_id}'")
            if len(shape) >= 2 and width > 0:
                shapes.append(shape)
                widths.append(width)
    quads = lanes_quads(shapes, widths)
    if not len(quads):
        raise UserInputError(f"{where}: the net has no drivable lanes")
    junctions = []
    for junc in root.iter("junction"):
        text = junc.get("shape")
        if junc.get("type") == "internal" or not text:
            continue
        shape = _parse_shape(text, f"{where}: junction '{junc.get('id', '?')}'")
        if len(shape) >= 3:
            junctions.append(shape)
    return quads, junctions


# ------------------------------------------------------------------------------ rasterising

def rasterise(quads: np.ndarray, junctions: list[np.ndarray], x_min: float, y_max: float,
              m_per_px: float, shape_hw: tuple[int, int]) -> np.ndarray:
    """Fill lane quads and junction polygons into a uint8 (H, W) mask (1 = road)."""
    h, w = shape_hw
    img = Image.new("L", (w, h), 0)
    draw = ImageDraw.Draw(img)
    # PIL puts integer coordinates on pixel centres; our pixel c has its centre at
    # x_min + (c + 0.5) * m, hence the -0.5.
    q = np.empty_like(quads)
    q[..., 0] = (quads[..., 0] - x_min) / m_per_px - 0.5
    q[..., 1] = (y_max - quads[..., 1]) / m_per_px - 0.5
    for poly in q.tolist():
        draw.polygon([tuple(p) for p in poly], fill=1)
    for j in junctions:
        jc = np.empty_like(j)
        jc[:, 0] = (j[:, 0] - x_min) / m_per_px - 0.5
        jc[:, 1] = (y_max - j[:, 1]) / m_per_px - 0.5
        draw.polygon([tuple(p) for p in jc.tolist()], fill=1)
    return np.asarray(img, dtype=np.uint8).copy()


def _build(quads, junctions, m_per_px, margin_m, sha) -> RoadLayer:
    allpts = np.concatenate([quads.reshape(-1, 2)] + junctions, axis=0)
    lo = allpts.min(axis=0) - margin_m
    hi = allpts.max(axis=0) + margin_m
    w = int(np.ceil((hi[0] - lo[0]) / m_per_px))
    h = int(np.ceil((hi[1] - lo[1]) / m_per_px))
    x_min, y_max = float(lo[0]), float(hi[1])
    mask = rasterise(quads, junctions, x_min, y_max, m_per_px, (h, w))
    return _freeze(RoadLayer(mask, x_min, y_max, float(m_per_px), quads, junctions, sha))


def _freeze(layer: RoadLayer) -> RoadLayer:
    layer.mask.flags.writeable = False
    layer.quads.flags.writeable = False
    for j in layer.junctions:
        j.flags.writeable = False
    return layer


# ----------------------------------------------------------------------------------- caching

def cache_dir() -> Path:
    """$DGMRL_CACHE if set, else ~/.cache/dgmrl_sumo."""
    env = os.environ.get("DGMRL_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "dgmrl_sumo"


def _cache_path(key) -> Path:
    sha, mpp, margin = key
    return cache_dir() / f"road_v{_FORMAT_VERSION}_{sha}_{mpp:g}_{margin:g}.npz"


def _load_cached(path: Path, sha: str) -> RoadLayer | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["sha256"]) != sha:
                return None
            offs = z["junction_offsets"]
            jpts = z["junction_points"]
            junctions = [jpts[a:b].copy() for a, b in zip(offs[:-1], offs[1:])]
            return _freeze(RoadLayer(z["mask"].astype(np.uint8), float(z["x_min"]),
                                     float(z["y_max"]), float(z["m_per_px"]),
                                     z["quads"].astype(float), junctions, sha))
    except (OSError, KeyError, ValueError, EOFError):
        return None  # missing or damaged cache: rebuild


def _save_cached(path: Path, layer: RoadLayer) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        lens = [len(j) for j in layer.junctions]
        offs = np.concatenate([[0], np.cumsum(lens)]).astype(np.int64)
        jpts = np.concatenate(layer.junctions, axis=0) if layer.junctions else np.empty((0, 2))
        with atomic_file(path) as f:
            np.savez(f, mask=layer.mask, x_min=layer.x_min, y_max=layer.y_max, m_per_px=layer.m_per_px,
                     quads=layer.quads, junction_points=jpts, junction_offsets=offs,
                     sha256=np.array(layer.sha256))
    except OSError:
        pass  # a read-only or full cache dir must not break the env
