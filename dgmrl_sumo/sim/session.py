"""One libsumo simulation per process (libsumo cannot run two), reloaded on every reset."""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import display

STEP_LENGTH_S = 0.1
EGO_ID = "ego"
EGO_ROUTE_ID = "ego_route"
EGO_TYPE_ID = "ego_type"
# Speed mode without the safe-speed and right-of-way bits: the ego keeps its acceleration and
# deceleration limits but will drive into other vehicles if told to (so it can really collide).
EGO_SPEED_MODE_AGENT = 6
EGO_LANE_CHANGE_MODE_AGENT = 0
# SUMO's defaults: every safety check on (the ego's own driver model decides)
EGO_SPEED_MODE_SUMO = 31
EGO_LANE_CHANGE_MODE_SUMO = 1621
LANE_CHANGE_DURATION_S = 1.0
_SESSION_OWNER: SumoSession | None = None

# columns of VehicleStates.table
X, Y, HEADING, SPEED, ACCEL, LENGTH, WIDTH = range(7)
_POSE_COLS = np.array([X, Y, HEADING, LENGTH, WIDTH], dtype=np.intp)


def sumo_binary(name: str = "sumo") -> str:
    """Path of a SUMO binary shipped by the eclipse-sumo pip package."""
    import sumo  # deferred: SUMO's package is only needed once a simulation starts

    return str(Path(sumo.SUMO_HOME) / "bin" / name)


def sumo_env() -> dict:
    """Environment for SUMO child processes (SUMO_HOME set so they find their data files)."""
    import sumo  # deferred: SUMO's package is only needed once a simulation starts

    return {**os.environ, "SUMO_HOME": sumo.SUMO_HOME}


class VehicleStates:
    """The vehicles in the simulation at one step, ego at row 0.

    `table` is (M, 7) float64 with columns x, y, heading, speed, accel, length, width; positions
    are vehicle centres (SUMO reports the front bumper), heading in radians counter-clockwise
    from east.
    """

    __slots__ = ("ids", "table")

    def __init__(self, ids: list[str], table: np.ndarray) -> None:
        self.ids = ids
        self.table = table

    x = property(lambda self: self.table[:, X])
    y = property(lambda self: self.table[:, Y])
    heading = property(lambda self: self.table[:, HEADING])
    speed = property(lambda self: self.table[:, SPEED])
    accel = property(lambda self: self.table[:, ACCEL])
    length = property(lambda self: self.table[:, LENGTH])
    width = property(lambda self: self.table[:, WIDTH])

    def pose(self) -> np.ndarray:
        """(M, 5) array x, y, heading, length, width."""
        return self.table.take(_POSE_COLS, axis=1)

    def kinematics(self) -> np.ndarray:
        """(M, 5) array x, y, heading, speed, accel (a view)."""
        return self.table[:, :5]

    def __len__(self) -> int:
        return len(self.ids)


