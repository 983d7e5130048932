"""Where the project's files live. Relative paths in configs are taken from the project root."""
from __future__ import annotations

import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parents[1]  # dgmrl_sumo/
PROJECT_ROOT = Path(os.environ.get("DGMRL_ROOT", PACKAGE_DIR.parent)).resolve()
EXPERIMENTS_DIR = PROJECT_ROOT / "experiments"
CATALOGUE_PATH = EXPERIMENTS_DIR / "scenarios.yaml"
NETWORKS_DIR = PROJECT_ROOT / "networks"
ROUTES_DIR = PROJECT_ROOT / "routes"
EGO_ROUTES = ROUTES_DIR / "ego.rou.xml"
CHECKPOINTS_DIR = PROJECT_ROOT / "checkpoints"  # committed runs and each scenario's default prior.pt


def resolve(path: str | os.PathLike, base: Path = PROJECT_ROOT) -> Path:
    """An absolute path; relative ones are taken from `base` (the project root by default)."""
    p = Path(path).expanduser()
    return p if p.is_absolute() else (base / p)


def display(path: str | os.PathLike) -> str:
    """A path as users should read it in messages: relative to the current folder when inside it."""
    p = Path(path)
    try:
        return str(p.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p)
