"""The distribution-shift catalogue (experiments/shifts.yaml): named edits of the scenarios, for
evaluation only (`bench --shift`).

A shift names, per scenario it applies to, what changes: another of the scenario's densities,
another background route file, another network, the ego's departure lane. Checking a file finds
every bad entry (an unknown key, scenario or density, a missing file) before anything runs; whether
the shifted scenario still holds together (the ego's route and goal on the new network) is
`check_shifted`'s, asked per scenario, so that one edit that does not fit one scenario refuses only
that scenario's cells.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import EXPERIMENTS_DIR, display, resolve
from dgmrl_sumo.core.yamlfile import read_yaml
from dgmrl_sumo.scenarios.catalogue import Scenario, check_scenario_files, load_catalogue

SHIFTS_PATH = EXPERIMENTS_DIR / "shifts.yaml"
ALL = "all"  # `--shift all`: every shift of the file
_TOP_KEYS = {"methods", "shifts"}
_SHIFT_KEYS = {"description", "scenarios"}
_CHANGE_KEYS = {"density", "routes", "net", "depart_lane"}


@dataclass(frozen=True)
class ScenarioChange:
    """What a shift changes in one scenario (None: kept)."""

    density: str | None = None
    routes: Path | None = None
    net: Path | None = None
    depart_lane: int | None = None

    @property
    def changes_traffic(self) -> bool:
        return self.density is not None or self.routes is not None

    def apply(self, scenario: Scenario, shift: str) -> Scenario:
        """The scenario as the shift makes it; a route file becomes a traffic entry named after the shift."""
        if self.net is not None:
            scenario = scenario.replace(net=self.net)
        if self.density is not None:
            scenario = scenario.replace(density=self.density)
        if self.routes is not None:
            scenario = scenario.replace(traffic={**scenario.traffic, shift: self.routes}, density=shift)
        if self.depart_lane is not None:
            scenario = scenario.replace(ego=dataclasses.replace(scenario.ego, depart_lane=self.depart_lane))
        return scenario

    def summary(self) -> str:
        """In words, e.g. 'density high' or 'net networks/left_turn_3lane.net.xml, ego lane 2'."""
        parts = [f"density {self.density}" if self.density else None,
                 f"routes {display(self.routes)}" if self.routes else None,
                 f"net {display(self.net)}" if self.net else None,
                 f"ego lane {self.depart_lane}" if self.depart_lane is not None else None]
        return ", ".join(p for p in parts if p)


@dataclass(frozen=True)
class Shift:
    name: str
    description: str
    changes: dict[str, ScenarioChange]  # scenario -> its change; a scenario not named keeps no cell

    def applied(self, scenario: Scenario) -> Scenario | None:
        """The shifted scenario, None where the shift does not apply to it."""
        change = self.changes.get(scenario.name)
        return change.apply(scenario, self.name) if change else None


@dataclass(frozen=True)
class ShiftCatalogue:
    path: Path
    methods: tuple[str, ...]  # the rows of the shift table, names checked by the report
    shifts: dict[str, Shift]

    def select(self, names: list[str]) -> list[Shift]:
        """The shifts named (`all`: every one), in the order given, each once."""
        if ALL in names:
            return list(self.shifts.values())
        for name in names:
            if name not in self.shifts:
                raise UserInputError(f"--shift: unknown value {name!r} (choose from {', '.join([*self.shifts, ALL])})")
        return [self.shifts[n] for n in dict.fromkeys(names)]


def _unknown(raw: dict, allowed: set[str], where: str) -> None:
    unknown = set(raw) - allowed
    if unknown:
        raise UserInputError(f"{where}: unknown key {sorted(unknown)[0]!r} (allowed: {', '.join(sorted(allowed))})")


def _file(value: Any, suffix: str, where: str, base: Path) -> Path:
    if not isinstance(value, str) or not value.endswith(suffix):
        raise UserInputError(f"{where}: must be a {suffix} file, got {value!r}")
    path = resolve(value, base)
    if not path.is_file():
        raise UserInputError(f"{where}: {display(path)}: no such file")
    return path


def parse_change(raw: Any, scenario: Scenario, where: str, base: Path) -> ScenarioChange:
    """One scenario's change: its keys, the scenario's density, files that exist (no file is parsed)."""
    if not isinstance(raw, dict) or not raw:
        raise UserInputError(f"{where}: must map some of {', '.join(sorted(_CHANGE_KEYS))} to values")
    _unknown(raw, _CHANGE_KEYS, where)
    if "density" in raw and "routes" in raw:
        raise UserInputError(f"{where}: give density or routes, not both")
    density = raw.get("density")
    if density is not None and density not in scenario.traffic:
        raise UserInputError(f"{where}.density: {scenario.name} has no density {density!r} "
                             f"(it has {', '.join(scenario.traffic)}; another traffic file goes in routes)")
    lane = raw.get("depart_lane")
    if lane is not None and (isinstance(lane, bool) or not isinstance(lane, int) or lane < 0):
        raise UserInputError(f"{where}.depart_lane: must be an integer >= 0, got {lane!r}")
    return ScenarioChange(
        density=density,
        routes=_file(raw["routes"], ".rou.xml", f"{where}.routes", base) if "routes" in raw else None,
        net=_file(raw["net"], ".net.xml", f"{where}.net", base) if "net" in raw else None,
        depart_lane=lane,
    )


def load_shifts(path: str | Path | None = None, catalogue: dict[str, Scenario] | None = None) -> ShiftCatalogue:
    """Every shift of a shift file, each entry checked against the scenario catalogue."""
    path = resolve(path) if path is not None else SHIFTS_PATH
    shown = display(path)
    raw = read_yaml(path)
    if not isinstance(raw, dict) or not isinstance(raw.get("shifts"), dict) or not raw["shifts"]:
        raise UserInputError(f"{shown}: must map 'shifts' to named shifts and list the 'methods' to drive them")
    _unknown(raw, _TOP_KEYS, shown)
    methods = raw.get("methods")
    if not isinstance(methods, list) or not methods or not all(isinstance(m, str) for m in methods):
        raise UserInputError(f"{shown}: methods: must be a list of method or reference driver names")
    catalogue = catalogue if catalogue is not None else load_catalogue(check_files=False)
    base = path.parent.parent if path.parent.name == "experiments" else path.parent
    shifts = {}
    for name, entry in raw["shifts"].items():
        where = f"{shown}: shifts.{name}"
        if not isinstance(entry, dict):
            raise UserInputError(f"{where}: must be a mapping with description and scenarios")
        _unknown(entry, _SHIFT_KEYS, where)
        if name == ALL:
            raise UserInputError(f"{where}: {ALL!r} means every shift; name it otherwise")
        per_scenario = entry.get("scenarios")
        if not isinstance(per_scenario, dict) or not per_scenario:
            raise UserInputError(f"{where}.scenarios: must map scenarios of the catalogue to their changes")
        for scenario in per_scenario:
            if scenario not in catalogue:
                raise UserInputError(f"{where}.scenarios: unknown scenario {scenario!r} "
                                     f"(choose from {', '.join(catalogue)})")
        changes = {s: parse_change(c, catalogue[s], f"{where}.scenarios.{s}", base) for s, c in per_scenario.items()}
        shifts[str(name)] = Shift(str(name), str(entry.get("description", "")), changes)
    return ShiftCatalogue(path, tuple(dict.fromkeys(methods)), shifts)


def check_shifted(scenario: Scenario) -> str | None:
    """Why a shifted scenario cannot be driven (its files do not fit together: the ego's route or
    goal not on the new network, traffic on edges it lacks), in one line; None when it can."""
    try:
        check_scenario_files(scenario, scenario.density)
    except UserInputError as exc:
        return str(exc).replace("\n", " ")
    return None