class SumoSession:
    """Owns the process's libsumo simulation.

    `load()` starts SUMO the first time and reloads it afterwards (libsumo.load is ~10 ms).
    Only one session object may drive libsumo in a process; a second one takes over the first.
    """

    def __init__(self) -> None:
        import libsumo  # deferred: loading libsumo takes a while and one per process

        self.traci = libsumo
        self.running = False
        self.loaded_by: object = None  # whoever loaded the current simulation (an env's token)
        self._dims: dict[str, tuple[float, float]] = {}
        self._lane_counts: dict[str, dict[str, int]] = {}
        self.lane_counts: dict[str, int] = {}
        vehicle = libsumo.vehicle
        # The SWIG functions behind libsumo.vehicle's getters: the public wrappers add one Python
        # call per value, which is a third of the cost of reading the scene every step.
        raw = getattr(libsumo, "_libsumo", None)
        self._get_position = getattr(raw, "vehicle_getPosition", vehicle.getPosition)
        self._get_angle = getattr(raw, "vehicle_getAngle", vehicle.getAngle)
        self._get_speed = getattr(raw, "vehicle_getSpeed", vehicle.getSpeed)
        self._get_accel = getattr(raw, "vehicle_getAcceleration", vehicle.getAcceleration)
        self._get_ids = getattr(raw, "vehicle_getIDList", vehicle.getIDList)

    def sumo_args(self, net: str, route_files: list[str], seed: int) -> list[str]:
        return [
            "-n", net,
            "-r", ",".join(route_files),
            "--step-length", str(STEP_LENGTH_S),
            "--seed", str(int(seed)),
            "--no-step-log", "true",
            "--no-warnings", "true",
            "--duration-log.disable", "true",
            "--collision.check-junctions", "true",
            "--collision.action", "remove",
            "--collision.mingap-factor", "0",
            "--time-to-teleport", "-1",
            "--default.speeddev", "0.1",
        ]

    def load(self, net: str, route_files: list[str], seed: int) -> None:
        """(Re)load the simulation with these files and traffic seed."""
        global _SESSION_OWNER
        args = self.sumo_args(net, route_files, seed)
        os.environ.setdefault("SUMO_HOME", __import__("sumo").SUMO_HOME)
        try:
            if self.running and _SESSION_OWNER is self:
                self.traci.load(args)
            else:
                if _SESSION_OWNER is not None and _SESSION_OWNER.running:
                    _SESSION_OWNER.close()
                self.traci.start([sumo_binary()] + args)
                _SESSION_OWNER = self
                self.running = True
        except self.traci.TraCIException as exc:
            # libsumo only says 'Process Error' here; SUMO's own message went to stderr
            self.close()
            files = ", ".join(display(f) for f in [net, *route_files])
            raise UserInputError(f"{display(net)}: SUMO could not load the simulation from {files} ({exc})") from None
        self._dims.clear()
        # lane counts are static per net file (keyed by path, size and mtime)
        try:
            st = os.stat(net)
            key = f"{net}|{st.st_size}|{st.st_mtime_ns}"
        except OSError:
            key = None
        counts = self._lane_counts.get(key) if key else None
        if counts is None:
            edge = self.traci.edge
            counts = {e: edge.getLaneNumber(e) for e in edge.getIDList() if not e.startswith(":")}
            if key:
                self._lane_counts[key] = counts
        self.lane_counts = counts

    def close(self) -> None:
        global _SESSION_OWNER
        if self.running:
            try:
                self.traci.close()
            except Exception:  # noqa: BLE001 - closing a dead simulation must not raise
                pass
            self.running = False
            self.loaded_by = None
            if _SESSION_OWNER is self:
                _SESSION_OWNER = None

    def step(self, n: int = 1) -> None:
        """Advance the simulation by n steps of STEP_LENGTH_S."""
        sim_step = self.traci.simulationStep
        for _ in range(n):
            sim_step()

    def time(self) -> float:
        return self.traci.simulation.getTime()

    # --- the ego ---------------------------------------------------------------------------
    def add_ego(self, edges: list[str], depart_lane: int, depart_pos: float, depart_speed: float) -> None:
        self.traci.route.add(EGO_ROUTE_ID, edges)
        self.traci.vehicle.add(
            EGO_ID, EGO_ROUTE_ID, typeID=EGO_TYPE_ID, departLane=str(depart_lane),
            departPos=str(depart_pos), departSpeed=str(depart_speed),
        )

    def vehicle_ids(self) -> tuple[str, ...]:
        """Ids of the vehicles now in the network."""
        return self._get_ids()

    def ego_present(self, ids: tuple[str, ...] | None = None) -> bool:
        return EGO_ID in (self._get_ids() if ids is None else ids)

    def take_ego_control(self) -> None:
        """Hand the ego to the agent: no autonomous lane changes, no safe-speed limiting."""
        self.traci.vehicle.setSpeedMode(EGO_ID, EGO_SPEED_MODE_AGENT)
        self.traci.vehicle.setLaneChangeMode(EGO_ID, EGO_LANE_CHANGE_MODE_AGENT)

    def release_ego(self) -> None:
        """Hand the ego back to SUMO's own driver (every safety check, its own speed and lane changes)."""
        vehicle = self.traci.vehicle
        vehicle.setSpeedMode(EGO_ID, EGO_SPEED_MODE_SUMO)
        vehicle.setLaneChangeMode(EGO_ID, EGO_LANE_CHANGE_MODE_SUMO)
        vehicle.setSpeed(EGO_ID, -1.0)  # give the speed back to the driver model

    def apply_ego_action(self, target_speed: float, lane_change: int) -> None:
        """Target speed (reached within the ego's accel/decel limits) and a relative lane change."""
        vehicle = self.traci.vehicle
        vehicle.setSpeed(EGO_ID, float(target_speed))
        if lane_change:
            edge = vehicle.getRoadID(EGO_ID)
            target = vehicle.getLaneIndex(EGO_ID) + lane_change
            if 0 <= target < self.lane_counts.get(edge, 0):
                vehicle.changeLaneRelative(EGO_ID, int(lane_change), LANE_CHANGE_DURATION_S)

    def expert_step(self, state_file: str) -> tuple[float, str, int, bool] | None:
        """What SUMO's own driver would do now: (speed, edge, lane index, collided) one step later.

        The simulation is branched: saved to `state_file`, stepped once with the ego handed to SUMO's
        driver (every safety check on), then restored and the ego handed back to the agent. None when
        the ego leaves the network in that step; speed 0 when it collides (it could only brake).
        The traffic after the branch is SUMO traffic as before, but not the same vehicles as in an
        unbranched run (SUMO's random streams move on in the branch).
        """
        traci = self.traci
        traci.simulation.saveState(state_file)
        self.release_ego()
        traci.simulationStep()
        result = None
        if self.ego_collided():
            result = (0.0, "", -1, True)
        elif EGO_ID in self._get_ids():
            edge, _, lane = self.ego_road()
            result = (self._get_speed(EGO_ID), edge, lane, False)
        traci.simulation.loadState(state_file)
        self._dims.clear()
        self.take_ego_control()
        return result

    def ego_road(self) -> tuple[str, float, int]:
        """(edge id, position on the lane in m, lane index) of the ego."""
        vehicle = self.traci.vehicle
        return vehicle.getRoadID(EGO_ID), vehicle.getLanePosition(EGO_ID), vehicle.getLaneIndex(EGO_ID)

    def ego_speed(self) -> float:
        return self._get_speed(EGO_ID)

    def last_collisions(self) -> list[tuple[str, str, str]]:
        """(collider, victim, type) of every collision during the last step."""
        return [(c.collider, c.victim, c.type) for c in self.traci.simulation.getCollisions()]

    def ego_collided(self) -> bool:
        """Whether the ego was in a collision during the last step, as collider or victim."""
        return any(EGO_ID in c[:2] for c in self.last_collisions())

    # --- reading the scene ----------------------------------------------------------------------
    def _dims_of(self, vid: str) -> tuple[float, float]:
        dims = self._dims.get(vid)
        if dims is None:
            vehicle = self.traci.vehicle
            dims = self._dims[vid] = (vehicle.getLength(vid), vehicle.getWidth(vid))
        return dims

    def vehicle_states(self, ids: tuple[str, ...] | None = None) -> VehicleStates:
        """Centre poses, speeds and accelerations of all vehicles, ego first (the ego must be present).

        `ids`: the step's vehicle ids if already read (saves one call).
        """
        ids = list(self._get_ids() if ids is None else ids)
        ids.remove(EGO_ID)
        ids.insert(0, EGO_ID)
        pos, ang, spd, acc = self._get_position, self._get_angle, self._get_speed, self._get_accel
        cached, dims = self._dims.get, self._dims_of
        # one row per vehicle: front x, front y, SUMO angle, speed, accel, length, width
        table = np.array([(*pos(v), ang(v), spd(v), acc(v), *(cached(v) or dims(v))) for v in ids],
                         dtype=np.float64)
        heading = table[:, HEADING]
        np.multiply(heading, -math.pi / 180.0, out=heading)  # radians(90 - angle)
        heading += math.pi / 2
        # front bumper -> centre: x + iy -= length / 2 * exp(i heading)
        front = table[:, X:Y + 1].view(np.complex128)[:, 0]
        front -= np.exp(1j * heading) * (table[:, LENGTH] * 0.5)
        return VehicleStates(ids, table)
