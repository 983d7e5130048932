"""The env against the simulation itself: vehicles placed with libsumo show up where they are in
the BEV and the graph, collisions (ego as collider and as victim) and goals are detected, and an
edited network is really the one driven on."""

import math
import re
import shutil

import numpy as np
import pytest
from conftest import SHIPPED_SCENARIOS

from dgmrl_sumo.core.paths import NETWORKS_DIR
from dgmrl_sumo.envs.driving_env import DrivingEnv, _session
from dgmrl_sumo.observe import RoadLayer
from dgmrl_sumo.scenarios.netconvert import netconvert
from dgmrl_sumo.sim.session import EGO_ID, EGO_ROUTE_ID, EGO_TYPE_ID, STEP_LENGTH_S

pytestmark = pytest.mark.slow  # every test drives SUMO (make test-fast leaves it out)

RED, WHITE, GRAY = (255, 0, 0), (255, 255, 255), (128, 128, 128)
STOP = np.array([-1.0, 0.0], np.float32)
FULL = np.array([1.0, 0.0], np.float32)


def pixel(frame, r, c):
    return tuple(int(v) for v in frame[:, r, c])


def stop_ego(env, max_steps=80):
    """Brake to a standstill; returns the last observation."""
    for _ in range(max_steps):
        obs, _, terminated, truncated, _ = env.step(STOP)
        assert not (terminated or truncated)
        if env.states.speed[0] < 1e-6:
            return obs
    raise AssertionError("the ego did not stop")


def libsumo_centres():
    """{id: (x, y)} vehicle centres computed here from libsumo's front-bumper positions."""
    v = _session().traci.vehicle
    out = {}
    for vid in v.getIDList():
        x, y = v.getPosition(vid)
        th = math.radians(90.0 - v.getAngle(vid))
        half = v.getLength(vid) / 2
        out[vid] = (x - half * math.cos(th), y - half * math.sin(th))
    return out


def corners(x, y, heading, length, width, grow=0.0):
    c, s = math.cos(heading), math.sin(heading)
    hl, hw = length / 2 + grow, width / 2 + grow
    return np.array([[x + c * dl - s * dw, y + s * dl + c * dw]
                     for dl, dw in ((hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw))])


def rectangles_overlap(a, b) -> bool:
    """Separating-axis test for two convex quadrilaterals (4, 2)."""
    for poly in (a, b):
        for i in range(4):
            edge = poly[(i + 1) % 4] - poly[i]
            axis = np.array([-edge[1], edge[0]])
            pa, pb = a @ axis, b @ axis
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def moved_rectangle(states, i, dt, grow):
    """Rectangle of vehicle i after dt seconds of straight motion at its speed, grown by `grow` m."""
    x, y, h, v = states.x[i], states.y[i], states.heading[i], states.speed[i]
    return corners(x + v * dt * math.cos(h), y + v * dt * math.sin(h), h, states.length[i], states.width[i], grow)


# ------------------------------------------------------------------------------ crafted scene

