"""Campaign files: read, validate and expand into one resolved training config per run.

A campaign file is a mapping with these keys (experiments/campaigns/paper.yaml documents each):
description, storage, committed, steps, eval_episodes, device, resources {cpus, gpus, memory_gb},
retries, set (config overrides for every run), overrides (per method) and grid (a list of
{methods, scenarios, seeds, steps}). Anything else, a wrong type, an unknown method or scenario
is a UserInputError naming the file and the key, raised before anything runs.
"""
from __future__ import annotations

import copy
import dataclasses
import fnmatch
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dgmrl_sumo.core.config import available_algos, load_config, merge, nest_dotted
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import CHECKPOINTS_DIR, EXPERIMENTS_DIR, PROJECT_ROOT, display, resolve
from dgmrl_sumo.core.yamlfile import read_yaml
from dgmrl_sumo.scenarios.catalogue import load_catalogue

CAMPAIGNS_DIR = EXPERIMENTS_DIR / "campaigns"
TOP_KEYS = ("description", "storage", "committed", "steps", "eval_episodes", "device", "resources", "retries", "set",
            "overrides", "grid")
RESOURCE_KEYS = ("cpus", "gpus", "memory_gb")
GRID_KEYS = ("methods", "scenarios", "seeds", "steps")
GRID_OWNED = ("method", "scenario", "seed", "total_steps", "device")  # keys the grid sets, not `set:`


@dataclass(frozen=True)
class Resources:
    """What one run needs; the Ray backend schedules by it (memory: the replay buffer dominates)."""

    cpus: int = 1
    gpus: float = 0.0
    memory_gb: float = 4.0


@dataclass
class RunSpec:
    """One run of a campaign: where it lives and its resolved config."""

    scenario: str
    method: str
    seed: int
    run_dir: Path
    config: dict
    eval_episodes: int
    fixed_threads: bool = False  # the campaign file sets torch_threads itself

    @property
    def name(self) -> str:
        return f"{self.scenario}/{self.method}/seed{self.seed}"

    @property
    def steps(self) -> int:
        return int(self.config["total_steps"])

    def torch_threads(self, offered: int) -> int:
        """The torch threads the run trains with: its file's own, if it sets them, else `offered`."""
        return int(self.config["torch_threads"]) if self.fixed_threads else offered


@dataclass
class Campaign:
    path: Path
    storage: Path
    eval_episodes: int
    resources: Resources
    retries: int
    runs: list[RunSpec] = field(default_factory=list)
    description: str = ""
    committed: Path = CHECKPOINTS_DIR  # exports of finished runs: <committed>/<scenario>/<method>/seed<k>/

    @property
    def name(self) -> str:
        return self.path.stem


