"""The Gymnasium driving environment: libsumo traffic, BEV frames and 7-step vehicle graphs."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import EGO_ROUTES, resolve
from dgmrl_sumo.envs.spec import (
    ACTION_DIM,
    BEV_CHANNELS_PER_FRAME,
    BEV_FRAMES,
    BEV_M_PER_PX,
    BEV_SIZE_PX,
    GRAPH_STEPS,
    MAX_SPEED,
    OBS_DEFAULTS,
    OBS_KEYS,
    action_to_controls,
    check_obs_keys,
    controls_to_action,
    observation_space,
)
from dgmrl_sumo.observe import BevRenderer, GraphBuilder, RoadLayer, RollingStack, render_topdown
from dgmrl_sumo.scenarios.catalogue import Scenario, check_scenario_files, get_scenario
from dgmrl_sumo.sim.session import EGO_ID, STEP_LENGTH_S, SumoSession

MAX_INSERTION_WAIT_STEPS = 600
EGO_DRIVERS = ("agent", "sumo")
COLLISION, GOAL = "collision", "goal"  # how a simulation step can end an episode
TASK_REWARD = {COLLISION: -1.0, GOAL: 1.0}  # the sparse reward of a step's outcome; 0 otherwise

_SESSION: SumoSession | None = None


def _session() -> SumoSession:
    """The process-wide libsumo session shared by every env of this process."""
    global _SESSION
    if _SESSION is None:
        _SESSION = SumoSession()
    return _SESSION


def episode_traffic_seed(seed_range: tuple[int, int], split: str, seed: int | None,
                         rng: np.random.Generator) -> int:
    """The SUMO traffic seed of an episode: drawn from the range in training; on the val and test
    splits, reset seed i takes lo + i mod (hi - lo), so that episodes 0 .. hi - lo - 1 each see
    their own held-out traffic."""
    lo, hi = seed_range
    if split in ("val", "test") and seed is not None:
        return lo + int(seed) % (hi - lo)
    return int(rng.integers(lo, hi))


def lane_change_between(before: tuple[str, int], after: tuple[str, int]) -> int:
    """-1, 0 or +1: a real lane change between two (edge, lane index) readings.

    Only a new lane index on the same normal edge counts: entering, crossing or leaving a junction
    renumbers the lanes without any lane change.
    """
    (edge0, lane0), (edge1, lane1) = before, after
    if edge0 != edge1 or edge1[:1] == ":":
        return 0
    return int(np.sign(lane1 - lane0))


class DrivingEnv(gym.Env):
    """An ego vehicle crossing a junction in SUMO traffic (DGMRL paper, IV-C).

    Observation: Dict(bev, node_features, adjacency, node_mask), as the README describes.
    Action: Box(-1, 1, (2,)): target speed (a0 + 1) * 5 m/s; a1 < -1/3 lane right, > 1/3 lane left.
    Reward: +1 on reaching the goal (terminated, info["is_success"]), -1 on a collision
    (terminated), 0 otherwise; truncated at the step cap.

    Keyword arguments override the scenario: `net`, `routes` (a background .rou.xml), `density`,
    `split` ("train" or "test" traffic seeds), `n_nodes`, `radius`, `tau`, `max_steps`,
    `ego_driver` ("agent", or "sumo" for SUMO's own driver: the action is ignored and
    info["expert_action"] says what SUMO did, in the action space), `obs_keys` (the observation
    keys to build, default all four: a method that reads no BEV does not pay for drawing it),
    `action_repeat` (simulation steps of 0.1 s per decision: the action is held for that many
    steps; a collision or the goal in any of them ends the step with its reward; the observation
    history stays at 0.1 s spacing, so policies and priors see the same kind of frames).

    Step info: is_success, collision, traffic_seed; collisions [(collider, victim, type)] on a
    collision; timeout and episode_steps at the end. `states` holds the vehicles of the last
    observed step. libsumo runs one simulation per process: one env per process steps at a
    time (SumoVectorEnv runs several in worker processes).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        scenario: str | Scenario = "left_turn",
        *,
        net: str | None = None,
        routes: str | None = None,
        density: str | None = None,
        split: str = "train",
        n_nodes: int = OBS_DEFAULTS["n_nodes"],
        radius: float = OBS_DEFAULTS["radius"],
        tau: float = OBS_DEFAULTS["tau"],
        max_steps: int | None = None,
        ego_driver: str = "agent",
        render_mode: str | None = None,
        catalogue: str | None = None,
        obs_keys: tuple[str, ...] = OBS_KEYS,
        action_repeat: int = 1,
    ) -> None:
        super().__init__()
        sc = scenario if isinstance(scenario, Scenario) else get_scenario(scenario, catalogue)
        if net is not None:
            sc = sc.replace(net=resolve(net, Path.cwd()))
        if density is not None:
            sc.routes_for(density)
        if routes is not None:
            sc = sc.replace(traffic={**sc.traffic, "custom": resolve(routes, Path.cwd())}, density="custom")
        elif density is not None:
            sc = sc.replace(density=density)
        sc.seed_range(split)
        if max_steps is not None:
            if int(max_steps) < 1:
                raise UserInputError(f"max_steps: must be >= 1, got {max_steps!r}")
            sc = sc.replace(max_steps=int(max_steps))
        if ego_driver not in EGO_DRIVERS:
            raise UserInputError(f"ego_driver: unknown value {ego_driver!r} (choose from {', '.join(EGO_DRIVERS)})")
        if render_mode not in (None, "rgb_array"):
            raise UserInputError(f"render_mode: unknown value {render_mode!r} (choose from rgb_array)")
        if int(action_repeat) != action_repeat or int(action_repeat) < 1:
            raise UserInputError(f"action_repeat: must be an integer >= 1, got {action_repeat!r}")
        self.action_repeat = int(action_repeat)
        if int(n_nodes) < 1 or radius <= 0 or tau <= 0:
            raise UserInputError("n_nodes, radius and tau: must be positive")
        check_scenario_files(sc, sc.density)
        self.scenario = sc
        self.split = split
        self.ego_driver = ego_driver
        self.render_mode = render_mode
        self.road = RoadLayer.from_net(sc.net, m_per_px=BEV_M_PER_PX)
        self.bev_renderer = BevRenderer(self.road, size_px=BEV_SIZE_PX, m_per_px=BEV_M_PER_PX)
        self.graph_builder = GraphBuilder(n_nodes=int(n_nodes), radius=float(radius), tau=float(tau))
        self.n_nodes = int(n_nodes)
        n_feat = self.graph_builder.n_features
        self.obs_keys = check_obs_keys(obs_keys)
        self.observation_space = observation_space(self.n_nodes, n_feat, self.obs_keys)
        self.action_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        # observation history, oldest first; the newest frame/snapshot is drawn into it in place
        self._bev = RollingStack(BEV_FRAMES, (BEV_CHANNELS_PER_FRAME, BEV_SIZE_PX, BEV_SIZE_PX), np.uint8)
        self._features = RollingStack(GRAPH_STEPS, (self.n_nodes, n_feat), np.float32)
        self._adjacency = RollingStack(GRAPH_STEPS, (self.n_nodes, self.n_nodes), np.float32)
        self._mask = RollingStack(GRAPH_STEPS, (self.n_nodes,), np.float32)
        self._token = object()  # marks the simulation this env has loaded
        self._steps = 0
        self._episode_seed: int | None = None
        self._states = None
        self._road: tuple[str, int] | None = None
        self._route_shape = None
        self._done = True
        self._state_file: str | None = None
        self._pushed_to: float | None = None

    # --- gymnasium API -------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        sc = self.scenario
        traffic_seed = episode_traffic_seed(sc.seed_range(self.split), self.split, seed, self.np_random)
        warmup_s = float(self.np_random.uniform(*sc.ego.warmup_s))
        sim = _session()
        sim.load(str(sc.net), [str(EGO_ROUTES), str(sc.routes_for())], traffic_seed)
        sim.loaded_by = self._token
        sim.step(int(round(warmup_s / STEP_LENGTH_S)))
        sim.add_ego(list(sc.ego.route), sc.ego.depart_lane, sc.ego.depart_pos, sc.ego.depart_speed)
        for _ in range(MAX_INSERTION_WAIT_STEPS + 1):
            sim.step()
            ids = sim.vehicle_ids()
            if EGO_ID in ids:
                break
        else:
            raise RuntimeError(f"{sc.name}: the ego could not enter the network (traffic seed {traffic_seed})")
        if self.ego_driver == "agent":
            sim.take_ego_control()
        self._pushed_to = None
        self._steps = 0
        self._done = False
        self._episode_seed = traffic_seed
        edge, _, lane = sim.ego_road()
        self._road = (edge, lane)
        self._states = sim.vehicle_states(ids)
        obs = self._observe(reset=True)
        info = {"traffic_seed": traffic_seed, "warmup_s": warmup_s, "is_success": False}
        return obs, info

    def step(self, action):
        if self._done:
            raise RuntimeError("step() called on a finished episode: call reset() first")
        sim = _session()
        if sim.loaded_by is not self._token:
            raise RuntimeError("another DrivingEnv of this process has reset the shared libsumo simulation "
                               "(libsumo runs one per process): use SumoVectorEnv for several envs")
        if self.ego_driver == "agent":
            speed, lane_change = action_to_controls(action)
            sim.apply_ego_action(speed, lane_change)  # SUMO holds the target speed until the next decision
        for sub_step in range(self.action_repeat):
            outcome, info = self._sim_step(sim)
            terminated, truncated = self._is_terminated(outcome), self._is_truncated(outcome)
            if terminated or truncated or sub_step == self.action_repeat - 1:
                break
            self._observe(reset=False, copy=False)  # the history keeps every 0.1 s frame
        self._done = terminated or truncated
        info = self._info(info, outcome, sub_step + 1, truncated)
        # After the ego has gone (collision, end of route) the last scene is observed once more.
        obs = self._observe(reset=False)
        return obs, self._reward(outcome), terminated, truncated, info

    # the step's parts, as highway-env's: reward, termination, truncation and info of an outcome
    def _reward(self, outcome: str | None) -> float:
        return TASK_REWARD.get(outcome, 0.0)

    def _is_terminated(self, outcome: str | None) -> bool:
        return outcome is not None

    def _is_truncated(self, outcome: str | None) -> bool:
        return outcome is None and self._steps >= self.scenario.max_steps

    def _info(self, info: dict[str, Any], outcome: str | None, sim_steps: int, truncated: bool) -> dict[str, Any]:
        """The last simulation step's info, with the decision's: is_success, sim_steps, and at the
        episode's end timeout and episode_steps."""
        info["is_success"] = outcome == GOAL
        info["sim_steps"] = sim_steps
        if self._done:
            info["timeout"] = truncated
            info["episode_steps"] = self._steps
        return info

    def _sim_step(self, sim: SumoSession) -> tuple[str | None, dict[str, Any]]:
        """One 0.1 s simulation step: its outcome (COLLISION, GOAL or None) and its info."""
        if self._pushed_to is not None:
            sim.apply_ego_action(self._pushed_to, 0)
        sim.step()
        self._steps += 1
        sc = self.scenario
        collisions = sim.last_collisions()
        collided = any(EGO_ID in c[:2] for c in collisions)
        ids = sim.vehicle_ids()
        info: dict[str, Any] = {"is_success": False, "collision": collided, "traffic_seed": self._episode_seed}
        if collided or EGO_ID not in ids:
            # The ego is removed on a collision; it also leaves at its route's end (past the goal).
            if collided:
                info["collisions"] = collisions
                return COLLISION, info
            return GOAL, info
        edge, pos, lane_index = sim.ego_road()
        if self.ego_driver == "sumo" and self._pushed_to is None:
            info["expert_action"] = controls_to_action(
                sim.ego_speed(), lane_change_between(self._road, (edge, lane_index)))
        self._road = (edge, lane_index)
        self._states = sim.vehicle_states(ids)
        return (GOAL if edge == sc.goal_edge and pos >= sc.goal_pos else None), info

    def push(self, speed: float | None) -> None:
        """SUMO-driven ego only (DART-style recording): from the next step on, drive at target
        `speed` m/s as the agent would (no safety checks) instead of SUMO's driver, until
        `push(None)` hands the ego back. Pushed steps carry no info["expert_action"]: they are not
        the expert's; the steps after show how the expert recovers."""
        if self.ego_driver != "sumo" or self._done:
            raise RuntimeError("push: needs a SUMO-driven episode in progress")
        sim = _session()
        if speed is not None and self._pushed_to is None:
            sim.take_ego_control()
        elif speed is None and self._pushed_to is not None:
            sim.release_ego()
        self._pushed_to = None if speed is None else float(np.clip(speed, 0.0, MAX_SPEED))

    def expert_action(self) -> np.ndarray:
        """The action SUMO's own driver would take from the current state, in the action space.

        Computed by branching the simulation one step (SumoSession.expert_step, ~6 ms), so it labels
        any state, including those an agent drives into and the expert never would. Only for the
        agent-driven ego between reset and the episode's end.
        """
        if self.ego_driver != "agent" or self._done:
            raise RuntimeError("expert_action: needs an agent-driven episode in progress")
        sim = _session()
        if self._state_file is None:
            self._state_file = _branch_state_file()
        branch = sim.expert_step(self._state_file)
        if branch is None:  # the ego would leave the network: past the goal, keep going
            return controls_to_action(sim.ego_speed(), 0)
        speed, edge, lane, _ = branch
        return controls_to_action(speed, lane_change_between(self._road, (edge, lane)))

    def render(self):
        """A whole-network top-down picture (H, W, 3) uint8 of the current step (rgb_array mode)."""
        if self.render_mode != "rgb_array" or self._states is None:
            return None
        pose = self._states.pose()
        return render_topdown(self.road, pose[0], pose[1:], route_shape=self._ego_route_shape())

    def close(self):
        # The libsumo session is process-wide and reused by the next env of this process.
        pass

    # --- internals -----------------------------------------------------------------------
    def _observe(self, reset: bool, copy: bool = True) -> dict[str, np.ndarray] | None:
        """Draw the newest BEV frame and graph snapshot into the history stacks; a copy of them
        (None with copy=False: a sub-step of a repeated action only extends the history)."""
        pose = self._states.pose()
        kin = self._states.kinematics()
        stacks = (self._bev, self._features, self._adjacency, self._mask)
        slots = [st.newest() if reset else st.advance() for st in stacks]
        if "bev" in self.obs_keys:  # the costly part: drawn only for methods that read it
            self.bev_renderer.frame(pose[0], pose[1:], out=slots[0])
        if reset:
            self.graph_builder.reset_slots()
        self.graph_builder.snapshot(kin[0], kin[1:], out=slots[1:], ids=self._states.ids[1:])
        if reset:  # missing history: repeat the episode's first frame (nothing is carried over)
            for st in stacks:
                st.pad_from_newest()
        if not copy:
            return None
        history = {"bev": self._bev, "node_features": self._features, "adjacency": self._adjacency,
                   "node_mask": self._mask}
        obs = {k: history[k].copy() for k in self.obs_keys}
        if "bev" in obs:  # frames x RGB -> channels
            obs["bev"] = obs["bev"].reshape(BEV_CHANNELS_PER_FRAME * BEV_FRAMES, BEV_SIZE_PX, BEV_SIZE_PX)
        return obs

    def _ego_route_shape(self):
        if self._route_shape is None:
            session = _session()
            pts = []
            for k, edge in enumerate(self.scenario.ego.route):
                lane = self.scenario.ego.depart_lane if k == 0 else 0
                try:
                    pts.extend(session.traci.lane.getShape(f"{edge}_{lane}"))
                except Exception:  # noqa: BLE001 - drawing the route is cosmetic
                    pass
            self._route_shape = np.asarray(pts, dtype=np.float64) if pts else None
        return self._route_shape

    @property
    def ego_speed_limit(self) -> float:
        return MAX_SPEED

    @property
    def states(self):
        """VehicleStates of the last observed step (ego at row 0; centres, headings, speeds), or None."""
        return self._states

    @property
    def ego_road(self) -> tuple[str, int] | None:
        """(edge id, lane index) of the ego at the last step; junction-internal edges start with ':'."""
        return self._road

    def ego_summary(self) -> dict:
        """Where the ego was at the last step, for traces: edge, lane, position (m, 0.1) and speed (m/s, 0.01)."""
        (edge, lane), st = self._road, self._states  # row 0 of the states: the ego
        return {"edge": edge, "lane": lane, "xy_m": [round(float(st.x[0]), 1), round(float(st.y[0]), 1)],
                "speed": round(float(st.speed[0]), 2)}


def _branch_state_file() -> str:
    """A per-process scratch file for expert_action's simulation state (in RAM where there is one)."""

    folder = "/dev/shm" if os.path.isdir("/dev/shm") else tempfile.gettempdir()
    return os.path.join(folder, f"dgmrl_sumo_branch_{os.getpid()}.xml")


def make_env(scenario: str, **kwargs: Any) -> DrivingEnv:
    """Create the environment of a catalogue scenario (kwargs as in DrivingEnv)."""
    return DrivingEnv(scenario, **kwargs)


__all__ = ["DrivingEnv", "make_env"]