def test_bev_and_graph_of_a_vehicle_placed_8m_ahead():
    env = DrivingEnv("left_turn", density="low")
    env.reset(seed=0)
    stop_ego(env)
    sim = _session()
    edge, pos, lane = sim.ego_road()
    assert not edge.startswith(":")
    # a vehicle of the ego's type on the ego's lane, front bumper 8 m ahead (so centre 8 m ahead)
    sim.traci.vehicle.add("probe", EGO_ROUTE_ID, typeID=EGO_TYPE_ID, departLane=str(lane),
                          departPos=str(pos + 8.0), departSpeed="0")
    obs, _, terminated, _, _ = env.step(STOP)
    assert not terminated and "probe" in env.states.ids
    sim.traci.vehicle.setSpeed("probe", 0.0)
    st = env.states
    k = st.ids.index("probe")
    assert math.hypot(st.x[k] - st.x[0], st.y[k] - st.y[0]) == pytest.approx(8.0, abs=1e-3)

    frame = obs["bev"][6:9]
    assert pixel(frame, 40, 40) == RED  # ego centre on the centre pixel
    # 8 m = 20 px ahead (up), 4.5 m long = 11 px: rows ~15-25 white, the gap before the ego gray
    for r in (17, 20, 23):
        assert pixel(frame, r, 40) == WHITE
    assert pixel(frame, 30, 40) == GRAY
    red_rows = np.nonzero(np.all(frame == np.array(RED, np.uint8)[:, None, None], axis=0))[0]
    assert red_rows.min() >= 34 and red_rows.max() <= 46  # 4.5 m ego: 11 rows around row 40
    # the older frames of the stack did not have the probe yet
    assert pixel(obs["bev"][3:6], 20, 40) != WHITE

    # graph: the probe is a node 8 m ahead in the same lane, same heading
    feats, adj, mask = obs["node_features"][-1], obs["adjacency"][-1], obs["node_mask"][-1]
    node = int(np.argmin(np.abs(feats[1:, 6] - 8.0 / 40.0))) + 1
    assert mask[node] == 1.0
    np.testing.assert_allclose(feats[node, [0, 1, 3, 5, 6]], [0.6, 0.5, 1.0, 0.0, 0.2], atol=1e-3)
    assert adj[0, node] == pytest.approx(math.exp(-0.8), rel=1e-4)

    # every edge weight agrees with positions read from libsumo here: exp(-d / tau)
    centres = libsumo_centres()
    ego = np.array(centres[EGO_ID])
    others = sorted((math.dist(centres[v], ego), v) for v in centres if v != EGO_ID)
    chosen = [EGO_ID] + [v for d, v in others if d <= 40.0][:9]
    # slots follow vehicle identity (GraphBuilder.slots): put them back in the order of `chosen`
    slot_of = {EGO_ID: 0, **env.graph_builder.slots()}
    assert set(slot_of) == set(chosen)
    order = np.array([slot_of[v] for v in chosen])
    np.testing.assert_array_equal(np.flatnonzero(mask), np.sort(order))
    pts = np.array([centres[v] for v in chosen])
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    expected = np.exp(-d / 10.0)
    np.fill_diagonal(expected, 0.0)
    np.testing.assert_allclose(adj[np.ix_(order, order)], expected, rtol=1e-4, atol=1e-6)
    assert adj.sum() == pytest.approx(expected.sum(), rel=1e-5)  # nothing outside the real slots
    np.testing.assert_allclose(feats[order, 6], np.minimum(d[0] / 40.0, 1.0), atol=1e-5)


# --------------------------------------------------------------------------------- collisions

def test_ego_driving_into_crossing_traffic_collides():
    env = DrivingEnv("left_turn", density="high")
    for seed in range(20):
        env.reset(seed=seed)
        for _ in range(env.scenario.max_steps):
            before = env.states
            _, r, terminated, truncated, info = env.step(FULL)
            if terminated or truncated:
                break
        if info["collision"]:
            break
    else:
        pytest.fail("no collision at full speed in 20 episodes of dense traffic")
    assert r == -1.0 and terminated and not truncated and not info["is_success"]
    pairs = info["collisions"]
    partner = next(b if a == EGO_ID else a for a, b, _ in pairs if EGO_ID in (a, b))
    assert partner in before.ids  # it was observed at the step before the crash
    # geometry: one more step of motion brings the two rectangles (grown by 1 m) into contact
    i = before.ids.index(partner)
    ego_box = moved_rectangle(before, 0, STEP_LENGTH_S, 1.0)
    other_box = moved_rectangle(before, i, STEP_LENGTH_S, 1.0)
    assert rectangles_overlap(ego_box, other_box)
    # ...and they were apart by less than a few metres, centre to centre
    assert math.hypot(before.x[0] - before.x[i], before.y[0] - before.y[i]) < 8.0
    # the ego is gone from the simulation (collision.action remove)
    assert EGO_ID not in _session().traci.vehicle.getIDList()


