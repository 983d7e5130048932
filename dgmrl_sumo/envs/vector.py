"""Vector env over worker processes, one libsumo per worker, restarting workers that die.

gymnasium's AsyncVectorEnv cannot replace a worker that segfaults or is killed, so this is a small
`gymnasium.vector.VectorEnv` of our own with the same interface. Episodes reset automatically in
the same step (Stable-Baselines3 style): when env i finishes, `obs[i]` is the first observation of
its next episode and `infos["final_obs"][i]` the last one of the finished episode. When a worker
dies, it is restarted and the caller sees its episode truncated (`infos["worker_restarted"][i]`).

Observations travel through shared memory (each worker writes its slot, the parent copies the
batch out); the pipes carry only actions, rewards, flags and info dicts, which keeps the parent's
share of the two CPU cores small.
"""
from __future__ import annotations

import multiprocessing as mp
import os
import pickle
import select
import sys
import time
import traceback
from typing import Any

import gymnasium as gym
import numpy as np

from dgmrl_sumo.envs.driving_env import DrivingEnv
from dgmrl_sumo.envs.wrappers import SpeedBonus

_POLL_MS = 500
# After answering, a worker polls for the next command this long before it blocks: on this kind of
# machine (2 vCPUs) a process that sleeps between 0.3 ms steps comes back with cold caches and runs
# each step ~1.5x slower; spinning (yielding the CPU to anything runnable) avoids most of that.
DEFAULT_SPIN_US = 1000.0


def _dumps(msg) -> bytes:
    # plain pickle: multiprocessing's ForkingPickler costs ~10x more per small message
    return pickle.dumps(msg, protocol=pickle.HIGHEST_PROTOCOL)


def _shared_views(buffers: dict, space: gym.spaces.Dict, n_envs: int) -> dict[str, np.ndarray]:
    """numpy views (n_envs, *shape) of the shared observation buffers."""
    return {k: np.frombuffer(buffers[k], dtype=space[k].dtype).reshape((n_envs,) + space[k].shape)
            for k in space.spaces}


def _wait_for_command(poller, spin_s: float) -> None:
    """Spin (yielding) for up to spin_s seconds until the pipe has data; the caller then blocks."""
    if spin_s <= 0 or poller.poll(0):
        return
    deadline = time.perf_counter() + spin_s
    while time.perf_counter() < deadline:
        os.sched_yield()
        if poller.poll(0):
            return


def _worker(conn, env_kwargs: dict, buffers: dict, index: int, n_envs: int, spin_s: float = 0.0,
            speed_bonus: float = 0.0) -> None:
    if "torch" in sys.modules:  # only when the start method copied it in: the env itself uses numpy
        sys.modules["torch"].set_num_threads(1)

    env = None
    try:
        env = DrivingEnv(**env_kwargs)
        if speed_bonus:  # shaped here, before a finished episode's reset
            env = SpeedBonus(env, speed_bonus)
        views = _shared_views(buffers, env.observation_space, n_envs)

        def publish(obs: dict) -> None:
            for k, v in views.items():
                v[index] = obs[k]

        def send(msg) -> None:
            conn.send_bytes(_dumps(msg))

        poller = select.poll()
        poller.register(conn.fileno(), select.POLLIN)
        while True:
            _wait_for_command(poller, spin_s)
            cmd, arg = pickle.loads(conn.recv_bytes())
            if cmd == "reset":
                obs, info = env.reset(seed=arg)
                publish(obs)
                send(("ok", dict(info, episode_seed=arg)))
            elif cmd == "replay":
                # Rebuild an episode in progress: same seed, same actions (the env is deterministic).
                seed, actions = arg
                obs, info = env.reset(seed=seed)
                for a in actions:
                    obs, _, terminated, truncated, _ = env.step(a)
                    if terminated or truncated:
                        raise RuntimeError("replayed episode ended early: the environment is not deterministic")
                publish(obs)
                send(("ok", dict(info, episode_seed=seed)))
            elif cmd == "step":
                obs, reward, terminated, truncated, info = env.step(np.asarray(arg, dtype=np.float32))
                if terminated or truncated:
                    # Every episode gets an explicit seed drawn from the env's RNG, so that an episode
                    # in progress can be rebuilt on resume (see "replay").
                    next_seed = int(env.np_random.integers(2**31 - 1))
                    info = dict(info, final_obs=obs)
                    obs, reset_info = env.reset(seed=next_seed)
                    info["reset_info"] = dict(reset_info, episode_seed=next_seed)
                publish(obs)
                send(("ok", (reward, terminated, truncated, info)))
            elif cmd == "close":
                send(("ok", None))
                break
            else:
                send(("error", f"unknown command {cmd!r}"))
    except (EOFError, KeyboardInterrupt, BrokenPipeError):
        pass
    except Exception as exc:  # noqa: BLE001 - forwarded to the parent
        try:
            conn.send_bytes(_dumps(("error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")))
        except Exception:  # noqa: BLE001
            pass
    finally:
        if env is not None:
            env.close()


