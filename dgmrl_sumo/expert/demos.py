"""Recording demonstrations: successful episodes of a driver as (observation, action) pairs.

The file stores each step's newest frame only (the last BEV frame and graph snapshot) plus the
episode boundaries; `load_demos` rebuilds the stacked observations with the env's history rule
(padding at an episode's start repeats its first frame), so a file is ~4x smaller than storing
whole observations, and `np.savez_compressed` shrinks the mostly-empty images further.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.files import atomic_file
from dgmrl_sumo.core.paths import display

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


FRAME_KEYS = ("bev", "node_features", "adjacency", "node_mask", "actions")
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


def stack_frames(frames: dict[str, np.ndarray], starts: np.ndarray, bev_frames: int = 3,
                 graph_steps: int = 7) -> dict[str, np.ndarray]:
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


def load_demos(path: Path, bev_frames: int = 3, graph_steps: int = 7,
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


class ExpertLabels:
    """A driver for labelled recording: drives by `behaviour(obs, expert_action)` and keeps, for
    every observation, what SUMO's own driver would have done there (DrivingEnv.expert_action).

    behaviour is e.g. a learned policy (DAgger: PolicyBehaviour)."""

    env_kwargs: dict = {}

    def __init__(self, env, behaviour) -> None:
        self.env = env
        self.behaviour = behaviour
        self.label: np.ndarray | None = None

    def reset(self, seed: int) -> None:
        if hasattr(self.behaviour, "reset"):
            self.behaviour.reset(seed)

    def act(self, obs):
        self.label = self.env.expert_action()
        return np.asarray(self.behaviour(obs, self.label), dtype=np.float32)


class PolicyBehaviour:
    """DAgger behaviour: a policy drives (its labels come from the expert)."""

    def __init__(self, policy) -> None:
        self.policy = policy

    def reset(self, seed: int) -> None:
        self.policy.reset(seed)

    def __call__(self, obs, label):
        return self.policy.act(obs)


def _empty_episode() -> dict[str, list]:
    return {"bev": [], "node_features": [], "adjacency": [], "node_mask": [], "actions": []}


def _record_episodes(env, driver, seeds: list[int], label_of, progress: bool, desc: str):
    """Episodes of `driver`, every step's newest frames with `label_of(info)` (None: no label, the
    step is kept unlabelled). Returns (episodes, EpisodeResults)."""
    from tqdm import tqdm

    from dgmrl_sumo.rollout import run_episode

    episodes, results = [], []
    for seed in tqdm(seeds, desc=f"{desc} {env.scenario.name}", disable=not progress, unit="ep"):
        steps = {**_empty_episode(), LABELLED: []}

        def on_step(obs, action, info, steps=steps):
            for k, v in newest_frames(obs).items():
                steps[k].append(v)
            label = label_of(info)
            steps["actions"].append(np.zeros(2, np.float32) if label is None else label)
            steps[LABELLED].append(label is not None)

        results.append(run_episode(env, driver, seed, on_step=on_step))
        episodes.append(steps)
    return episodes, results


def record_labelled(scenario: str, behaviour, seeds: list[int], env_kwargs: dict | None = None,
                    progress: bool = True, desc: str = "labelled") -> tuple[list[dict[str, list]], list]:
    """Episodes driven by `behaviour(obs, expert_action)` on training traffic, every step labelled
    with the expert's action; all episodes are kept (failed ones hold the recovery states).
    Returns (episodes, EpisodeResults)."""
    from dgmrl_sumo.envs.driving_env import DrivingEnv

    env = DrivingEnv(scenario, split="train", **(env_kwargs or {}))
    driver = ExpertLabels(env, behaviour)
    return _record_episodes(env, driver, seeds, lambda info: driver.label, progress, desc)


class ExpertPusher:
    """A driver for DART-style recording with SUMO's own driver: now and then (probability `rate` per
    step) the ego is pushed for `steps` steps to a target speed off the expert's (current speed +
    N(0, sigma) m/s), then handed back, so the recording shows the expert recovering from states
    it would not drive into by itself. Labels come from the expert's own steps only (no branching)."""

    env_kwargs = {"ego_driver": "sumo"}

    def __init__(self, env, sigma: float, rate: float = 1 / 30, steps: int = 10) -> None:
        self.env, self.sigma, self.rate, self.steps = env, float(sigma), float(rate), int(steps)
        self.rng = np.random.default_rng(0)
        self.left = 0

    def reset(self, seed: int) -> None:
        self.rng = np.random.default_rng([seed, 11])
        self.left = 0

    def act(self, obs):
        if self.left == 0 and self.rng.random() < self.rate:
            self.left = self.steps
            self.env.push(float(self.env.states.speed[0] + self.rng.normal(0.0, self.sigma)))
        elif self.left == 1:
            self.env.push(None)
        self.left = max(self.left - 1, 0)
        return np.zeros(2, dtype=np.float32)  # ignored: SUMO (or the push) drives


def record_pushed(scenario: str, sigma: float, seeds: list[int], env_kwargs: dict | None = None,
                  progress: bool = True) -> tuple[list[dict[str, list]], list]:
    """Episodes of SUMO's driver with DART-style pushes (ExpertPusher); every episode is kept, the
    pushed steps marked unlabelled. Returns (episodes, EpisodeResults)."""
    from dgmrl_sumo.envs.driving_env import DrivingEnv

    env = DrivingEnv(scenario, split="train", **{**(env_kwargs or {}), **ExpertPusher.env_kwargs})
    return _record_episodes(env, ExpertPusher(env, sigma), seeds, lambda info: info.get("expert_action"),
                            progress, "pushed expert")


def record_demos(scenario: str, episodes: int, out: Path, seed: int = 0, driver: str = "expert",
                 max_attempts_factor: int = 3, progress: bool = True) -> dict:
    """Record `episodes` successful episodes of `driver` on training traffic into `out`.

    Reset seeds are seed, seed + 1, ...; failed episodes are skipped (their seeds are not reused)."""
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
            raise UserInputError(f"--driver {driver}: succeeded in only {len(kept)} of {attempts} episodes on "
                                 f"{scenario}, too few to record {episodes}")
        steps = _empty_episode()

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