def test_ego_hit_by_a_background_vehicle_counts_as_collision(tmp_path):
    """The ego stands across the oncoming lanes; a vehicle that ignores everything drives into it
    (no other traffic, so that nothing else is in the way)."""
    empty = tmp_path / "empty.rou.xml"
    empty.write_text("<routes>\n</routes>\n")
    env = DrivingEnv("left_turn", routes=str(empty))
    env.reset(seed=1)
    sim = _session()
    v = sim.traci.vehicle
    for _ in range(300):  # drive until the ego is on the junction, across the centre line
        _, _, terminated, truncated, _ = env.step(np.array([0.2, 0.0], np.float32))
        assert not (terminated or truncated)
        if v.getRoadID(EGO_ID).startswith(":") and env.states.y[0] > 0.5:
            break
    stop_ego(env)
    ego_y = env.states.y[0]
    lanes = [f"east_in_{i}" for i in range(sim.traci.edge.getLaneNumber("east_in"))]
    lane = min(lanes, key=lambda ln: abs(sim.traci.lane.getShape(ln)[-1][1] - ego_y))
    sim.traci.route.add("bully_route", ["east_in", "west_out"])
    length = sim.traci.lane.getLength(lane)
    v.add("bully", "bully_route", departLane=lane.rsplit("_", 1)[1], departPos=str(length - 30.0),
          departSpeed="0")
    for _ in range(100):
        _, r, terminated, truncated, info = env.step(STOP)
        if "bully" in v.getIDList():
            v.setSpeedMode("bully", 0)  # no safe speed, no right of way: it will not brake
            v.setLaneChangeMode("bully", 0)
            v.setSpeed("bully", 10.0)
        if terminated or truncated:
            break
    assert terminated and r == -1.0 and info["collision"] and not info["is_success"]
    assert ("bully", EGO_ID) in [(a, b) for a, b, _ in info["collisions"]]  # the ego is the victim


def test_the_ego_summary_says_where_sumo_has_the_ego():
    env = DrivingEnv("left_turn", density="low")
    env.reset(seed=0)
    for _ in range(20):
        env.step(FULL)
    summary, sim = env.ego_summary(), _session()
    assert summary["edge"] == sim.traci.vehicle.getRoadID(EGO_ID)
    assert summary["lane"] == sim.traci.vehicle.getLaneIndex(EGO_ID)
    assert summary["speed"] == pytest.approx(sim.traci.vehicle.getSpeed(EGO_ID), abs=0.005)
    assert summary["speed"] > 1.0  # 2 s at full throttle
    assert summary["xy_m"] == [round(float(env.states.x[0]), 1), round(float(env.states.y[0]), 1)]
    env.close()


# ------------------------------------------------------------------------------------- goals

@pytest.mark.parametrize("scenario", SHIPPED_SCENARIOS)
def test_expert_reaches_the_goal(scenario):
    env = DrivingEnv(scenario, ego_driver="sumo")
    sim = _session()
    for seed in range(6):
        env.reset(seed=seed)
        while True:
            _, r, terminated, truncated, info = env.step(np.zeros(2, np.float32))
            if terminated or truncated:
                break
            assert -1.0 <= info["expert_action"][0] <= 1.0
        if info["is_success"]:
            break
    else:
        pytest.fail(f"the expert never reached the goal of {scenario} in 6 episodes")
    assert r == 1.0 and terminated and not truncated and not info["collision"]
    if EGO_ID in sim.traci.vehicle.getIDList():  # stopped at the goal line (not at the route's end)
        edge, pos, _ = sim.ego_road()
        assert edge == env.scenario.goal_edge and pos >= env.scenario.goal_pos
    assert info["episode_steps"] < env.scenario.max_steps


# --------------------------------------------------------------------------------- edited net

def test_edited_network_is_used(tmp_path):
    for suffix in (".nod.xml", ".edg.xml", ".netccfg"):
        shutil.copy(NETWORKS_DIR / f"left_turn{suffix}", tmp_path / f"left_turn{suffix}")
    edg = tmp_path / "left_turn.edg.xml"
    text, n = re.subn(r'(<edge id="west_in"[^>]*numLanes=")\d+(")', r"\g<1>3\g<2>", edg.read_text())
    assert n == 1
    edg.write_text(text)
    new_net = tmp_path / "left_turn_3lanes.net.xml"
    netconvert(tmp_path / "left_turn.netccfg", new_net)

    env = DrivingEnv("left_turn", net=str(new_net))
    shipped = RoadLayer.from_net(NETWORKS_DIR / "left_turn.net.xml", m_per_px=0.4)
    assert env.road.sha256 != shipped.sha256
    assert env.road.mask.shape != shipped.mask.shape or not np.array_equal(env.road.mask, shipped.mask)
    assert env.road.mask.sum() > shipped.mask.sum()  # one more lane of road
    obs, _ = env.reset(seed=0)
    assert _session().traci.edge.getLaneNumber("west_in") == 3
    for _ in range(20):
        obs, _, terminated, truncated, _ = env.step(np.array([0.0, 0.0], np.float32))
        assert env.observation_space.contains(obs)
        if terminated or truncated:
            break
    # the shipped net is back on the next env of the process
    DrivingEnv("left_turn").reset(seed=0)
    assert _session().traci.edge.getLaneNumber("west_in") == 2
