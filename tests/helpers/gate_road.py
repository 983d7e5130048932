"""A fake road for whole gate training runs (tests of training.gate): no SUMO, episodes of at most
30 steps, and the prior's features on it."""
from contextlib import contextmanager
from types import SimpleNamespace

import numpy as np


class RoadEnv:
    """A fake road: speed accumulates distance, the goal is 10 away, going flat out for 6 steps
    crashes on every third seed, 30 steps time out. `crash_at_reset` raises KeyboardInterrupt on
    that reset (counted over every RoadEnv), as a kill would stop the run."""

    scenario = SimpleNamespace(max_steps=30)
    resets = 0
    crash_at_reset: int | None = None
    splits: list[str] = []

    def __init__(self, scenario, split="train", **kwargs) -> None:
        self.split = split

    def reset(self, seed=None, options=None):
        RoadEnv.resets += 1
        RoadEnv.splits.append(self.split)
        if RoadEnv.resets == RoadEnv.crash_at_reset:
            raise KeyboardInterrupt
        self.seed, self.t, self.distance, self.flat_out = seed, 0, 0.0, 0
        return (0, seed % 3), {}

    def step(self, action):
        speed = (float(action[0]) + 1.0) / 2.0
        self.t += 1
        self.distance += speed
        self.flat_out = self.flat_out + 1 if speed > 0.9 else 0
        crash = self.seed % 3 == 0 and self.flat_out >= 6
        goal = self.distance >= 10.0 and not crash
        info = {"is_success": goal, "collision": crash, "episode_steps": self.t}
        return (self.t, self.seed % 3), float(goal) - float(crash), goal or crash, self.t >= 30, info

    def close(self) -> None:
        pass


class RoadFeatures:
    """The prior on the fake road: it asks for the speed `speeds` gives its acting rule (0.3 for both
    unless a test sets them) everywhere; features of (t, kind). `calls` holds, per call, the split of
    the episode under way and whether it came inside `remembering()`."""

    dim = 4
    prior = SimpleNamespace(spec={"t": ((), np.float32)}, obs_keys=("t",))
    calls: list[tuple[str, bool]] = []
    speeds = {"mixture_mean": 0.3, "slowest_member": 0.3}

    def __init__(self, prior=None, follow_action: str = "mixture_mean") -> None:
        self.inside = False
        self.speed = RoadFeatures.speeds[follow_action]

    @contextmanager
    def remembering(self):
        self.inside = True
        try:
            yield SimpleNamespace(memo_hits=0, memo_misses=0)
        finally:
            self.inside = False

    def __call__(self, obs):
        RoadFeatures.calls.append((RoadEnv.splits[-1], self.inside))
        t, kind = obs
        return np.array([self.speed, 0.0], np.float32), np.array([t / 30, kind, 1 - t / 30, 0.5], np.float32)
