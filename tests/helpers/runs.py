"""Run folders made up for a test: one with a broken checkpoint, one with a fake checkpoint (bytes,
no networks), and the episodes a fake evaluation of them returns."""
import shutil

import torch
import yaml

from dgmrl_sumo.agents.run_files import checkpoint_of_run
from dgmrl_sumo.core.paths import PROJECT_ROOT
from dgmrl_sumo.rollout.episodes import EpisodeResult

COMMITTED = PROJECT_ROOT / "checkpoints" / "left_turn" / "dgmrl" / "seed0"


def _torch_object_file(path):
    torch.save({"config": {}, "agent": EpisodeResult(0, 0, True, False, False, 1.0, 1, 1.0)}, path)


BROKEN = {
    "garbage": lambda p: p.write_bytes(b"not a checkpoint" * 64),
    "truncated": lambda p: p.write_bytes(checkpoint_of_run(COMMITTED).read_bytes()[:200_000]),
    "python_objects": _torch_object_file,
}


def broken_run(root, kind="garbage", seed=0):
    """A copy of the committed run's config with a checkpoints/last.pt broken as BROKEN[kind]."""
    run = root / "left_turn" / "dgmrl" / f"seed{seed}"
    (run / "checkpoints").mkdir(parents=True)
    shutil.copy(COMMITTED / "config.yaml", run / "config.yaml")
    BROKEN[kind](run / "checkpoints" / "last.pt")
    return run


def fake_checkpoint_run(root, seed, scenario="left_turn"):
    run = root / scenario / "dgmrl" / f"seed{seed}"
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints" / "best.pt").write_bytes(f"weights {seed}".encode())
    (run / "config.yaml").write_text(yaml.safe_dump({"scenario": scenario, "method": "dgmrl"}))
    return run


def fake_episodes(seeds, success=lambda s: s % 2 == 0):
    return [EpisodeResult(seed=s, traffic_seed=1000 + s, success=success(s), collision=not success(s), timeout=False,
                          ret=1.0, length=50, time_to_goal_s=5.0 if success(s) else float("nan")) for s in seeds]
