"""`bench-env`: environment throughput against raw libsumo stepping of the same traffic."""
from __future__ import annotations

import json
import os
import time

import numpy as np

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.envs.driving_env import DrivingEnv, _session
from dgmrl_sumo.envs.spec import ACTION_DIM
from dgmrl_sumo.envs.vector import make_vector_env


def _env_steps_per_s(env, steps: int, rng: np.random.Generator, seed: int) -> tuple[float, float, int]:
    """(steps per wall second, per CPU second of this process, episodes), resets included."""
    env.reset(seed=seed)
    episodes = 0
    start, cpu = time.perf_counter(), time.process_time()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, ACTION_DIM).astype(np.float32))
        if terminated or truncated:
            episodes += 1
            env.reset()
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    return steps / wall, steps / max(cpu, 1e-9), episodes


def _cpu_s_of(pids: list[int]) -> float:
    """CPU seconds (user + system) used so far by these processes (Linux /proc; 0 elsewhere)."""
    total = 0.0
    tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    for pid in pids:
        try:
            with open(f"/proc/{pid}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick
        except (OSError, IndexError, ValueError):
            pass
    return total


def _raw_sumo_steps_per_s(env, steps: int, seed: int) -> float:
    """Plain libsumo.simulationStep on the same net and traffic (ego included), no observation."""

    env.reset(seed=seed)
    session = _session()
    start = time.perf_counter()
    for _ in range(steps):
        session.step()
    return steps / (time.perf_counter() - start)


def _vector_steps_per_s(scenario: str, workers: int, steps: int, seed: int) -> tuple[float, float]:
    """(env steps per wall second over all workers, CPU ms per env step of parent + workers)."""

    venv = make_vector_env(scenario, workers)
    try:
        rng = np.random.default_rng(seed)
        venv.reset(seed=seed)
        for _ in range(20):
            venv.step(rng.uniform(-1, 1, (workers, ACTION_DIM)))
        n = max(1, steps // workers)
        pids = venv.worker_pids()
        start, cpu0, wcpu0 = time.perf_counter(), time.process_time(), _cpu_s_of(pids)
        for _ in range(n):
            venv.step(rng.uniform(-1, 1, (workers, ACTION_DIM)))
        wall = time.perf_counter() - start
        cpu = time.process_time() - cpu0 + _cpu_s_of(pids) - wcpu0
        return n * workers / wall, 1000.0 * cpu / (n * workers)
    finally:
        venv.close()


def bench_env(scenario: str, steps: int = 3000, workers: int = 1, seed: int = 0) -> dict:
    """Steps per second of the full env (random actions, one process, resets included), of raw SUMO
    stepping, and of `workers` worker processes (vector_speedup = vector / single env rate)."""

    if steps < 1:
        raise UserInputError(f"--steps: must be >= 1, got {steps}")
    if workers < 1:
        raise UserInputError(f"--workers: must be >= 1, got {workers}")
    load_before = _load_1min()
    env = DrivingEnv(scenario)
    rng = np.random.default_rng(seed)
    _env_steps_per_s(env, min(steps, 200), rng, seed)  # warm-up: caches, first SUMO start
    env_sps, env_cpu_sps, episodes = _env_steps_per_s(env, steps, rng, seed)
    sumo_sps = _raw_sumo_steps_per_s(env, steps, seed)
    result = {
        "scenario": scenario,
        "steps": steps,
        "episodes": episodes,
        "steps_per_s": round(env_sps, 1),
        "sumo_steps_per_s": round(sumo_sps, 1),
        "env_over_sumo": round(env_sps / sumo_sps, 3),
        "sim_s_per_wall_s": round(env_sps * 0.1, 1),
        "cpu_steps_per_s": round(env_cpu_sps, 1),  # per CPU second of the process: less load-dependent
    }
    if workers > 1:
        vec_sps, vec_cpu_ms = _vector_steps_per_s(scenario, workers, steps, seed)
        result.update({"workers": workers, "vector_steps_per_s": round(vec_sps, 1),
                       "vector_speedup": round(vec_sps / env_sps, 2),
                       "vector_cpu_ms_per_step": round(vec_cpu_ms, 3),
                       "cpu_ms_per_step": round(1000.0 / env_cpu_sps, 3)})
    # Wall-clock rates depend on what else runs: the 1-minute load average before and after
    # (compare with os.cpu_count(); a busy machine lowers every figure above).
    result.update({"load_1min": [load_before, _load_1min()], "cpus": os.cpu_count()})
    return result


def _load_1min() -> float | None:
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None


def main_bench_env(args) -> int:
    print(json.dumps(bench_env(args.scenario, steps=args.steps, workers=args.workers, seed=args.seed)))
    return 0
