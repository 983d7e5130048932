"""Demonstration files: successful episodes of a driver as (observation, action) pairs.

The file stores each step's newest frame only (the last BEV frame and graph snapshot,
`envs.spec.newest_frames`) plus the episode boundaries; `load_demos` rebuilds the stacked
observations with the env's history rule (padding at an episode's start repeats its first frame),
so a file is ~4x smaller than storing whole observations, and `np.savez_compressed` shrinks the
mostly-empty images further. Recording them is `dgmrl_sumo.rollout.record`.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.files import atomic_file
from dgmrl_sumo.core.paths import display
from dgmrl_sumo.envs.spec import BEV_CHANNELS_PER_FRAME, BEV_FRAMES, GRAPH_STEPS, OBS_KEYS

FORMAT_VERSION = 1


def history_indices(episode_starts: np.ndarray, n_steps: int, length: int) -> np.ndarray:
    """(n_steps, length) frame indices, oldest first, clamped at each step's episode start."""
    starts = np.repeat(episode_starts, np.diff(np.append(episode_starts, n_steps)))
    t = np.arange(n_steps)[:, None] - np.arange(length - 1, -1, -1)[None, :]
    return np.maximum(t, starts[:, None])


FRAME_KEYS = OBS_KEYS + ("actions",)
LABELLED = "labelled"  # per step: whether `actions` holds the expert's action (False: a pushed step)


def pack_episodes(episodes: list[dict[str, list]], meta: dict) -> dict[str, np.ndarray]:
    """The arrays of a demo file: each key's per-step arrays of all episodes, episode_starts, meta."""
    lengths = np.array([len(ep["actions"]) for ep in episodes], dtype=np.int64)
    arrays = {k: np.concatenate([np.stack(ep[k]) for ep in episodes]) for k in episodes[0]}
    arrays["episode_starts"] = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    arrays["format_version"] = np.array(FORMAT_VERSION)
    for k, v in meta.items():
        arrays[f"meta_{k}"] = np.array(v)
    return arrays


def save_demos(path: Path, episodes: list[dict[str, list]], meta: dict) -> None:
    """Write episodes ({key: [per-step arrays]}, with 'actions') atomically as one .npz."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(path) as fh:
        np.savez_compressed(fh, **pack_episodes(episodes, meta))


def stack_frames(frames: dict[str, np.ndarray], starts: np.ndarray, bev_frames: int = BEV_FRAMES,
                 graph_steps: int = GRAPH_STEPS) -> dict[str, np.ndarray]:
    """Stacked observations (the env's history rule) of newest-frame arrays, with actions and starts."""
    n = len(frames["actions"])
    bev_idx = history_indices(starts, n, bev_frames)
    graph_idx = history_indices(starts, n, graph_steps)
    bev = frames["bev"][bev_idx]  # (n, frames, 3, H, W)
    return {
        "bev": bev.reshape(n, bev_frames * BEV_CHANNELS_PER_FRAME, *bev.shape[-2:]),
        "node_features": frames["node_features"][graph_idx],
        "adjacency": frames["adjacency"][graph_idx],
        "node_mask": frames["node_mask"][graph_idx],
        "actions": frames["actions"].astype(np.float32),
        LABELLED: frames[LABELLED].astype(bool) if LABELLED in frames else np.ones(n, dtype=bool),
        "episode_starts": starts,
    }


def load_demos(path: Path, bev_frames: int = BEV_FRAMES, graph_steps: int = GRAPH_STEPS,
               episodes: int | None = None) -> dict[str, np.ndarray]:
    """Stacked observations and actions of a demo file: keys bev, node_features, adjacency, node_mask,
    actions, episode_starts. `episodes`: use exactly the first that many episodes of the file (an
    error when it holds fewer)."""
    path = Path(path)
    if not path.is_file():
        raise UserInputError(f"{display(path)}: no such demonstrations file (record one with `dgmrl demos`)")
    try:
        data = np.load(path, allow_pickle=False)
        frames = {k: data[k] for k in FRAME_KEYS + (LABELLED,) if k in data.files or k in FRAME_KEYS}
        starts = data["episode_starts"]
    except Exception as exc:  # noqa: BLE001 - any unreadable file is a user error here
        raise UserInputError(f"{display(path)}: not a demonstrations file ({type(exc).__name__})") from None
    if episodes is not None:
        if episodes > len(starts):
            raise UserInputError(f"{display(path)}: holds {len(starts)} episodes, {episodes} were asked for")
        end = int(starts[episodes]) if episodes < len(starts) else len(frames["actions"])
        frames = {k: v[:end] for k, v in frames.items()}
        starts = starts[:episodes]
    return stack_frames(frames, starts, bev_frames, graph_steps)


def episodes_dataset(episodes: list[dict[str, list]]) -> dict[str, np.ndarray]:
    """Recorded episodes as load_demos arrays, without a file."""
    arrays = pack_episodes(episodes, {})
    return stack_frames({k: arrays[k] for k in FRAME_KEYS + (LABELLED,) if k in arrays}, arrays["episode_starts"])


def concat_datasets(datasets: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """One dataset of several `load_demos` results (episode starts shifted accordingly)."""
    out = {k: np.concatenate([d[k] for d in datasets]) for k in datasets[0] if k != "episode_starts"}
    offsets = np.cumsum([0] + [len(d["actions"]) for d in datasets[:-1]])
    out["episode_starts"] = np.concatenate([d["episode_starts"] + o for d, o in zip(datasets, offsets)])
    return out


class DemoStates:
    """The states of a demonstrations dataset with per-state extras (e.g. the prior's mean and std),
    sampled uniformly as torch tensors: the expert's states an actor is kept close to its prior on."""

    def __init__(self, dataset: dict[str, np.ndarray], obs_keys: tuple[str, ...], extras: dict[str, np.ndarray]):
        n = len(dataset["actions"])
        bad = [k for k, v in extras.items() if len(v) != n]
        if bad:
            raise ValueError(f"DemoStates: extras {bad} do not have one row per state ({n})")
        self.arrays = {**{k: dataset[k] for k in obs_keys}, **{k: np.asarray(v, np.float32) for k, v in extras.items()}}
        self.size = n

    def __len__(self) -> int:
        return self.size

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, torch.Tensor]:
        idx = rng.integers(0, self.size, batch_size)
        return {k: torch.from_numpy(np.ascontiguousarray(v[idx])) for k, v in self.arrays.items()}
