"""Finding trained runs: <root>/<scenario>/<method>/<seed folder>/ with a config.yaml and a checkpoint,
and (on request) runs' records: a config.yaml and stored test episodes (eval.csv, eval.json) without
the weights."""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from dgmrl_sumo.core.paths import CHECKPOINTS_DIR, PROJECT_ROOT, display

CHECKPOINT_NAMES = ("best.pt", "last.pt")


@dataclass
class RunRef:
    method: str
    scenario: str
    seed_name: str
    path: Path
    record: bool = False  # no weights here: only the config and the test episodes its export stored


@dataclass
class Unreadable:
    """A folder that looks like a run (or holds runs) but cannot be read as one."""

    path: Path
    reason: str
    method: str | None = None  # with scenario: the run's, for a run folder
    scenario: str | None = None

    def line(self) -> str:
        return f"{display(self.path)}: {self.reason}"


def default_roots() -> list[Path]:
    return [PROJECT_ROOT / "runs", CHECKPOINTS_DIR]


def _folders(folder: Path, unreadable: list[Unreadable] | None) -> list[Path]:
    """The sub-folders of `folder` by name, hidden ones aside (an export's staging folder)."""
    try:
        entries = sorted(os.scandir(folder), key=lambda e: e.name)
    except OSError as exc:
        if unreadable is not None:
            unreadable.append(Unreadable(folder, f"cannot be read ({exc.strerror or exc})"))
        return []
    return [Path(e.path) for e in entries if not e.name.startswith(".") and e.is_dir()]


def _broken(run: Path) -> str | None:
    """Why a folder with checkpoint entries is not a readable run (None: it is not a run at all)."""
    ck = run / "checkpoints"
    try:
        entries = [e.name for e in os.scandir(ck) if e.name.endswith(".pt")] if ck.is_dir() else []
    except OSError as exc:
        return f"checkpoints/ cannot be read ({exc.strerror or exc})"
    for name in CHECKPOINT_NAMES:
        if name in entries and not (ck / name).is_file():
            return f"checkpoints/{name} is not a readable file"
    if entries and not (run / "config.yaml").is_file():
        return f"checkpoints/{entries[0]} without a config.yaml"
    return None


def _is_record(run: Path) -> bool:
    return all((run / name).is_file() for name in ("config.yaml", "eval.csv", "eval.json"))


def find_runs(roots: list[Path], unreadable: list[Unreadable] | None = None, records: bool = False) -> list[RunRef]:
    """Every trained run folder under the roots (<root>/<scenario>/<method>/<seed>/checkpoints/*.pt);
    a run also under an earlier root (e.g. a campaign's run and its export) counts once, the first.
    With `records`, also the folders that keep a run's record without its weights (RunRef.record),
    where no root has that run's weights. `unreadable`, if given, gets each folder there that looks
    like a run but cannot be read (a checkpoint without its config.yaml, a folder it may not list),
    so that none goes unmentioned."""
    found: dict[tuple[str, str, str], RunRef] = {}
    for root in roots:
        if not root.is_dir():
            continue
        for scenario in _folders(root, unreadable):
            for method in _folders(scenario, unreadable):
                for run in _folders(method, unreadable):
                    ck = run / "checkpoints"
                    if (run / "config.yaml").is_file() and any((ck / n).is_file() for n in CHECKPOINT_NAMES):
                        ref = RunRef(method=method.name, scenario=scenario.name, seed_name=run.name, path=run)
                        key = (ref.scenario, ref.method, ref.seed_name)
                        if key not in found or found[key].record:
                            found[key] = ref
                    elif unreadable is not None and (why := _broken(run)):
                        unreadable.append(Unreadable(run, f"broken run folder: {why}", method.name, scenario.name))
                    elif records and _is_record(run):
                        ref = RunRef(method.name, scenario.name, run.name, run, record=True)
                        found.setdefault((ref.scenario, ref.method, ref.seed_name), ref)
    return list(found.values())
