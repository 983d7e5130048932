"""Observation builders: road raster + cache, BEV geometry and colours, graph snapshot, history,
top-down picture. Tiny nets are built with netconvert in a tmp dir."""

import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.observe import (
    BevRenderer,
    GraphBuilder,
    History,
    RoadLayer,
    clear_memory_cache,
    render_topdown,
    sumo_to_centre,
)
from dgmrl_sumo.observe.road import lane_quads, parse_net_shapes, rasterise

sumo = pytest.importorskip("sumo")
sumolib = pytest.importorskip("sumolib")
NETCONVERT = Path(sumo.SUMO_HOME) / "bin" / "netconvert"

RED, WHITE, GRAY, BLACK = (255, 0, 0), (255, 255, 255), (128, 128, 128), (0, 0, 0)


def make_net(folder: Path, name: str, nodes, edges, lane_width=3.2) -> Path:
    """nodes: {id: (x, y)}; edges: [(from, to, n_lanes)] (both directions are up to the caller)."""
    if not NETCONVERT.exists():
        pytest.skip("netconvert binary not found")
    folder.mkdir(parents=True, exist_ok=True)
    nod = folder / f"{name}.nod.xml"
    edg = folder / f"{name}.edg.xml"
    nod.write_text("<nodes>\n" + "".join(
        f'  <node id="{k}" x="{x}" y="{y}" type="priority"/>\n' for k, (x, y) in nodes.items())
        + "</nodes>\n")
    edg.write_text("<edges>\n" + "".join(
        f'  <edge id="{a}{b}" from="{a}" to="{b}" numLanes="{n}" speed="13.9" '
        f'width="{lane_width}"/>\n' for a, b, n in edges) + "</edges>\n")
    out = folder / f"{name}.net.xml"
    env = dict(os.environ, SUMO_HOME=str(sumo.SUMO_HOME))
    subprocess.run([str(NETCONVERT), "-n", str(nod), "-e", str(edg), "-o", str(out),
                    "--offset.disable-normalization", "true", "--no-warnings", "true"],
                   check=True, capture_output=True, env=env)
    return out


def both_ways(pairs, n=1):
    return [(a, b, n) for a, b in pairs] + [(b, a, n) for a, b in pairs]


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("DGMRL_CACHE", str(tmp_path / "cache"))
    clear_memory_cache()
    yield
    clear_memory_cache()


@pytest.fixture(scope="module")
def tee_net(tmp_path_factory):
    """T junction: west-east road through b, a branch north from b."""
    folder = tmp_path_factory.mktemp("tee")
    nodes = {"a": (0, 0), "b": (60, 0), "d": (120, 0), "c": (60, 60)}
    return make_net(folder, "tee", nodes, both_ways([("a", "b"), ("b", "d"), ("b", "c")]))


@pytest.fixture(scope="module")
def rot_nets(tmp_path_factory):
    """The same layout twice, the second rotated by -90 degrees ((x, y) -> (y, -x)): a road
    north from (0,0) to (0,100) with a branch to the west at (0,50) (left of a north-heading
    ego); rotated, the road runs east and the branch goes north (again on the ego's left)."""
    folder = tmp_path_factory.mktemp("rot")
    nodes = {"s": (0, 0), "m": (0, 50), "n": (0, 100), "w": (-60, 50)}
    edges = both_ways([("s", "m"), ("m", "n"), ("m", "w")])
    net_a = make_net(folder, "north", nodes, edges)
    net_b = make_net(folder, "east", {k: (y, -x) for k, (x, y) in nodes.items()}, edges)
    return net_a, net_b


def lane_shape(net_path, lane_id):
    net = sumolib.net.readNet(str(net_path), withInternal=True)
    return np.array(net.getLane(lane_id).getShape())


def colour_at(img, r, c):
    return tuple(int(v) for v in img[:, r, c])


def blob_centre(img, colour):
    rows, cols = np.nonzero(np.all(img == np.array(colour, np.uint8)[:, None, None], axis=0))
    assert len(rows), f"no {colour} pixels"
    return rows.mean(), cols.mean(), len(rows)


# ------------------------------------------------------------------------------- road layer