class _Checker:
    """One-line errors `FILE: KEY: reason` for one campaign file."""

    def __init__(self, shown: str) -> None:
        self.shown = shown

    def fail(self, key: str, reason: str):
        raise UserInputError(f"{self.shown}: {key}: {reason}")

    def keys(self, data: Any, known: tuple[str, ...], where: str) -> dict:
        if not isinstance(data, dict):
            self.fail(where or "top level", "must be a mapping")
        for key in data:
            if key not in known:
                self.fail(f"{where}.{key}" if where else str(key), f"unknown key (known: {', '.join(known)})")
        return data

    def integer(self, value: Any, key: str, minimum: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(key, f"must be an int, got {value!r}")
        if value < minimum:
            self.fail(key, f"must be >= {minimum}, got {value}")
        return value

    def number(self, value: Any, key: str, minimum: float) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(key, f"must be a number, got {value!r}")
        if value < minimum:
            self.fail(key, f"must be >= {minimum}, got {value}")
        return float(value)

    def string(self, value: Any, key: str) -> str:
        if not isinstance(value, str) or not value:
            self.fail(key, f"must be a non-empty string, got {value!r}")
        return value

    def names(self, value: Any, key: str, known: list[str]) -> list[str]:
        if not isinstance(value, list) or not value:
            self.fail(key, f"must be a non-empty list, got {value!r}")
        for name in value:
            if name not in known:
                self.fail(key, f"unknown value {name!r} (choose from {', '.join(known)})")
        return value

    def seeds(self, value: Any, key: str) -> list[int]:
        if not isinstance(value, list) or not value:
            self.fail(key, f"must be a non-empty list of ints, got {value!r}")
        return [self.integer(s, key, 0) for s in value]


def campaign_file(name_or_path: str | Path) -> Path:
    """A campaign file given as a path, or as the name of one in experiments/campaigns/."""
    path = Path(name_or_path)
    named = CAMPAIGNS_DIR / f"{name_or_path}.yaml"
    return named if not path.is_file() and named.is_file() else path


def _check_device(check: _Checker, value: Any) -> str:
    device = check.string(value, "device")
    if device not in ("auto", "cpu") and not device.startswith("cuda"):
        check.fail("device", f"unknown value {device!r} (choose from auto, cpu, cuda)")
    return device


def _overrides(check: _Checker, data: dict, key: str) -> dict:
    """A `set:`-style mapping of config overrides, nested or dotted as `--set` takes them
    (`sac.lr: 1.0e-4`), as nested mappings; without the keys the grid sets."""
    if not isinstance(data, dict):
        check.fail(key, "must be a mapping of config keys")
    data = nest_dotted(data, f"{check.shown}: {key}")
    for owned in GRID_OWNED:
        if owned in data:
            check.fail(f"{key}.{owned}", "set by the campaign's grid and top-level keys, not here")
    return data


def _run_config(check: _Checker, method: str, common: dict, per_method: dict) -> dict:
    config = load_config(method)
    config = merge(config, common, f"{check.shown}: set")
    config = merge(config, per_method, f"{check.shown}: overrides.{method}")
    if config["n_envs"] < 1:
        check.fail("set.n_envs", f"must be >= 1, got {config['n_envs']}")
    return config


def load_campaign(name_or_path: str | Path, storage: str | Path | None = None,
                  device: str | None = None) -> Campaign:
    """The validated campaign of a file; `storage` and `device` (command-line options) override its own."""
    path = campaign_file(name_or_path)
    check = _Checker(display(path))
    data = check.keys(read_yaml(path), TOP_KEYS, "")
    for key in ("steps", "grid"):
        if key not in data:
            check.fail(key, "missing (required)")
    steps = check.integer(data["steps"], "steps", 1)
    eval_episodes = check.integer(data.get("eval_episodes", 200), "eval_episodes", 1)
    device = _check_device(check, device if device is not None else data.get("device", "auto"))
    res = check.keys(data.get("resources") or {}, RESOURCE_KEYS, "resources")
    resources = Resources(cpus=check.integer(res.get("cpus", 1), "resources.cpus", 1),
                          gpus=check.number(res.get("gpus", 0), "resources.gpus", 0),
                          memory_gb=check.number(res.get("memory_gb", 4.0), "resources.memory_gb", 0))
    retries = check.integer(data.get("retries", 3), "retries", 0)
    if storage is not None:
        root = Path(storage).resolve()
    else:
        root = resolve(check.string(data["storage"], "storage")) if "storage" in data else \
            PROJECT_ROOT / "runs" / "campaigns" / path.stem
    committed = resolve(check.string(data["committed"], "committed")) if "committed" in data else CHECKPOINTS_DIR
    common = _overrides(check, data.get("set") or {}, "set")
    per_method = data.get("overrides") or {}
    if not isinstance(per_method, dict):
        check.fail("overrides", "must map method names to config overrides")
    methods, scenarios = available_algos(), sorted(load_catalogue(check_files=False))
    for method, values in list(per_method.items()):
        check.names([method], "overrides", methods)
        per_method[method] = _overrides(check, values or {}, f"overrides.{method}")
    grid = data["grid"]
    if not isinstance(grid, list) or not grid:
        check.fail("grid", "must be a non-empty list of {methods, scenarios, seeds}")
    campaign = Campaign(path=path, storage=root, eval_episodes=eval_episodes, resources=resources,
                        retries=retries, description=str(data.get("description", "")), committed=committed)
    seen: dict[str, str] = {}
    for i, entry in enumerate(grid):
        where = f"grid[{i}]"
        check.keys(entry, GRID_KEYS, where)
        for key in ("methods", "scenarios", "seeds"):
            if key not in entry:
                check.fail(f"{where}.{key}", "missing (required)")
        entry_methods = check.names(entry["methods"], f"{where}.methods", methods)
        entry_scenarios = check.names(entry["scenarios"], f"{where}.scenarios", scenarios)
        seeds = check.seeds(entry["seeds"], f"{where}.seeds")
        entry_steps = check.integer(entry.get("steps", steps), f"{where}.steps", 1)
        for method in entry_methods:
            overrides = per_method.get(method) or {}
            base = _run_config(check, method, common, overrides)
            for scenario in entry_scenarios:
                for seed in seeds:
                    config = copy.deepcopy(base)
                    config.update(scenario=scenario, seed=seed, total_steps=entry_steps, device=device)
                    run = RunSpec(scenario, method, seed, root / scenario / method / f"seed{seed}", config,
                                  eval_episodes, fixed_threads="torch_threads" in common or "torch_threads" in overrides)
                    if run.name in seen:
                        check.fail(where, f"run {run.name} is already in {seen[run.name]}")
                    seen[run.name] = where
                    campaign.runs.append(run)
    return campaign


def select_runs(campaign: Campaign, patterns: list[str] | None) -> Campaign:
    """The campaign cut down to the runs whose name (scenario/method/seedK) matches one of the
    shell-style `patterns` (all runs when there are none); a pattern that matches no run is an error."""
    if not patterns:
        return campaign
    for pattern in patterns:
        if not any(fnmatch.fnmatchcase(run.name, pattern) for run in campaign.runs):
            raise UserInputError(f"--only: {pattern!r} matches no run of {display(campaign.path)} "
                                 "(names are scenario/method/seed<k>, e.g. left_turn/dgmrl/seed0 or '*/eprl/*')")
    runs = [run for run in campaign.runs if any(fnmatch.fnmatchcase(run.name, p) for p in patterns)]
    return dataclasses.replace(campaign, runs=runs)


def campaign_roots(files: list[str] | None) -> list[Path]:
    """The run folders (storage) of campaign files, for bench and plot."""
    return [load_campaign(f).storage for f in files or []]


def committed_roots() -> list[Path]:
    """The `committed:` folders of the campaign files in experiments/campaigns/ other than
    checkpoints/ (where a campaign may keep its runs' records without their weights), for bench."""
    roots: list[Path] = []
    for path in sorted(CAMPAIGNS_DIR.glob("*.yaml")):
        folder = load_campaign(path).committed
        if folder != CHECKPOINTS_DIR and folder not in roots:
            roots.append(folder)
    return roots
