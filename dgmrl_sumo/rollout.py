"""Running whole episodes of a policy, in worker processes, with per-episode records."""
from __future__ import annotations

import multiprocessing as mp
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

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


def make_policy(spec: str | dict):
    """A policy from a spec: a reference driver name, or {"run": DIR} / {"checkpoint": FILE}."""
    if isinstance(spec, str):
        from dgmrl_sumo.expert import make_reference_policy

        return make_reference_policy(spec)
    from dgmrl_sumo.agents.policy import load_policy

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
        timeout=bool(truncated and not terminated), ret=total, length=steps,
        time_to_goal_s=steps * STEP_LENGTH_S if success else float("nan"),
    )


_WORKER: dict[str, Any] = {}


def _init_worker(scenario: str, policy_spec, env_kwargs: dict) -> None:
    import torch

    torch.set_num_threads(1)
    from dgmrl_sumo.envs.driving_env import DrivingEnv

    policy = make_policy(policy_spec)
    kwargs = {**env_kwargs, **getattr(policy, "env_kwargs", {})}
    _WORKER["env"] = DrivingEnv(scenario, **kwargs)
    _WORKER["policy"] = policy


def _episode_in_worker(seed: int) -> EpisodeResult:
    return run_episode(_WORKER["env"], _WORKER["policy"], seed)


def iter_episodes(scenario: str, policy_spec, seeds: list[int], workers: int = 2,
                  env_kwargs: dict | None = None) -> Iterator[EpisodeResult]:
    """Episodes of `policy_spec` for each seed, in seed order; each episode depends only on its seed."""
    env_kwargs = dict(env_kwargs or {})
    if workers <= 1:
        _init_worker(scenario, policy_spec, env_kwargs)
        for s in seeds:
            yield _episode_in_worker(s)
        return
    ctx = mp.get_context("forkserver")
    with ctx.Pool(workers, initializer=_init_worker, initargs=(scenario, policy_spec, env_kwargs)) as pool:
        yield from pool.imap(_episode_in_worker, seeds)


def summarise(results: list[EpisodeResult]) -> dict[str, float]:
    n = len(results)
    ttg = [r.time_to_goal_s for r in results if r.success]
    return {
        "episodes": n,
        "success_rate": sum(r.success for r in results) / n if n else float("nan"),
        "collision_rate": sum(r.collision for r in results) / n if n else float("nan"),
        "timeout_rate": sum(r.timeout for r in results) / n if n else float("nan"),
        "mean_time_to_goal_s": float(np.mean(ttg)) if ttg else float("nan"),
        "mean_return": float(np.mean([r.ret for r in results])) if n else float("nan"),
    }