def test_road_layer_marks_lanes_and_background(tee_net):
    layer = RoadLayer.from_net(tee_net, m_per_px=0.4)
    assert layer.mask.dtype == np.uint8 and set(np.unique(layer.mask)) == {0, 1}
    x0, y0, x1, y1 = layer.bounds
    assert x0 < -5 and x1 > 125 and y0 < -5 and y1 > 65  # bbox plus margin
    shape = lane_shape(tee_net, "ab_0")
    mid = shape.mean(axis=0)
    assert layer.is_road(mid[0], mid[1])
    # along the whole centre line, not just one point
    ts = np.linspace(0.05, 0.95, 40)
    pts = shape[0] + ts[:, None] * (shape[-1] - shape[0])
    assert layer.is_road(pts[:, 0], pts[:, 1]).all()
    # far from any lane: background (inside the grid and outside it)
    assert not layer.is_road(20.0, 40.0)
    assert not layer.is_road(110.0, 50.0)
    assert not layer.is_road(1000.0, 1000.0)
    # the road is only as wide as its lanes: 2 lanes of 3.2 m around y = 0
    assert layer.is_road(30.0, 2.5) and layer.is_road(30.0, -2.5)
    assert not layer.is_road(30.0, 4.5) and not layer.is_road(30.0, -4.5)


def test_internal_junction_lanes_are_rasterised(tee_net):
    quads, junctions = parse_net_shapes(Path(tee_net).read_bytes())
    layer = RoadLayer.from_net(tee_net)
    # lanes only (no junction polygons): internal lanes alone must cover a turn's centre line
    mask = rasterise(quads, [], layer.x_min, layer.y_max, layer.m_per_px, layer.mask.shape)
    net = sumolib.net.readNet(str(tee_net), withInternal=True)
    internal = [ln for e in net.getEdges(withInternal=True) if e.getFunction() == "internal"
                for ln in e.getLanes()]
    assert internal
    lane = max(internal, key=lambda ln: ln.getLength())
    shape = np.array(lane.getShape())
    mid = shape[len(shape) // 2]
    r, c = layer.world_to_px(mid[0], mid[1])
    assert mask[r, c] == 1
    assert len(junctions) >= 1


def test_lane_polygon_has_no_gap_at_a_corner():
    # a 3.2 m lane turning 90 degrees left at (10, 0): the outer corner must be filled
    quads = lane_quads(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]), 3.2)
    m = 0.1
    mask = rasterise(quads, [], -5.0, 15.0, m, (200, 200))

    def road(x, y):
        return mask[int((15.0 - y) / m), int((x + 5.0) / m)] == 1

    assert road(10.7, -0.7)  # in the bevel between the two segments
    assert road(5.0, 1.5) and road(11.5, 5.0) and road(5.0, -1.5)
    assert not road(5.0, 1.8) and not road(12.0, -1.2) and not road(8.0, 5.0)


def test_bad_net_files_raise_user_error(tmp_path):
    bad = tmp_path / "bad.net.xml"
    bad.write_text("<net><edge id='e'><lane id='e_0' shape='0,0 10,0'")
    with pytest.raises(UserInputError, match="bad.net.xml"):
        RoadLayer.from_net(bad)
    ent = tmp_path / "ent.net.xml"
    ent.write_text('<?xml version="1.0"?><!DOCTYPE net [<!ENTITY x "0,0 10,0">]>'
                   "<net><edge id='e'><lane id='e_0' width='3' shape='&x;'/></edge></net>")
    with pytest.raises(UserInputError, match="ENTITY"):
        RoadLayer.from_net(ent)
    with pytest.raises(UserInputError, match="missing"):
        RoadLayer.from_net(tmp_path / "missing.net.xml")


