"""What an observation and an action are: the one source of the frame layout and the action map.

An observation is a stack of history, oldest first: ``bev`` holds BEV_FRAMES RGB frames (9
channels), the graph keys hold GRAPH_STEPS snapshots. A *frame* is the part that is new at a step:
the leading-axis slice of FRAME_CHANNELS[key] (the buffer, the demo files and the env agree on it).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces

from dgmrl_sumo.core.errors import UserInputError

BEV_FRAMES = 3
GRAPH_STEPS = 7
BEV_CHANNELS_PER_FRAME = 3
BEV_SIZE_PX = 80
BEV_M_PER_PX = 0.4
OBS_KEYS = ("bev", "node_features", "adjacency", "node_mask")
#: leading-axis size of one frame, per key
FRAME_CHANNELS = {"bev": BEV_CHANNELS_PER_FRAME, "node_features": 1, "adjacency": 1, "node_mask": 1}
#: frames per observation, per key
HISTORY = {"bev": BEV_FRAMES, "node_features": GRAPH_STEPS, "adjacency": GRAPH_STEPS, "node_mask": GRAPH_STEPS}

#: the action: (target speed, lane change), each in [-1, 1]
ACTION_DIM = 2
MAX_SPEED = 10.0  # m/s at action a0 = +1
LANE_CHANGE_THRESHOLD = 1.0 / 3.0
#: env options a trained policy depends on (the config's `env` section)
OBS_SETTINGS = ("n_nodes", "radius", "tau", "density")
#: DrivingEnv's values of OBS_SETTINGS (density None: the scenario's own)
OBS_DEFAULTS = {"n_nodes": 10, "radius": 40.0, "tau": 10.0, "density": None}


def check_obs_keys(keys) -> tuple[str, ...]:
    """`keys` as a tuple in OBS_KEYS order; an unknown or missing key is a UserInputError."""
    keys = tuple(keys)
    unknown = [k for k in keys if k not in OBS_KEYS]
    if unknown or not keys:
        raise UserInputError(f"obs_keys: {unknown or 'none'} (choose one or more of {', '.join(OBS_KEYS)})")
    return tuple(k for k in OBS_KEYS if k in keys)


def observation_space(n_nodes: int, n_features: int, keys: tuple[str, ...] = OBS_KEYS) -> spaces.Dict:
    """The Dict space of one observation (of the keys asked for)."""
    full = {
        "bev": spaces.Box(0, 255, (BEV_CHANNELS_PER_FRAME * BEV_FRAMES, BEV_SIZE_PX, BEV_SIZE_PX), np.uint8),
        "node_features": spaces.Box(0.0, 1.0, (GRAPH_STEPS, n_nodes, n_features), np.float32),
        "adjacency": spaces.Box(0.0, 1.0, (GRAPH_STEPS, n_nodes, n_nodes), np.float32),
        "node_mask": spaces.Box(0.0, 1.0, (GRAPH_STEPS, n_nodes), np.float32),
    }
    return spaces.Dict({k: full[k] for k in keys})


def newest_frames(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The part of an observation that is new at this step (the graph keys lose their history axis)."""
    return {"bev": obs["bev"][-BEV_CHANNELS_PER_FRAME:], "node_features": obs["node_features"][-1],
            "adjacency": obs["adjacency"][-1], "node_mask": obs["node_mask"][-1]}


def action_to_controls(action: np.ndarray) -> tuple[float, int]:
    """Map a normalised action in [-1, 1]^2 to (target speed m/s, relative lane change).

    Values outside [-1, 1] are clipped; NaN or infinite values raise ValueError.
    """
    a = np.asarray(action, dtype=np.float64).reshape(ACTION_DIM)
    a0, a1 = float(a[0]), float(a[1])
    if not (math.isfinite(a0) and math.isfinite(a1)):
        raise ValueError(f"action: must be finite, got {a.tolist()}")
    speed = (min(max(a0, -1.0), 1.0) + 1.0) * 0.5 * MAX_SPEED
    lane = 1 if a1 > LANE_CHANGE_THRESHOLD else (-1 if a1 < -LANE_CHANGE_THRESHOLD else 0)
    return speed, lane


def controls_to_action(speed: float, lane_change: int) -> np.ndarray:
    """The normalised action that asks for `speed` and `lane_change` (inverse of action_to_controls)."""
    return np.array([np.clip(speed / MAX_SPEED * 2.0 - 1.0, -1.0, 1.0), float(np.sign(lane_change))], dtype=np.float32)


def env_kwargs_of(config: dict) -> dict[str, Any]:
    """DrivingEnv options of a training config's `env` section that shape what a policy sees
    (graph size, radius, tau, density); the step cap and split belong to the caller."""
    env = config.get("env", {})
    kwargs = {k: env[k] for k in OBS_SETTINGS if env.get(k) is not None}
    if not env.get("density"):
        kwargs.pop("density", None)
    return kwargs


def decision_kwargs_of(config: dict) -> dict[str, Any]:
    """DrivingEnv options of a config that shape how a policy acts but not what a frame holds:
    the decision interval (`env.action_repeat`, 0.1 s steps per decision; left out at 1).
    Demonstrations and priors do not depend on it (their frames stay 0.1 s apart)."""
    repeat = config.get("env", {}).get("action_repeat", 1)
    if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 1:
        raise UserInputError(f"env.action_repeat: must be an integer >= 1, got {repeat!r}")
    return {"action_repeat": repeat} if repeat != 1 else {}


def obs_settings_tag(env_kwargs: dict) -> str:
    """A file-name suffix for the observation settings in `env_kwargs` that differ from DrivingEnv's
    ('' when none do, e.g. '_n_nodes16_radius60'): recordings made with other settings hold other
    observations, so they go to other files."""
    parts = [f"{k}{env_kwargs[k]:g}" if isinstance(env_kwargs[k], (int, float)) else f"{k}-{env_kwargs[k]}"
             for k in OBS_SETTINGS if env_kwargs.get(k) is not None and env_kwargs[k] != OBS_DEFAULTS[k]]
    return "".join(f"_{p}" for p in parts)
