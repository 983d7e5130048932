"""Finding trained runs: <root>/<scenario>/<method>/<seed folder>/ with a config.yaml and a checkpoint."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from dgmrl_sumo.core.paths import CHECKPOINTS_DIR, PROJECT_ROOT


@dataclass
class RunRef:
    method: str
    scenario: str
    seed_name: str
    path: Path


def default_roots() -> list[Path]:
    return [PROJECT_ROOT / "runs", CHECKPOINTS_DIR]


def find_runs(roots: list[Path]) -> list[RunRef]:
    """Every trained run folder under the roots (<root>/<scenario>/<method>/<seed>/checkpoints/*.pt);
    a run also under an earlier root (e.g. a campaign's run and its export) counts once, the first."""
    found: dict[tuple[str, str, str], RunRef] = {}
    for root in roots:
        if not root.is_dir():
            continue
        for cfg in sorted(root.glob("*/*/*/config.yaml")):
            run = cfg.parent
            ck = run / "checkpoints"
            if (ck / "best.pt").is_file() or (ck / "last.pt").is_file():
                ref = RunRef(method=run.parent.name, scenario=run.parent.parent.name, seed_name=run.name, path=run)
                found.setdefault((ref.scenario, ref.method, ref.seed_name), ref)
    return list(found.values())