class WorkerDied(Exception):
    pass


class SumoVectorEnv(gym.vector.VectorEnv):
    """`n_envs` DrivingEnv copies in worker processes (forkserver), restarted when they die.

    `spin_us`: how long an idle worker polls for its next command before it blocks (0: block at
    once); by default DEFAULT_SPIN_US when every worker can have a CPU of its own, else 0.
    `speed_bonus`: the workers' envs are wrapped in envs.wrappers.SpeedBonus (when not 0).
    """

    def __init__(self, env_kwargs: dict, n_envs: int, context: str = "forkserver",
                 spin_us: float | None = None, speed_bonus: float = 0.0) -> None:
        if int(n_envs) < 1:
            raise ValueError("n_envs must be >= 1")
        probe = DrivingEnv(**env_kwargs)  # validates the files and options here, before any worker
        if speed_bonus:
            SpeedBonus(probe, speed_bonus)
        self.speed_bonus = float(speed_bonus)
        self.single_observation_space = probe.observation_space
        self.single_action_space = probe.action_space
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, n_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, n_envs)
        self.num_envs = int(n_envs)
        self.metadata = {"autoreset_mode": "same-step"}
        self.env_kwargs = dict(env_kwargs)
        if spin_us is None:
            spin_us = DEFAULT_SPIN_US if self.num_envs <= (os.cpu_count() or 1) else 0.0
        self._spin_s = max(0.0, float(spin_us)) * 1e-6
        self._ctx = mp.get_context(context)
        space = self.single_observation_space
        # one shared block per observation key, (n_envs, *shape): workers write, the parent copies out
        self._buffers = {k: self._ctx.RawArray("B", self.num_envs * int(np.prod(space[k].shape)) * space[k].dtype.itemsize)
                         for k in space.spaces}
        self._views = _shared_views(self._buffers, space, self.num_envs)
        self._procs: list[Any] = [None] * self.num_envs
        self._conns: list[Any] = [None] * self.num_envs
        self._pollers: list[Any] = [None] * self.num_envs
        self._last_batch: dict[str, np.ndarray] | None = None
        self._alive = [True] * self.num_envs
        self.restarts = [0] * self.num_envs
        self._base_seed = 0
        for i in range(self.num_envs):
            self._start(i)

    # --- workers ----------------------------------------------------------------------------------
    def _start(self, i: int) -> None:
        parent, child = self._ctx.Pipe()
        proc = self._ctx.Process(target=_worker, args=(child, self.env_kwargs, self._buffers, i, self.num_envs, self._spin_s,
                                                            self.speed_bonus),
                                 daemon=True)
        proc.start()
        child.close()
        self._procs[i], self._conns[i] = proc, parent
        poller = select.poll()
        poller.register(parent.fileno(), select.POLLIN)
        self._pollers[i] = poller

    def _recv(self, i: int):
        conn, proc = self._conns[i], self._procs[i]
        # a select.poll object per pipe: Connection.poll builds a selector on every call
        while not self._pollers[i].poll(_POLL_MS):
            if not proc.is_alive():
                raise WorkerDied(i)
        try:
            status, payload = pickle.loads(conn.recv_bytes())
        except (EOFError, ConnectionResetError, OSError):
            raise WorkerDied(i) from None
        if status == "error":
            raise RuntimeError(f"env worker {i} failed: {payload}")
        return payload

    def _send(self, i: int, msg) -> None:
        try:
            self._conns[i].send_bytes(_dumps(msg))
        except (BrokenPipeError, ConnectionResetError, OSError):
            raise WorkerDied(i) from None

    def _restart_and_reset(self, i: int) -> dict:
        proc = self._procs[i]
        if proc is not None and proc.is_alive():
            proc.kill()
        if proc is not None:
            proc.join(timeout=5)
        self._conns[i].close()
        self.restarts[i] += 1
        self._start(i)
        # A fresh, deterministic seed per (base seed, worker, restart) so runs stay reproducible.
        seed = int(np.random.SeedSequence([self._base_seed, i, self.restarts[i]]).generate_state(1)[0])
        self._send(i, ("reset", seed))
        return self._recv(i)

    def _collect_obs(self) -> dict[str, np.ndarray]:
        """A copy of the batch in shared memory (kept: the last observation of a worker that dies)."""
        obs = {k: v.copy() for k, v in self._views.items()}
        self._last_batch = obs
        return obs

    def _last_obs(self, i: int) -> dict[str, np.ndarray] | None:
        return None if self._last_batch is None else {k: v[i] for k, v in self._last_batch.items()}

    # --- gymnasium API --------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._base_seed = 0 if seed is None else int(seed)
        for i in range(self.num_envs):
            self._send(i, ("reset", None if seed is None else int(seed) + i))
        infos = []
        for i in range(self.num_envs):
            try:
                infos.append(self._recv(i))
            except WorkerDied:
                infos.append(self._restart_and_reset(i))
        return self._collect_obs(), {"reset_info": infos}

    def replay(self, seeds: list[int], action_histories: list[list[np.ndarray]]):
        """Put every env back into an episode in progress: reset with its seed, replay its actions."""
        msgs = [("replay", (int(seeds[i]), [np.asarray(a, np.float32) for a in action_histories[i]]))
                for i in range(self.num_envs)]
        for i in range(self.num_envs):
            self._send(i, msgs[i])
        infos = []
        for i in range(self.num_envs):
            try:
                infos.append(self._recv(i))
            except WorkerDied:  # one more try with a fresh worker
                self._restart_and_reset(i)
                self._send(i, msgs[i])
                infos.append(self._recv(i))
        return self._collect_obs(), {"reset_info": infos}

    def step(self, actions):
        self.step_async(actions)
        return self.step_wait()

    def step_async(self, actions) -> None:
        """Send the actions; the workers step while the caller does other work (e.g. learning)."""
        actions = np.asarray(actions, dtype=np.float32).reshape(self.num_envs, -1)
        for i in range(self.num_envs):
            try:
                self._send(i, ("step", actions[i].tolist()))
                self._alive[i] = True
            except WorkerDied:
                self._alive[i] = False

    def step_wait(self):
        n = self.num_envs
        rewards = np.zeros(n, dtype=np.float32)
        terms = np.zeros(n, dtype=bool)
        truncs = np.zeros(n, dtype=bool)
        restarted = np.zeros(n, dtype=bool)
        infos = []
        for i in range(n):
            try:
                if not self._alive[i]:
                    raise WorkerDied(i)
                r, te, tr, info = self._recv(i)
                info["worker_restarted"] = False
            except WorkerDied:
                reset_info = self._restart_and_reset(i)
                r, te, tr = 0.0, False, True
                restarted[i] = True
                info = {"final_obs": self._last_obs(i), "worker_restarted": True, "is_success": False,
                        "collision": False, "timeout": False, "reset_info": reset_info}
            rewards[i], terms[i], truncs[i] = r, te, tr
            infos.append(info)
        obs = self._collect_obs()
        return (obs, rewards, terms, truncs,
                {"final_obs": [inf.get("final_obs") for inf in infos], "infos": infos, "worker_restarted": restarted})

    def worker_pids(self) -> list[int]:
        return [p.pid for p in self._procs]

    def close(self, **kwargs) -> None:
        if self._procs[0] is None:
            return
        for i in range(self.num_envs):
            try:
                self._send(i, ("close", None))
            except WorkerDied:
                pass
        for i, proc in enumerate(self._procs):
            if proc is not None:
                proc.join(timeout=5)
                if proc.is_alive():
                    proc.kill()
                    proc.join(timeout=5)
            self._conns[i].close()
        self._procs = [None] * self.num_envs


def make_vector_env(scenario: str, n_envs: int, speed_bonus: float = 0.0, **env_kwargs: Any) -> SumoVectorEnv:
    """`n_envs` workers of a catalogue scenario; `env_kwargs` as for DrivingEnv."""
    return SumoVectorEnv({"scenario": scenario, **env_kwargs}, n_envs, speed_bonus=speed_bonus)
