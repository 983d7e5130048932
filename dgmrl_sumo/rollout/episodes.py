"""Running whole episodes of a policy, in worker processes, with per-episode records."""
from __future__ import annotations

import multiprocessing as mp
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass
from typing import Any

from tqdm import tqdm

from dgmrl_sumo.core.errors import WorkerFailed
from dgmrl_sumo.core.interrupts import block_sigint, sigint_blocked
from dgmrl_sumo.drivers.base import Policy
from dgmrl_sumo.drivers.reference import make_reference_policy
from dgmrl_sumo.envs.driving_env import DrivingEnv
from dgmrl_sumo.scenarios.catalogue import Scenario
from dgmrl_sumo.sim.session import STEP_LENGTH_S


@dataclass
class EpisodeResult:
    seed: int
    traffic_seed: int
    success: bool
    collision: bool
    timeout: bool
    ret: float
    length: int
    time_to_goal_s: float  # NaN unless success

    def row(self) -> dict[str, Any]:
        d = asdict(self)
        d["return"] = d.pop("ret")
        return d


def make_policy(spec: str | dict) -> Policy:
    """A policy from a spec: a reference driver name, or load_policy's keywords ({"run": DIR},
    {"checkpoint": FILE}, {"prior": FILE})."""
    if isinstance(spec, str):
        return make_reference_policy(spec)
    from dgmrl_sumo.drivers.learned import load_policy  # deferred: torch

    return load_policy(**spec)


def run_episode(env, policy, seed: int, on_step=None) -> EpisodeResult:
    """One episode with `reset(seed=seed)`; `on_step(obs, action, info)` sees every step."""
    obs, info = env.reset(seed=seed)
    policy.reset(seed)
    total, steps = 0.0, 0
    traffic_seed = int(info.get("traffic_seed", -1))
    while True:
        action = policy.act(obs)
        next_obs, reward, terminated, truncated, info = env.step(action)
        if on_step is not None:
            on_step(obs, action, info)
        obs = next_obs
        total += float(reward)
        steps += 1
        if terminated or truncated:
            break
    success = bool(info.get("is_success", False))
    return EpisodeResult(
        seed=seed, traffic_seed=traffic_seed, success=success, collision=bool(info.get("collision", False)),
        timeout=bool(truncated and not terminated), ret=total, length=int(info.get("episode_steps", steps)),
        time_to_goal_s=info.get("episode_steps", steps) * STEP_LENGTH_S if success else float("nan"),
    )


def drive_episodes(scenario: str, policy: Policy, seeds: list[int], env_kwargs: dict, progress: bool = False,
                   desc: str = "episodes") -> list[EpisodeResult]:
    """EpisodeResults of a policy object driving the training-traffic episodes of `seeds`, in this process."""
    env = DrivingEnv(scenario, split="train", **env_kwargs)
    return [run_episode(env, policy, seed) for seed in tqdm(seeds, desc=desc, disable=not progress, unit="ep")]


_WORKER: dict[str, Any] = {}


def _make_env_and_policy(scenario: str, policy_spec, env_kwargs: dict):
    """The (DrivingEnv, policy) pair one process runs episodes with."""
    policy = make_policy(policy_spec)
    return DrivingEnv(scenario, **{**env_kwargs, **getattr(policy, "env_kwargs", {})}), policy


def _init_worker(scenario: str, policy_spec, env_kwargs: dict) -> None:
    """Pool initializer. It never raises: a failure is kept and raised by the worker's first episode,
    so that it reaches the parent (an initializer that raises only prints a traceback in the worker)."""
    block_sigint()  # also where the forkserver predates sigint_blocked: Ctrl-C is the parent's to handle
    import torch  # deferred: a pool of reference drivers needs no torch until here

    torch.set_num_threads(1)
    try:
        _WORKER["env"], _WORKER["policy"] = _make_env_and_policy(scenario, policy_spec, env_kwargs)
    except Exception as exc:  # noqa: BLE001 - handed to the parent by _episode_in_worker
        _WORKER["error"] = exc


def _episode_in_worker(seed: int) -> EpisodeResult:
    if "error" in _WORKER:
        raise _WORKER["error"]
    return run_episode(_WORKER["env"], _WORKER["policy"], seed)


def iter_episodes(scenario: str | Scenario, policy_spec, seeds: list[int], workers: int = 2,
                  env_kwargs: dict | None = None) -> Iterator[EpisodeResult]:
    """Episodes of `policy_spec` for each seed, in seed order; each episode depends only on its seed.
    `scenario`: a catalogue name, or a Scenario (one a distribution shift made).

    The policy and env are built here at once, so a bad checkpoint or option fails before any
    episode (or progress bar); a worker that cannot start fails the iteration with its error, and
    one that dies with WorkerFailed, never a retry.
    """
    env_kwargs = dict(env_kwargs or {})
    env, policy = _make_env_and_policy(scenario, policy_spec, env_kwargs)
    if workers <= 1:
        import torch  # deferred: see _init_worker

        torch.set_num_threads(1)  # as in a worker: the same actions whatever the number of workers
        return (run_episode(env, policy, s) for s in seeds)
    env.close()
    return _episodes_in_workers(scenario, policy_spec, seeds, workers, env_kwargs)


def _episodes_in_workers(scenario: str | Scenario, policy_spec, seeds: list[int], workers: int,
                         env_kwargs: dict) -> Iterator[EpisodeResult]:
    pool = ProcessPoolExecutor(workers, mp_context=mp.get_context("forkserver"), initializer=_init_worker,
                               initargs=(scenario, policy_spec, env_kwargs))
    try:
        with sigint_blocked():  # map starts the workers: on Ctrl-C they finish their episode and shut down
            results = pool.map(_episode_in_worker, seeds)
        yield from results
    except BrokenProcessPool:
        raise WorkerFailed(f"{getattr(scenario, 'name', scenario)}: an episode worker process died (killed, or SUMO crashed)") from None
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