def test_cache_hit_and_fresh_layer_after_edit(tmp_path):
    folder = tmp_path / "edit"
    nodes = {"a": (0, 0), "b": (80, 0)}
    net = make_net(folder, "road", nodes, [("a", "b", 1)], lane_width=3.0)
    first = RoadLayer.from_net(net)
    assert RoadLayer.from_net(net) is first  # in-process hit
    cached = list((tmp_path / "cache").glob("road_*.npz"))
    assert len(cached) == 1
    clear_memory_cache()
    from_disk = RoadLayer.from_net(net)
    assert from_disk is not first and np.array_equal(from_disk.mask, first.mask)
    assert from_disk.x_min == first.x_min and from_disk.y_max == first.y_max

    centre = lane_shape(net, "ab_0")[0][1]  # lane centre line y (right of the edge line)
    probe_y = centre - 2.5  # outside a 3 m lane, inside a 7 m lane
    assert not first.is_road(40.0, probe_y)
    make_net(folder, "road", nodes, [("a", "b", 1)], lane_width=7.0)  # same path, new bytes
    wider = RoadLayer.from_net(net)
    assert wider is not first and wider.sha256 != first.sha256
    new_centre = lane_shape(net, "ab_0")[0][1]
    assert wider.is_road(40.0, new_centre - 2.5)
    assert wider.mask.sum() > first.mask.sum() * 1.8
    # and a lane more: the raster changes again, also when read back from disk
    make_net(folder, "road", nodes, [("a", "b", 2)], lane_width=7.0)
    clear_memory_cache()
    two = RoadLayer.from_net(net)
    assert two.mask.sum() > wider.mask.sum() * 1.5
    clear_memory_cache()
    assert np.array_equal(RoadLayer.from_net(net).mask, two.mask)


def test_damaged_disk_cache_is_rebuilt(tmp_path):
    net = make_net(tmp_path / "dmg", "road", {"a": (0, 0), "b": (50, 0)}, [("a", "b", 1)])
    good = RoadLayer.from_net(net)
    for f in (tmp_path / "cache").glob("road_*.npz"):
        f.write_bytes(b"not an npz")
    clear_memory_cache()
    again = RoadLayer.from_net(net)
    assert np.array_equal(again.mask, good.mask)


# ---------------------------------------------------------------------------------- BEV

def test_bev_ego_red_at_centre_on_gray_road(tee_net):
    layer = RoadLayer.from_net(tee_net)
    bev = BevRenderer(layer)
    mid = lane_shape(tee_net, "ab_0").mean(axis=0)
    img = bev.frame((mid[0], mid[1], 0.0, 5.0, 2.0), np.zeros((0, 5)))
    assert img.shape == (3, 80, 80) and img.dtype == np.uint8
    assert colour_at(img, 40, 40) == RED
    r, c, n = blob_centre(img, RED)
    assert (r, c) == (40.0, 40.0)
    # 5 m x 2 m at 0.4 m/px, pixel centres inside: 13 rows (34..46) x 5 cols (38..42)
    assert n == 13 * 5
    assert colour_at(img, 33, 40) != RED and colour_at(img, 40, 43) != RED
    # the road runs along the heading: gray ahead and behind the ego, black 20 px to the side
    assert colour_at(img, 5, 40) == GRAY and colour_at(img, 75, 40) == GRAY
    assert colour_at(img, 40, 5) == BLACK or colour_at(img, 40, 75) == BLACK
    values = {tuple(p) for p in img.reshape(3, -1).T.tolist()}
    assert values <= {RED, WHITE, GRAY, BLACK}


@pytest.mark.parametrize("heading", [0.0, 0.7, math.pi / 2, -2.4])
def test_bev_vehicle_ahead_and_left(tee_net, heading):
    layer = RoadLayer.from_net(tee_net)
    bev = BevRenderer(layer)
    ex, ey = 60.0, 0.0
    fwd = np.array([math.cos(heading), math.sin(heading)])
    left = np.array([-math.sin(heading), math.cos(heading)])
    ahead = np.array([[*(np.array([ex, ey]) + 8 * fwd), heading, 4.0, 1.6]])
    img = bev.frame((ex, ey, heading, 4.0, 1.6), ahead)
    r, c, _ = blob_centre(img, WHITE)
    assert abs(r - 20) <= 0.5 and abs(c - 40) <= 0.5
    assert colour_at(img, 20, 40) == WHITE
    beside = np.array([[*(np.array([ex, ey]) + 8 * left), heading, 4.0, 1.6]])
    img = bev.frame((ex, ey, heading, 4.0, 1.6), beside)
    r, c, _ = blob_centre(img, WHITE)
    assert abs(r - 40) <= 0.5 and abs(c - 20) <= 0.5
    assert colour_at(img, 40, 40) == RED


