"""Where an interrupted run resumes: the step and wall time of its checkpoints/last.pt, kept in a
small last.json beside it so that `campaign status` can say so without loading the replay buffer
(and without torch). The training log runs ahead of last.pt by up to log.checkpoint_every steps;
a resumed run redoes those."""
from __future__ import annotations

import json
from pathlib import Path

RESUME_POINT_FILE = "last.json"


def read_resume_point(run_dir: Path) -> tuple[int, float] | None:
    """(step, wall_s) of the run's last.pt, or None when last.pt, or a last.json written with or
    after it, is missing or unreadable (a run from before last.json, or killed between the two)."""
    checkpoints = Path(run_dir) / "checkpoints"
    point = checkpoints / RESUME_POINT_FILE
    try:
        if point.stat().st_mtime < (checkpoints / "last.pt").stat().st_mtime:
            return None
        data = json.loads(point.read_text())
        return int(data["step"]), float(data["wall_s"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
