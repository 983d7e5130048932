"""Recording demonstrations: successful episodes of a driver as (observation, action) pairs.

The file stores each step's newest frame only (the last BEV frame and graph snapshot) plus the
episode boundaries; `load_demos` rebuilds the stacked observations with the env's history rule
(padding at an episode's start repeats its first frame), so a file is ~4x smaller than storing
whole observations, and `np.savez_compressed` shrinks the mostly-empty images further.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from dgmrl_sumo.errors import UserInputError
from dgmrl_sumo.files import atomic_file
from dgmrl_sumo.paths import display

BEV_CHANNELS_PER_FRAME = 3
FORMAT_VERSION = 1


def newest_frames(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The part of an observation that is new at this step."""
    return {
        "bev": obs["bev"][-BEV_CHANNELS_PER_FRAME:],
        "node_features": obs["node_features"][-1],
        "adjacency": obs["adjacency"][-1],
        "node_mask": obs["node_mask"][-1],
    }


def history_indices(episode_starts: np.ndarray, n_steps: int, length: int) -> np.ndarray:
    """(n_steps, length) frame indices, oldest first, clamped at each step's episode start."""
    starts = np.repeat(episode_starts, np.diff(np.append(episode_starts, n_steps)))
    t = np.arange(n_steps)[:, None] - np.arange(length - 1, -1, -1)[None, :]
    return np.maximum(t, starts[:, None])


def save_demos(path: Path, episodes: list[dict[str, list]], meta: dict) -> None:
    """Write episodes ({key: [per-step arrays]}, with 'actions') atomically as one .npz."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lengths = np.array([len(ep["actions"]) for ep in episodes], dtype=np.int64)
    arrays = {k: np.concatenate([np.stack(ep[k]) for ep in episodes]) for k in episodes[0]}
    arrays["episode_starts"] = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    arrays["format_version"] = np.array(FORMAT_VERSION)
    for k, v in meta.items():
        arrays[f"meta_{k}"] = np.array(v)
    with atomic_file(path) as fh:
        np.savez_compressed(fh, **arrays)


def load_demos(path: Path, bev_frames: int = 3, graph_steps: int = 7) -> dict[str, np.ndarray]:
    """Stacked observations and actions of a demo file: keys bev, node_features, adjacency, node_mask, actions."""
    path = Path(path)
    if not path.is_file():
        raise UserInputError(f"{display(path)}: no such demonstrations file (record one with `dgmrl demos`)")
    try:
        data = np.load(path, allow_pickle=False)
        frames = {k: data[k] for k in ("bev", "node_features", "adjacency", "node_mask", "actions")}
        starts = data["episode_starts"]
    except Exception as exc:  # noqa: BLE001 - any unreadable file is a user error here
        raise UserInputError(f"{display(path)}: not a demonstrations file ({type(exc).__name__})") from None
    n = len(frames["actions"])
    bev_idx = history_indices(starts, n, bev_frames)
    graph_idx = history_indices(starts, n, graph_steps)
    bev = frames["bev"][bev_idx]  # (n, frames, 3, H, W)
    out = {
        "bev": bev.reshape(n, bev_frames * BEV_CHANNELS_PER_FRAME, *bev.shape[-2:]),
        "node_features": frames["node_features"][graph_idx],
        "adjacency": frames["adjacency"][graph_idx],
        "node_mask": frames["node_mask"][graph_idx],
        "actions": frames["actions"].astype(np.float32),
        "episode_starts": starts,
    }
    return out


def record_demos(scenario: str, episodes: int, out: Path, seed: int = 0, driver: str = "expert",
                 max_attempts_factor: int = 3, progress: bool = True) -> dict:
    """Record `episodes` successful episodes of `driver` on training traffic into `out`."""
    from tqdm import tqdm

    from dgmrl_sumo.envs.driving_env import DrivingEnv
    from dgmrl_sumo.expert import make_reference_policy
    from dgmrl_sumo.rollout import run_episode

    if episodes < 1:
        raise UserInputError(f"--episodes: must be >= 1, got {episodes}")
    policy = make_reference_policy(driver)
    env = DrivingEnv(scenario, split="train", **policy.env_kwargs)
    kept: list[dict[str, list]] = []
    attempts = 0
    bar = tqdm(total=episodes, desc=f"demos {scenario}", disable=not progress, unit="ep")
    while len(kept) < episodes:
        if attempts >= episodes * max_attempts_factor:
            raise RuntimeError(f"{driver} succeeded in only {len(kept)} of {attempts} episodes on {scenario}")
        steps: dict[str, list] = {"bev": [], "node_features": [], "adjacency": [], "node_mask": [], "actions": []}

        def on_step(obs, action, info, steps=steps):
            for k, v in newest_frames(obs).items():
                steps[k].append(v)
            # The last step of an episode (the ego left the net) has no expert action: repeat the previous.
            fallback = steps["actions"][-1] if steps["actions"] else action
            steps["actions"].append(np.asarray(info.get("expert_action", fallback), dtype=np.float32))

        result = run_episode(env, policy, seed + attempts, on_step=on_step)
        attempts += 1
        if result.success:
            kept.append(steps)
            bar.update(1)
    bar.close()
    meta = {"scenario": scenario, "driver": driver, "episodes": episodes, "attempts": attempts, "seed": seed}
    save_demos(out, kept, meta)
    return {**meta, "transitions": int(sum(len(ep["actions"]) for ep in kept)), "path": str(out)}