@pytest.mark.parametrize("heading", [0.0, 0.9, -2.0])
def test_bev_vehicle_orientation_and_size(tee_net, heading):
    bev = BevRenderer(RoadLayer.from_net(tee_net))
    ego = (60.0, 0.0, heading, 4.0, 1.6)
    at = (60.0 + 10 * math.cos(heading), 10 * math.sin(heading))
    # 6 m x 2 m vehicle 10 m ahead, crossing (heading perpendicular to the ego): wide in cols
    img = bev.frame(ego, np.array([[*at, heading + math.pi / 2, 6.0, 2.0]]))
    rows, cols = np.nonzero(np.all(img == 255, axis=0))
    assert np.ptp(cols) + 1 == 15 and np.ptp(rows) + 1 == 5  # 6 m / 0.4, 2 m / 0.4
    # aligned with the ego (either way round): tall in rows
    img = bev.frame(ego, np.array([[*at, heading + math.pi, 6.0, 2.0]]))
    rows, cols = np.nonzero(np.all(img == 255, axis=0))
    assert np.ptp(rows) + 1 == 15 and np.ptp(cols) + 1 == 5
    # at 45 degrees: a diagonal bar, its pixels spread over both axes
    img = bev.frame(ego, np.array([[*at, heading + math.pi / 4, 6.0, 2.0]]))
    rows, cols = np.nonzero(np.all(img == 255, axis=0))
    assert np.corrcoef(rows, cols)[0, 1] > 0.8  # up-left to down-right: heading left-forward


def test_bev_rotation_equivariance(rot_nets):
    net_a, net_b = rot_nets
    bev_a = BevRenderer(RoadLayer.from_net(net_a))
    bev_b = BevRenderer(RoadLayer.from_net(net_b))

    def rot(p):  # (x, y, heading, l, w) rotated by -90 degrees
        p = np.atleast_2d(np.asarray(p, dtype=float))
        return np.column_stack([p[:, 1], -p[:, 0], p[:, 2] - math.pi / 2, p[:, 3], p[:, 4]])

    ego_a = np.array([-1.6, 44.0, math.pi / 2, 4.5, 1.8])
    others_a = np.array([[-1.6, 54.0, math.pi / 2, 4.5, 1.8],
                         [-12.0, 51.6, math.pi, 4.5, 1.8],
                         [1.6, 35.0, -math.pi / 2, 6.0, 2.2],
                         [-20.0, 48.4, 0.3, 4.5, 1.8]])
    img_a = bev_a.frame(ego_a, others_a)
    img_b = bev_b.frame(rot(ego_a)[0], rot(others_a))
    assert (img_a == img_b).all(axis=0).mean() > 0.99
    # the branch is on the ego's left in both: gray left of centre, black right of it
    for img in (img_a, img_b):
        assert colour_at(img, 20, 2) == GRAY and colour_at(img, 20, 77) == BLACK
    # a wrong heading gives a clearly different picture (the check can fail)
    wrong = bev_b.frame(ego_a * [0, 0, 1, 1, 1] + rot(ego_a)[0] * [1, 1, 0, 0, 0],
                        rot(others_a))
    assert (img_a == wrong).all(axis=0).mean() < 0.9


def test_bev_edges_and_off_grid(tee_net):
    layer = RoadLayer.from_net(tee_net)
    bev = BevRenderer(layer)
    # vehicles half outside the image and far away: clipped, no error
    others = np.array([[60.0 + 15.8, 0.0, 0.0, 5.0, 2.0], [60.0 - 16.0, 0.0, 0.3, 12.0, 2.5],
                       [60.0, -16.5, 0.0, 5.0, 2.0], [500.0, 500.0, 0.0, 5.0, 2.0]])
    img = bev.frame((60.0, 0.0, 0.0, 5.0, 2.0), others)
    assert colour_at(img, 0, 40) == WHITE and colour_at(img, 79, 40) == WHITE
    assert colour_at(img, 40, 79) == WHITE and colour_at(img, 40, 77) != WHITE
    # ego far outside the raster: only background and the ego
    img = bev.frame((5000.0, -3000.0, 1.0, 5.0, 2.0), None)
    assert colour_at(img, 40, 40) == RED
    assert ((img == 0) | (img == 255)).all() and (img[1] == 0).all()
    out = np.zeros((3, 80, 80), np.uint8)
    assert bev.frame((60.0, 0.0, 0.0, 5.0, 2.0), others, out=out) is out


def test_sumo_to_centre():
    # SUMO angle 90 = heading east; the front bumper is 2.5 m ahead of the centre
    x, y, th = sumo_to_centre(10.0, 5.0, 90.0, 5.0)
    assert np.isclose(th, 0.0) and np.isclose(x, 7.5) and np.isclose(y, 5.0)
    x, y, th = sumo_to_centre([0.0], [0.0], [0.0], [4.0])  # north
    assert np.isclose(th[0], math.pi / 2) and np.isclose(y[0], -2.0) and abs(x[0]) < 1e-9


