"""Recording demonstrations (the file format is `dgmrl_sumo.buffers.demos`): successful expert
episodes (`record_demos`), episodes of any behaviour labelled by SUMO's driver (`record_labelled`,
DAgger) and the expert's episodes pushed off its speed now and then (`record_pushed`, DART), or
pushed to a standstill (`record_pushed(stop=True)`: how the expert sets off again)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from tqdm import tqdm

from dgmrl_sumo.buffers.demos import LABELLED, save_demos
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.drivers.reference import make_reference_policy
from dgmrl_sumo.envs.driving_env import DrivingEnv
from dgmrl_sumo.envs.spec import ACTION_DIM, newest_frames
from dgmrl_sumo.rollout.episodes import run_episode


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
    episodes, results = [], []
    for seed in tqdm(seeds, desc=f"{desc} {env.scenario.name}", disable=not progress, unit="ep"):
        steps = {**_empty_episode(), LABELLED: []}

        def on_step(obs, action, info, steps=steps):
            for k, v in newest_frames(obs).items():
                steps[k].append(v)
            label = label_of(info)
            steps["actions"].append(np.zeros(ACTION_DIM, np.float32) if label is None else label)
            steps[LABELLED].append(label is not None)

        results.append(run_episode(env, driver, seed, on_step=on_step))
        episodes.append(steps)
    return episodes, results


def record_labelled(scenario: str, behaviour, seeds: list[int], env_kwargs: dict | None = None,
                    progress: bool = True, desc: str = "labelled") -> tuple[list[dict[str, list]], list]:
    """Episodes driven by `behaviour(obs, expert_action)` on training traffic, every step labelled
    with the expert's action; all episodes are kept (failed ones hold the recovery states).
    Returns (episodes, EpisodeResults)."""
    env = DrivingEnv(scenario, split="train", **(env_kwargs or {}))
    driver = ExpertLabels(env, behaviour)
    return _record_episodes(env, driver, seeds, lambda info: driver.label, progress, desc)


class ExpertPusher:
    """A driver for DART-style recording with SUMO's own driver: now and then (probability `rate` per
    step) the ego is pushed for `steps` steps to a target speed off the expert's (current speed +
    N(0, sigma) m/s; with `to_stop`, a standstill), then handed back, so the recording shows the
    expert recovering from states it would not drive into by itself (with `to_stop`: setting off
    again from a stop it did not choose). Labels come from the expert's own steps only (no branching)."""

    env_kwargs = {"ego_driver": "sumo"}

    def __init__(self, env, sigma: float, rate: float = 1 / 30, steps: int = 10, to_stop: bool = False) -> None:
        self.env, self.sigma, self.rate, self.steps = env, float(sigma), float(rate), int(steps)
        self.to_stop = bool(to_stop)
        self.rng = np.random.default_rng(0)
        self.left = 0

    def reset(self, seed: int) -> None:
        self.rng = np.random.default_rng([seed, 11])
        self.left = 0

    def act(self, obs):
        if self.left == 0 and self.rng.random() < self.rate:
            self.left = self.steps
            offset = self.rng.normal(0.0, self.sigma)  # drawn either way: one random stream per seed
            self.env.push(0.0 if self.to_stop else float(self.env.states.speed[0] + offset))
        elif self.left == 1:
            self.env.push(None)
        self.left = max(self.left - 1, 0)
        return np.zeros(ACTION_DIM, dtype=np.float32)  # ignored: SUMO (or the push) drives


# stop pushes: one per ~5 s of driving, each braking to a standstill and holding it for 3 s in all
STOP_PUSH_RATE, STOP_PUSH_STEPS = 1 / 50, 30


def record_pushed(scenario: str, sigma: float, seeds: list[int], env_kwargs: dict | None = None,
                  progress: bool = True, stop: bool = False) -> tuple[list[dict[str, list]], list]:
    """Episodes of SUMO's driver with DART-style pushes (ExpertPusher; `stop`: pushes to a standstill,
    sigma unused); every episode is kept, the pushed steps marked unlabelled. Returns (episodes, EpisodeResults)."""
    env = DrivingEnv(scenario, split="train", **{**(env_kwargs or {}), **ExpertPusher.env_kwargs})
    pusher = (ExpertPusher(env, 0.0, STOP_PUSH_RATE, STOP_PUSH_STEPS, to_stop=True) if stop
              else ExpertPusher(env, sigma))
    return _record_episodes(env, pusher, seeds, lambda info: info.get("expert_action"),
                            progress, "stopped expert" if stop else "pushed expert")


def record_demos(scenario: str, episodes: int, out: Path, seed: int = 0, driver: str = "expert",
                 max_attempts_factor: int = 3, progress: bool = True, env_kwargs: dict | None = None) -> dict:
    """Record `episodes` successful episodes of `driver` on training traffic into `out`, observed
    with `env_kwargs` (DrivingEnv's observation settings: graph size, radius, tau, density).

    Reset seeds are seed, seed + 1, ...; failed episodes are skipped (their seeds are not reused)."""
    if episodes < 1:
        raise UserInputError(f"--episodes: must be >= 1, got {episodes}")
    policy = make_reference_policy(driver)
    env = DrivingEnv(scenario, split="train", **{**(env_kwargs or {}), **policy.env_kwargs})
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
