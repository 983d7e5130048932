"""`soak`: thousands of short episodes through one env process and through the vector env, with a
worker killed (SIGKILL) now and then. A benchmark, not a test: it reports episodes/s, resident
memory (Linux /proc) at the start and the end, and how every episode ended.

An episode must end with exactly one of success, collision or timeout; in the vector env an
episode cut short by a killed worker is counted as `killed` instead (the env reports it truncated
with `worker_restarted`). Random actions and a short step cap (--max-steps) keep episodes cheap,
so nearly all of them time out; what is soaked is the reset path (libsumo.load, warm-up traffic,
ego insertion), the observation code and worker restarts. Memory is sampled after the first
episode and after every tenth of the episodes; "start" is the sample after the first tenth
(WARMUP_FRACTION: caches filled, SUMO's and the allocator's pools at their working size), and the
growth from there to the end must stay under MAX_RSS_GROWTH.
"""
from __future__ import annotations

import json
import os
import signal
import time
from collections import Counter

import numpy as np

from dgmrl_sumo.envs.driving_env import DrivingEnv
from dgmrl_sumo.envs.spec import ACTION_DIM
from dgmrl_sumo.envs.vector import SumoVectorEnv

MAX_RSS_GROWTH = 0.05
WARMUP_FRACTION = 0.1
OUTCOMES = ("success", "collision", "timeout")


def rss_mib(pid: int | None = None) -> float:
    """Resident memory of a process in MiB (VmRSS of /proc/<pid>/status); NaN where unavailable."""
    try:
        with open(f"/proc/{pid or os.getpid()}/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def outcome(info: dict) -> str:
    """success, collision or timeout when exactly one of them is set; otherwise "ambiguous"."""
    flags = [bool(info.get("is_success")), bool(info.get("collision")), bool(info.get("timeout"))]
    return OUTCOMES[flags.index(True)] if sum(flags) == 1 else "ambiguous"


class _Meter:
    """Episode counts, timing and memory of one soak part (memory of the given pids)."""

    def __init__(self, episodes: int, pids) -> None:
        self.episodes, self.pids = episodes, pids
        self.warmup = max(1, int(episodes * WARMUP_FRACTION))
        self.outcomes: Counter = Counter()
        self.done = 0
        self.rss_start = self.t_start = None
        self.rss_curve: list[float] = []  # after the first episode, then after every tenth

    def count(self, kind: str) -> None:
        self.outcomes[kind] += 1
        self.done += 1
        if self.done == 1 or self.done % self.warmup == 0:
            self.rss_curve.append(round(self._rss(), 1))
        if self.done == self.warmup:
            self.rss_start, self.t_start = self._rss(), time.perf_counter()

    def _rss(self) -> float:
        return sum(rss_mib(p) for p in self.pids())

    def result(self, **extra) -> dict:
        rss_end, seconds = self._rss(), time.perf_counter() - self.t_start
        growth = rss_end / self.rss_start - 1.0
        return {"episodes": self.done, "episodes_per_s": round((self.done - self.warmup) / seconds, 1),
                "rss_start_mib": round(self.rss_start, 1), "rss_end_mib": round(rss_end, 1),
                "rss_growth": round(growth, 4), "rss_curve_mib": self.rss_curve,
                "rss_kib_per_episode": round((rss_end - self.rss_start) * 1024 / (self.done - self.warmup), 2),
                "outcomes": dict(self.outcomes),
                "ok": bool(growth < MAX_RSS_GROWTH and not self.outcomes["ambiguous"]), **extra}


def soak_single(scenario: str, episodes: int, max_steps: int, seed: int = 0) -> dict:
    """`episodes` episodes of random actions through one DrivingEnv in this process."""

    env = DrivingEnv(scenario, max_steps=max_steps)
    rng = np.random.default_rng(seed)
    meter = _Meter(episodes, lambda: [os.getpid()])
    for e in range(episodes):
        env.reset(seed=seed + e)
        terminated = truncated = False
        while not (terminated or truncated):
            _, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, ACTION_DIM).astype(np.float32))
        meter.count(outcome(info))
    env.close()
    return meter.result()


def soak_vector(scenario: str, episodes: int, max_steps: int, workers: int, kill_every: int, seed: int = 0) -> dict:
    """Episodes of random actions through SumoVectorEnv until `episodes` have ended, SIGKILLing
    worker k mod `workers` every `kill_every` vector steps. Memory: parent and workers together."""

    venv = SumoVectorEnv({"scenario": scenario, "max_steps": max_steps}, workers)
    rng = np.random.default_rng(seed)
    meter = _Meter(episodes, lambda: [os.getpid(), *venv.worker_pids()])
    kills = steps = 0
    try:
        venv.reset(seed=seed)
        while meter.done < episodes:
            _, _, terms, truncs, infos = venv.step(rng.uniform(-1, 1, (workers, ACTION_DIM)))
            steps += 1
            for i in np.flatnonzero(terms | truncs):
                meter.count("killed" if infos["worker_restarted"][i] else outcome(infos["infos"][i]))
            if steps % kill_every == 0:
                os.kill(venv.worker_pids()[kills % workers], signal.SIGKILL)
                kills += 1
        result = meter.result(workers=workers, kills=kills, restarts=sum(venv.restarts))
    finally:
        venv.close()
    result["ok"] = result["ok"] and result["restarts"] >= kills - 1  # the last kill may not be seen yet
    return result


def soak(scenario: str = "roundabout_medium", episodes: int = 5000, max_steps: int = 20, workers: int = 2,
         kill_every: int = 500, seed: int = 0) -> dict:
    """Both parts, one JSON-ready dict; "ok" when both kept memory flat and every episode's end is clear."""
    start = time.perf_counter()
    single = soak_single(scenario, episodes, max_steps, seed)
    vector = soak_vector(scenario, episodes, max_steps, workers, kill_every, seed)
    return {"scenario": scenario, "max_steps": max_steps, "single": single, "vector": vector,
            "wall_s": round(time.perf_counter() - start, 1), "ok": single["ok"] and vector["ok"]}


def main_soak(args) -> int:
    result = soak(args.scenario, args.episodes, args.max_steps, args.workers, args.kill_every, args.seed)
    print(json.dumps(result))
    return 0 if result["ok"] else 1