# -------------------------------------------------------------------------------- graph

def test_graph_features_adjacency_mask_on_crafted_layout():
    g = GraphBuilder(n_nodes=5, radius=40.0, tau=10.0, max_speed=15.0)
    ego = np.array([0.0, 0.0, math.pi / 2, 6.0, 1.0])  # heading north
    others = np.array([
        [30.0, 0.0, math.pi / 2, 3.0, 0.0],    # 30 m to the right
        [0.0, 45.0, math.pi / 2, 5.0, 0.0],    # beyond the radius
        [-20.0, 0.0, math.pi, 30.0, -9.0],     # 20 m to the left, rel. heading +90, fast
        [0.0, 10.0, math.pi / 2, 10.0, 2.0],   # 10 m ahead
        [0.0, -40.0, -math.pi / 2, 0.0, 0.0],  # exactly on the radius, behind, opposite
    ])
    feats, adj, mask = g.snapshot(ego, others)
    assert feats.shape == (5, 8) and adj.shape == (5, 5) and mask.shape == (5,)
    assert feats.dtype == adj.dtype == mask.dtype == np.float32
    np.testing.assert_array_equal(mask, [1, 1, 1, 1, 1])
    # order: ego, then 10 m, 20 m, 30 m, 40 m
    np.testing.assert_allclose(feats[:, 6], [0.0, 0.25, 0.5, 0.75, 1.0], atol=1e-6)
    np.testing.assert_allclose(feats[0], [0.5, 0.5, 6 / 15, 1.0, 0.5, 1.0, 0.0, (1 / 9 + 1) / 2],
                               atol=1e-6)
    np.testing.assert_allclose(feats[1], [0.625, 0.5, 10 / 15, 1.0, 0.5, 0.0, 0.25,
                                          (2 / 9 + 1) / 2], atol=1e-6)
    # left vehicle: left offset +20 m, speed clipped to 1, rel heading +90 deg, accel -9
    np.testing.assert_allclose(feats[2], [0.5, 0.75, 1.0, 0.5, 1.0, 0.0, 0.5, 0.0], atol=1e-6)
    np.testing.assert_allclose(feats[3, :2], [0.5, 0.125], atol=1e-6)  # 30 m right
    np.testing.assert_allclose(feats[4, :5], [0.0, 0.5, 0.0, 0.0, 0.5], atol=1e-6)  # behind
    assert feats.min() >= 0.0 and feats.max() <= 1.0
    pos = np.array([[0, 0], [0, 10], [-20, 0], [30, 0], [0, -40]], dtype=float)
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    expected = np.exp(-d / 10.0)
    np.fill_diagonal(expected, 0.0)
    np.testing.assert_allclose(adj, expected, rtol=1e-6, atol=1e-7)
    assert math.isclose(adj[0, 1], math.exp(-1.0), rel_tol=1e-6)
    assert math.isclose(adj[1, 2], math.exp(-math.sqrt(500) / 10), rel_tol=1e-6)


def test_graph_nearest_selection_radius_and_padding():
    g = GraphBuilder(n_nodes=4, radius=40.0)
    ego = np.array([100.0, 50.0, 0.3, 0.0, 0.0])
    rng = np.random.default_rng(3)
    dists = np.array([35.0, 5.0, 39.9, 40.1, 12.0, 80.0, 7.0, 25.0])
    ang = rng.uniform(-math.pi, math.pi, len(dists))
    others = np.column_stack([100 + dists * np.cos(ang), 50 + dists * np.sin(ang),
                              np.zeros(8), np.ones(8), np.zeros(8)])
    feats, adj, mask = g.snapshot(ego, others)
    np.testing.assert_allclose(feats[1:, 6] * 40, [5.0, 7.0, 12.0], atol=1e-4)
    # with room for all: those within the radius only (39.9 in, 40.1 and 80 out), sorted
    g10 = GraphBuilder(n_nodes=10, radius=40.0)
    feats, adj, mask = g10.snapshot(ego, others)
    np.testing.assert_array_equal(mask, [1] * 7 + [0] * 3)
    np.testing.assert_allclose(feats[1:7, 6] * 40, [5, 7, 12, 25, 35, 39.9], atol=1e-4)
    assert not feats[7:].any() and not adj[7:].any() and not adj[:, 7:].any()
    assert (adj[:7, :7][~np.eye(7, dtype=bool)] > 0).all()
    assert np.allclose(adj, adj.T) and not np.diag(adj).any()
    # nobody around: only the ego
    feats, adj, mask = g10.snapshot(ego, np.zeros((0, 5)))
    np.testing.assert_array_equal(mask, [1] + [0] * 9)
    assert not adj.any() and feats[0, 5] == 1.0 and not feats[1:].any()
    feats2, _, _ = g10.snapshot(ego, None)
    np.testing.assert_array_equal(feats, feats2)


