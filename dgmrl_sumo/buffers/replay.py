"""Replay buffer that stores every observation frame once.

An observation is a stack of history: ``bev`` holds 3 RGB frames (9 channels), the graph keys hold
7 snapshots. Consecutive observations of one episode share all but their newest frame, so storing
``obs`` and ``next_obs`` in full would keep each frame up to 14 times. Here a *frame* is the newest
slice of an observation (``bev[-3:]``, ``node_features[-1]``, ``adjacency[-1]``, ``node_mask[-1]``)
and each stored frame links to the previous frame of its episode. Stacks are rebuilt at sample time
by following the links; an episode's first frame links to itself, which reproduces the env's
padding rule (missing history = the first frame repeated).

Layout: one ring of ``capacity`` frame slots shared by all env streams, written in global order.
Every frame gets a global *stamp* (0, 1, 2, ...) and lives in slot ``stamp % capacity``. A frame
that ends a step (the ``next_obs`` of a transition) also holds that transition's action, reward and
``terminated`` flag; the first frame of an episode holds no transition. The final observation of an
episode is stored like any other frame.

Overwrite rule: a frame with stamp ``s`` is present iff ``s >= n_written - capacity``. Rebuilding a
transition needs its newest frame and ``H`` ancestors (``H`` = longest history, 7), or fewer if the
episode starts earlier. The stamp of the oldest frame needed is recorded when the transition is
added (``need``), and a transition is sampled only if ``need >= n_written - capacity``. So nothing
whose frames were overwritten is ever sampled, and the check costs one comparison per slot.

``capacity`` counts frames: transitions held = capacity - episode-start frames (1 per episode).

n-step returns (``n_step`` > 1): each frame also links to the next frame of its episode, rebuilt
from the backward links, so a sampled transition can follow its episode up to ``n_step - 1`` steps
on: the reward is the discounted sum over those steps, ``next_obs`` the frame where they end and
``discounts`` gamma^m for the m steps summed. The window stops early at the episode's end and at
the stream's newest transition (a shorter window, still a valid bootstrapped target).

Extras computed by the buffer (``extras_fn``): per-frame quantities of the observation ending at a
frame (the frozen prior's mean/std) are computed in chunks of ``extras_chunk`` consecutive stamps,
from stacks rebuilt here, once the chunk's last frame is written: one batched forward instead of one
per step. A transition is sampled only once its frames' extras exist, so the newest
``< extras_chunk`` transitions wait for their chunk. Chunk boundaries depend on stamps alone, so an
interrupted and resumed run computes exactly the same batches.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from dgmrl_sumo.envs.spec import FRAME_CHANNELS


def space_spec(obs_space: Any) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """``{key: (shape, dtype)}`` from a gymnasium Dict space or such a mapping."""
    spaces = getattr(obs_space, "spaces", obs_space)
    out = {}
    for key, sp in spaces.items():
        if hasattr(sp, "shape") and hasattr(sp, "dtype"):
            out[key] = (tuple(int(d) for d in sp.shape), np.dtype(sp.dtype))
        else:
            shape, dtype = sp
            out[key] = (tuple(int(d) for d in shape), np.dtype(dtype))
    return out


@dataclass
class Batch:
    """A sampled minibatch; all torch tensors on the buffer's device.

    ``obs``/``next_obs``: dicts of stacked observations, same dtypes as the obs space (bev uint8).
    ``actions`` (B, act_dim) float32; ``rewards`` and ``dones`` (B,) float32, ``dones`` is
    ``terminated`` (truncated steps bootstrap). ``extras``/``next_extras``: per-frame extras
    (see ``ReplayBuffer(extras=...)``) belonging to ``obs`` / ``next_obs``. ``discounts`` (B,):
    the factor of the bootstrapped value of ``next_obs`` (gamma^m for an m-step return), or None
    for one-step transitions (the learner's own gamma).
    """

    obs: dict[str, torch.Tensor]
    actions: torch.Tensor
    rewards: torch.Tensor
    next_obs: dict[str, torch.Tensor]
    dones: torch.Tensor
    extras: dict[str, torch.Tensor] = field(default_factory=dict)
    next_extras: dict[str, torch.Tensor] = field(default_factory=dict)
    discounts: torch.Tensor | None = None


class ReplayBuffer:
    """Frame-deduplicated replay buffer for a vector env with ``n_envs`` interleaved streams.

    Args:
        capacity: number of frame slots (about the number of transitions held).
        obs_space: gymnasium Dict (or ``{key: (shape, dtype)}``) of ONE env's observation.
        act_dim: action size.
        n_envs: number of parallel env streams passed to each ``add``.
        device: torch device of sampled batches.
        frame_channels: leading-axis slices per frame for keys with history (default bev 3, the
            graph keys 1). Any other key is stored whole per frame (history 1).
        extras: optional per-frame float32 quantities ``{name: shape}`` that belong to the
            observation ending at that frame (e.g. cached prior mean/std of a frozen prior).
        check_consistency: verify on each ``add`` that ``obs`` equals the stack rebuilt from the
            stream's stored frames (catches a caller that mixes up autoreset; costs a rebuild).
        extras_fn: optional function from a batch of observations (numpy dict) to the
            ``extras`` of each; the buffer then computes extras itself in chunks of
            ``extras_chunk`` frames (see the module doc) and ``add`` takes none.
        n_step: transitions sampled as n-step returns discounted by ``gamma`` (see the module doc);
            1 gives the stored one-step transitions.
        gamma: the learner's discount, needed (only) with ``n_step`` > 1.
    """

    def __init__(
        self,
        capacity: int,
        obs_space: Any,
        act_dim: int,
        n_envs: int = 1,
        device: str | torch.device = "cpu",
        frame_channels: Mapping[str, int] | None = None,
        extras: Mapping[str, tuple[int, ...]] | None = None,
        check_consistency: bool = False,
        extras_fn: Callable[[Mapping[str, np.ndarray]], Mapping[str, np.ndarray]] | None = None,
        extras_chunk: int = 32,
        n_step: int = 1,
        gamma: float | None = None,
    ):
        if capacity < 2:
            raise ValueError("capacity must be >= 2")
        if n_envs < 1:
            raise ValueError("n_envs must be >= 1")
        if n_step < 1:
            raise ValueError(f"n_step must be >= 1, got {n_step}")
        if n_step > 1 and gamma is None:
            raise ValueError("n_step > 1 needs the learner's gamma")
        self.n_step, self.gamma = int(n_step), gamma
        self.capacity = int(capacity)
        self.act_dim = int(act_dim)
        self.n_envs = int(n_envs)
        self.device = torch.device(device)
        self.check_consistency = check_consistency
        self.spec = space_spec(obs_space)
        fc = dict(FRAME_CHANNELS if frame_channels is None else frame_channels)

        self.frame_ch: dict[str, int] = {}  # slices per frame along axis 0 (0 = no history axis)
        self.hist: dict[str, int] = {}
        self.frames: dict[str, np.ndarray] = {}
        for key, (shape, dtype) in self.spec.items():
            if key in fc and len(shape) >= 1:
                c = int(fc[key])
                if c < 1 or shape[0] % c:
                    raise ValueError(f"{key}: leading dim {shape[0]} is not a multiple of {c}")
                self.frame_ch[key], self.hist[key] = c, shape[0] // c
                fshape = (c,) + shape[1:]
            else:
                self.frame_ch[key], self.hist[key] = 0, 1
                fshape = shape
            self.frames[key] = np.zeros((self.capacity,) + fshape, dtype=dtype)
        self.H = max(self.hist.values())  # ancestors needed by a transition

        self.extra_spec = {k: tuple(v) for k, v in (extras or {}).items()}
        self.extras = {
            k: np.zeros((self.capacity,) + s, np.float32) for k, s in self.extra_spec.items()
        }
        self.prev = np.zeros(self.capacity, np.int64)  # stamp of previous frame (self at start)
        self.succ = np.full(self.capacity, -1, np.int64)  # stamp of the next frame of its episode, -1 = none yet
        self.stamp = np.full(self.capacity, -1, np.int64)  # stamp held by the slot
        self.need = np.zeros(self.capacity, np.int64)  # oldest stamp the transition needs
        self.has_tr = np.zeros(self.capacity, bool)
        self.actions = np.zeros((self.capacity, self.act_dim), np.float32)
        self.rewards = np.zeros(self.capacity, np.float32)
        self.terminated = np.zeros(self.capacity, bool)
        self.truncated = np.zeros(self.capacity, bool)
        if extras_fn is not None and not self.extra_spec:
            raise ValueError("extras_fn needs extras={name: shape}")
        if extras_fn is not None and not 1 <= extras_chunk < self.capacity - self.H:
            raise ValueError(f"extras_chunk must be in [1, capacity - {self.H}), got {extras_chunk}")
        self.extras_fn = extras_fn
        self.extras_chunk = int(extras_chunk)
        self.n_written = 0
        self.extras_upto = 0  # extras_fn mode: every frame with a lower stamp has its extras
        # per stream: stamps of the current episode's last H+1 frames (oldest first), [] = none
        self._recent: list[list[int]] = [[] for _ in range(self.n_envs)]

    # ------------------------------------------------------------------ writing
    def _write_frame(self, obs: Mapping[str, np.ndarray], i: int, prev: int | None,
                     extras: Mapping[str, np.ndarray] | None) -> int:
        s = self.n_written
        slot = s % self.capacity
        for key, arr in self.frames.items():
            c = self.frame_ch[key]
            arr[slot] = obs[key][i, -c:] if c else obs[key][i]
        if self.extras_fn is None:
            for key, arr in self.extras.items():
                if extras is None or key not in extras:
                    raise ValueError(f"add: missing extra '{key}'")
                arr[slot] = extras[key][i]
        self.stamp[slot] = s
        self.prev[slot] = s if prev is None else prev
        self.succ[slot] = -1
        if prev is not None:
            self.succ[prev % self.capacity] = s
        self.has_tr[slot] = False
        self.n_written += 1
        return slot

    def add(
        self,
        obs: Mapping[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        next_obs: Mapping[str, np.ndarray],
        terminated: np.ndarray,
        truncated: np.ndarray,
        valid: np.ndarray | None = None,
        obs_extras: Mapping[str, np.ndarray] | Callable[[], Mapping[str, np.ndarray]] | None = None,
        next_extras: Mapping[str, np.ndarray] | None = None,
    ) -> None:
        """Add one vector-env step: arrays with a leading ``n_envs`` axis.

        ``next_obs`` must be the true final observation for envs whose episode ended
        (``terminated | truncated``); the following ``add`` for that env starts a new episode from
        its ``obs``. ``valid`` (bool per env) skips envs whose step is not a transition, e.g. the
        reset step of gymnasium's NEXT_STEP autoreset. ``obs_extras`` is read only for envs that
        start an episode in this call; it may be a zero-argument callable returning the mapping,
        called only then (e.g. ``lambda: agent.prior_stats(obs)``, which saves the prior forward
        on most steps).
        """
        action = np.asarray(action, np.float32).reshape(self.n_envs, self.act_dim)
        reward = np.asarray(reward, np.float32).reshape(self.n_envs)
        terminated = np.asarray(terminated, bool).reshape(self.n_envs)
        truncated = np.asarray(truncated, bool).reshape(self.n_envs)
        for key, (shape, _) in self.spec.items():
            for name, o in (("obs", obs), ("next_obs", next_obs)):
                if tuple(np.shape(o[key])) != (self.n_envs,) + shape:
                    raise ValueError(f"add: {name}['{key}'] has shape {np.shape(o[key])}, "
                                     f"expected {(self.n_envs,) + shape}")
        if self.extras_fn is not None and (obs_extras is not None or next_extras is not None):
            raise ValueError("add: this buffer computes its extras (extras_fn); pass none")
        for i in range(self.n_envs):
            if valid is not None and not valid[i]:
                continue
            recent = self._recent[i]
            if not recent:
                if callable(obs_extras):
                    obs_extras = obs_extras()
                self._write_frame(obs, i, None, obs_extras)
                recent.append(self.n_written - 1)
            elif self.check_consistency:
                self._check_stream(obs, i)
            slot = self._write_frame(next_obs, i, recent[-1], next_extras)
            recent.append(self.n_written - 1)
            del recent[: max(0, len(recent) - (self.H + 1))]
            self.need[slot] = recent[0]
            self.has_tr[slot] = True
            self.actions[slot] = action[i]
            self.rewards[slot] = reward[i]
            self.terminated[slot] = terminated[i]
            self.truncated[slot] = truncated[i]
            if terminated[i] or truncated[i]:
                recent.clear()
        if self.extras_fn is not None:
            while self.n_written - self.extras_upto >= self.extras_chunk:
                self._compute_extras(self.extras_upto, self.extras_upto + self.extras_chunk)

    def _compute_extras(self, lo: int, hi: int) -> None:
        """extras_fn on the observations ending at stamps lo..hi-1, stored in their slots."""
        stamps = np.arange(lo, hi, dtype=np.int64)
        stacks = self._gather(self._chains(stamps, self.H - 1), next_only=True)
        values = self.extras_fn(stacks)
        for key, arr in self.extras.items():
            arr[stamps % self.capacity] = np.asarray(values[key], np.float32).reshape((hi - lo,) + arr.shape[1:])
        self.extras_upto = hi

    def _check_stream(self, obs: Mapping[str, np.ndarray], i: int) -> None:
        recent = self._recent[i]
        if recent[0] < self.n_written - self.capacity:
            return  # history partly overwritten; nothing to compare
        chain = self._chains(np.array([recent[-1]]), self.H - 1)
        stacks = self._gather(chain, next_only=True)
        for key, st in stacks.items():
            if not np.array_equal(st[0], np.asarray(obs[key][i])):
                raise ValueError(f"add: obs['{key}'] of env {i} does not continue its stream "
                                 "(was next_obs of the previous step the final obs?)")

    # ------------------------------------------------------------------ reading
    def __len__(self) -> int:
        """Number of transitions that can be sampled now."""
        return int(self._valid_mask().sum())

    @property
    def nbytes(self) -> int:
        """Bytes held by the buffer's arrays."""
        arrs = list(self.frames.values()) + list(self.extras.values()) + [
            self.prev, self.stamp, self.need, self.has_tr, self.actions, self.rewards,
            self.terminated, self.truncated]
        return int(sum(a.nbytes for a in arrs))

    def _valid_mask(self) -> np.ndarray:
        size = min(self.n_written, self.capacity)
        lo = self.n_written - self.capacity
        valid = self.has_tr[:size] & (self.need[:size] >= lo)
        if self.extras_fn is not None:
            valid &= self.stamp[:size] < self.extras_upto
        return valid

    def _chains(self, stamps: np.ndarray, depth: int) -> np.ndarray:
        """(B, depth+1) stamps: column k is the k-th ancestor (saturating at episode start)."""
        c = np.empty((len(stamps), depth + 1), np.int64)
        c[:, 0] = stamps
        for k in range(depth):
            c[:, k + 1] = self.prev[c[:, k] % self.capacity]
        return c

    def _gather(self, chain: np.ndarray, next_only: bool = False):
        """Stacks from chains of depth H: returns (obs, next_obs) dicts, or next only."""
        obs, nxt = {}, {}
        for key, arr in self.frames.items():
            h, c = self.hist[key], self.frame_ch[key]
            if next_only:
                g = arr[chain[:, h - 1::-1] % self.capacity]
            else:
                g = arr[chain[:, h::-1] % self.capacity]  # (B, h+1, ...) oldest first
            B = g.shape[0]
            if c == 0:  # no history: the frame is the observation
                nxt[key] = g[:, -1]
                if not next_only:
                    obs[key] = g[:, -2]
                continue
            rest = g.shape[3:]
            nxt[key] = g[:, -h:].reshape((B, h * c) + rest)
            if not next_only:
                obs[key] = g[:, :h].reshape((B, h * c) + rest)
        return nxt if next_only else (obs, nxt)

    def sample_numpy(self, batch_size: int, rng: np.random.Generator) -> dict[str, Any]:
        """Like :meth:`sample` but numpy arrays in a plain dict."""
        idx = np.flatnonzero(self._valid_mask())
        if len(idx) == 0:
            raise ValueError("sample: the buffer holds no complete transition yet")
        slots = idx[rng.integers(0, len(idx), size=batch_size)]
        chain = self._chains(self.stamp[slots], self.H)
        prev_slots = chain[:, 1] % self.capacity
        out = {"actions": self.actions[slots], "extras": {k: a[prev_slots] for k, a in self.extras.items()},
               "slots": slots}
        if self.n_step == 1:
            out["obs"], out["next_obs"] = self._gather(chain)
            ends = slots
            out["rewards"], out["dones"] = self.rewards[slots], self.terminated[slots].astype(np.float32)
        else:  # obs: the stack ending one frame before the newest; next_obs: where the window ends
            out["obs"] = self._gather(chain[:, 1:], next_only=True)
            ends, out["rewards"], out["dones"], out["discounts"] = self._n_step_returns(slots)
            out["next_obs"] = self._gather(self._chains(self.stamp[ends], self.H - 1), next_only=True)
        out["next_extras"] = {k: a[ends] for k, a in self.extras.items()}
        return out

    def _n_step_returns(self, slots: np.ndarray) -> tuple[np.ndarray, ...]:
        """(end slots, discounted reward sums, terminated at the end, gamma^m) of the n-step windows
        starting at the transitions ending in ``slots``."""
        cur = self.stamp[slots].copy()
        ret = self.rewards[slots].astype(np.float64)
        done = self.terminated[slots].copy()
        stopped = done | self.truncated[slots]
        disc = np.full(len(slots), self.gamma)
        limit = self.extras_upto if self.extras_fn is not None else self.n_written
        for _ in range(self.n_step - 1):
            nxt = self.succ[cur % self.capacity]
            go = ~stopped & (nxt >= 0) & (nxt < limit)
            if not go.any():
                break
            s = nxt[go] % self.capacity
            ret[go] += disc[go] * self.rewards[s]
            disc[go] *= self.gamma
            done[go] = self.terminated[s]
            stopped[go] = self.terminated[s] | self.truncated[s]
            cur[go] = nxt[go]
        return (cur % self.capacity, ret.astype(np.float32), done.astype(np.float32),
                disc.astype(np.float32))

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        """Uniformly sample ``batch_size`` complete transitions (with replacement)."""
        b = self.sample_numpy(batch_size, rng)

        def t(x):
            return torch.from_numpy(np.ascontiguousarray(x)).to(self.device)

        return Batch(
            obs={k: t(v) for k, v in b["obs"].items()},
            actions=t(b["actions"]), rewards=t(b["rewards"]),
            next_obs={k: t(v) for k, v in b["next_obs"].items()},
            dones=t(b["dones"]),
            extras={k: t(v) for k, v in b["extras"].items()},
            next_extras={k: t(v) for k, v in b["next_extras"].items()},
            discounts=t(b["discounts"]) if "discounts" in b else None,
        )

    # ------------------------------------------------------------------ resume
    def state_dict(self, as_tensors: bool = False) -> dict[str, Any]:
        """Numpy arrays of the filled part (views: save them before adding again).

        ``as_tensors=True`` wraps the same memory in CPU torch tensors (zero copy): torch.save
        then writes them as storages instead of pickling a copy of each array (about 4 GB
        less peak memory for a full 200k buffer). :meth:`load_state_dict` accepts both."""
        size = min(self.n_written, self.capacity)
        sd = {f"frames/{k}": a[:size] for k, a in self.frames.items()}
        sd.update({f"extras/{k}": a[:size] for k, a in self.extras.items()})
        for name in ("prev", "stamp", "need", "has_tr", "actions", "rewards", "terminated",
                     "truncated"):
            sd[name] = getattr(self, name)[:size]
        recent = np.full((self.n_envs, self.H + 1), -1, np.int64)
        for i, r in enumerate(self._recent):
            recent[i, : len(r)] = r
        sd["recent"] = recent
        sd["meta"] = np.array([self.capacity, self.n_envs, self.act_dim, self.n_written], np.int64)
        sd["extras_upto"] = np.array([self.extras_upto], np.int64)
        if as_tensors:
            sd = {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in sd.items()}
        return sd

    def load_state_dict(self, sd: Mapping[str, Any]) -> None:
        """Restore from :meth:`state_dict` (same capacity, n_envs, spaces; arrays or tensors)."""
        sd = {k: v.cpu().numpy() if isinstance(v, torch.Tensor) else v for k, v in sd.items()}
        cap, n_envs, act_dim, n_written = (int(x) for x in np.asarray(sd["meta"]))
        if (cap, n_envs, act_dim) != (self.capacity, self.n_envs, self.act_dim):
            raise ValueError(f"load_state_dict: buffer was (capacity, n_envs, act_dim)="
                             f"{(cap, n_envs, act_dim)}, this one is "
                             f"{(self.capacity, self.n_envs, self.act_dim)}")
        size = min(n_written, cap)
        for k, a in self.frames.items():
            src = np.asarray(sd[f"frames/{k}"])
            if src.shape[1:] != a.shape[1:]:
                raise ValueError(f"load_state_dict: frames/{k} shape {src.shape[1:]} != "
                                 f"{a.shape[1:]}")
            a[:size] = src
        for k, a in self.extras.items():
            a[:size] = np.asarray(sd[f"extras/{k}"])
        for name in ("prev", "stamp", "need", "has_tr", "actions", "rewards", "terminated",
                     "truncated"):
            getattr(self, name)[:size] = np.asarray(sd[name])
        self.has_tr[size:] = False
        self.stamp[size:] = -1
        self.n_written = n_written
        # checkpoints older than extras_fn stored every frame's extras
        self.extras_upto = int(np.asarray(sd["extras_upto"])[0]) if "extras_upto" in sd else n_written
        self._recent = [[int(x) for x in row if x >= 0] for row in np.asarray(sd["recent"])]
        self.succ[:] = -1  # the forward links follow from the backward ones
        linked = np.flatnonzero((self.stamp[:size] >= 0) & (self.prev[:size] != self.stamp[:size]))
        linked = linked[self.stamp[self.prev[linked] % self.capacity] == self.prev[linked]]  # predecessor still held
        self.succ[self.prev[linked] % self.capacity] = self.stamp[linked]