# ------------------------------------------------------------------------------ history

def test_history_padding_and_order():
    h = History(3)
    a, b, c, d = (np.full((2, 4), v, np.uint8) for v in (1, 2, 3, 4))
    h.reset(a)
    s = h.stacked()
    assert s.shape == (3, 2, 4) and s.flags.c_contiguous
    assert [int(x[0, 0]) for x in s] == [1, 1, 1]
    h.push(b)
    assert [int(x[0, 0]) for x in h.stacked()] == [1, 1, 2]
    h.push(c)
    h.push(d)
    assert [int(x[0, 0]) for x in h.stacked()] == [2, 3, 4]
    d[...] = 9  # the history holds copies
    assert int(h.stacked()[-1, 0, 0]) == 4 and int(h.latest()[0, 0]) == 4
    # a new episode forgets everything
    h.reset(c)
    assert [int(x[0, 0]) for x in h.stacked()] == [3, 3, 3]
    for v in range(10, 17):
        h.push(np.full((2, 4), v, np.uint8))
    assert [int(x[0, 0]) for x in h.stacked()] == [14, 15, 16]
    out = np.empty((3, 2, 4), np.uint8)
    assert h.stacked(out=out) is out and int(out[0, 0, 0]) == 14
    # BEV use: 3 frames of (3, 80, 80) -> 9 channels [t-2, t-1, t]
    hb = History(3)
    hb.reset(np.zeros((3, 80, 80), np.uint8))
    hb.push(np.ones((3, 80, 80), np.uint8))
    nine = hb.stacked().reshape(9, 80, 80)
    assert nine[:6].max() == 0 and nine[6:].min() == 1
    z = History(3, pad="zeros")
    z.reset(a)
    assert [int(x[0, 0]) for x in z.stacked()] == [0, 0, 1]
    with pytest.raises(ValueError):
        h.push(np.zeros((3, 3), np.uint8))


# ----------------------------------------------------------------------------- top-down

def test_render_topdown(tee_net):
    layer = RoadLayer.from_net(tee_net)
    route = np.array([[0.0, -1.6], [58.0, -1.6], [61.6, 2.0], [61.6, 60.0]])
    ego = (30.0, -1.6, 0.0, 5.0, 2.0)
    other = np.array([[90.0, 1.6, math.pi, 5.0, 2.0]])
    img = render_topdown(layer, ego, other, route_shape=route, m_per_px=0.25, max_side_px=800)
    x0, y0, x1, y1 = layer.bounds
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert max(img.shape[:2]) <= 800
    m = (x1 - x0) / img.shape[1]

    def px(x, y):
        return int((y1 - y) / m), int((x - x0) / m)

    assert tuple(img[px(30.0, -1.6)]) == RED
    assert tuple(img[px(90.0, 1.6)]) == WHITE
    assert tuple(img[px(61.6, 40.0)]) == (0, 160, 255)  # the route
    assert tuple(img[px(30.0, 40.0)]) == BLACK
    assert tuple(img[px(100.0, -1.6)]) == GRAY
    small = render_topdown(layer, ego, other, m_per_px=0.1, max_side_px=300)
    assert max(small.shape[:2]) <= 300


def test_history_of_graph_snapshots():
    g = GraphBuilder(n_nodes=3)
    h = History(7)
    ego = np.array([0.0, 0.0, 0.0, 1.0, 0.0])
    h.reset(g.snapshot(ego, np.zeros((0, 5))))
    for t in range(1, 4):  # a vehicle appears 5 m ahead, then 10 and 15 m
        h.push(g.snapshot(ego, np.array([[5.0 * t, 0.0, 0.0, 1.0, 0.0]])))
    feats, adj, mask = h.stacked()
    assert feats.shape == (7, 3, 8) and adj.shape == (7, 3, 3) and mask.shape == (7, 3)
    np.testing.assert_array_equal(mask[:, 1], [0, 0, 0, 0, 1, 1, 1])  # t-6 .. t
    np.testing.assert_allclose(adj[4:, 0, 1], np.exp(-np.array([0.5, 1.0, 1.5])), rtol=1e-6)
    assert not adj[:4].any()
    latest = h.latest()
    assert isinstance(latest, tuple) and latest[2][1] == 1.0


def _vehicles_at(dists):
    """States of vehicles straight ahead of an ego at the origin heading east, at these distances."""
    return np.array([[d, 0.0, 0.0, 1.0, 0.0] for d in dists], dtype=float).reshape(-1, 5)


def test_graph_slots_follow_vehicle_identity():
    g = GraphBuilder(n_nodes=4, radius=40.0)
    ego = np.zeros(5)
    g.reset_slots()
    feats, _, mask = g.snapshot(ego, _vehicles_at([20.0, 10.0]), ids=["a", "b"])
    # the first snapshot is nearest first: b (10 m) in slot 1, a (20 m) in slot 2
    np.testing.assert_allclose(feats[1:3, 6] * 40, [10.0, 20.0], atol=1e-4)
    np.testing.assert_array_equal(mask, [1, 1, 1, 0])
    # a overtakes b and a newcomer c arrives nearest of all: a and b keep their slots, c takes slot 3
    feats, adj, mask = g.snapshot(ego, _vehicles_at([5.0, 15.0, 3.0]), ids=["a", "b", "c"])
    np.testing.assert_allclose(feats[1:4, 6] * 40, [15.0, 5.0, 3.0], atol=1e-4)
    # b leaves: its slot is padding between real nodes; a and c stay where they were
    feats, adj, mask = g.snapshot(ego, _vehicles_at([6.0, 4.0]), ids=["a", "c"])
    np.testing.assert_array_equal(mask, [1, 0, 1, 1])
    assert not feats[1].any() and not adj[1].any() and not adj[:, 1].any()
    np.testing.assert_allclose(feats[2:4, 6] * 40, [6.0, 4.0], atol=1e-4)
    np.testing.assert_allclose(adj[2, 3], math.exp(-0.2), rtol=1e-6)
    # a newcomer takes the freed slot; with more vehicles than slots the farthest is left out
    feats, _, mask = g.snapshot(ego, _vehicles_at([7.0, 5.0, 2.0, 30.0]), ids=["a", "c", "d", "e"])
    np.testing.assert_allclose(feats[1:4, 6] * 40, [2.0, 7.0, 5.0], atol=1e-4)
    # a new episode forgets every slot: nearest first again
    g.reset_slots()
    feats, _, _ = g.snapshot(ego, _vehicles_at([7.0, 5.0]), ids=["a", "c"])
    np.testing.assert_allclose(feats[1:3, 6] * 40, [5.0, 7.0], atol=1e-4)


def test_graph_slots_hold_the_same_values_as_nearest_first():
    """Identity slots only move rows and columns: the set of node rows and the graph are unchanged."""
    rng = np.random.default_rng(1)
    ego = np.array([3.0, -2.0, 0.4, 5.0, 1.0])
    others = np.column_stack([rng.uniform(-30, 30, (9, 2)), rng.uniform(-3, 3, 9), rng.uniform(0, 10, 9),
                              rng.uniform(-2, 2, 9)])
    ids = [f"v{i}" for i in range(9)]
    near = GraphBuilder(n_nodes=6).snapshot(ego, others)
    g = GraphBuilder(n_nodes=6)
    g.snapshot(ego, others[::-1], ids=ids)  # the same vehicles elsewhere a step before
    slotted = g.snapshot(ego, others, ids=ids)  # second snapshot: slots from the first one
    feats, adj, mask = slotted
    perm = np.argsort(np.where(mask > 0, feats[:, 6], 2.0), kind="stable")  # back to nearest first
    np.testing.assert_allclose(feats[perm], near[0], rtol=1e-6)
    np.testing.assert_allclose(adj[np.ix_(perm, perm)], near[1], rtol=1e-6)
    np.testing.assert_array_equal(mask[perm], near[2])
    assert not np.array_equal(feats, near[0])  # the slots did move
