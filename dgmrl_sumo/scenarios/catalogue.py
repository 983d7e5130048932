"""The scenario catalogue (experiments/scenarios.yaml): loading, checking and printing it."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import CATALOGUE_PATH, EGO_ROUTES, PROJECT_ROOT, display, resolve
from dgmrl_sumo.core.yamlfile import read_yaml
from dgmrl_sumo.scenarios import validation

DENSITIES = ("low", "medium", "high")
SPLITS = ("train", "val", "test")
#: splits a catalogue entry must give (val is optional: without it, validation-based selection is refused)
REQUIRED_SPLITS = ("train", "test")


@dataclass(frozen=True)
class EgoSpec:
    route: tuple[str, ...]
    depart_lane: int = 0
    depart_pos: float = 0.0
    depart_speed: float = 0.0
    warmup_s: tuple[float, float] = (20.0, 40.0)


@dataclass(frozen=True)
class Scenario:
    """One entry of the catalogue, with paths resolved."""

    name: str
    description: str
    net: Path
    traffic: dict[str, Path]
    density: str
    ego: EgoSpec
    goal_edge: str
    goal_pos: float
    max_steps: int
    seeds: dict[str, tuple[int, int]] = field(default_factory=dict)

    def routes_for(self, density: str | None = None) -> Path:
        d = density or self.density
        if d not in self.traffic:
            raise UserInputError(f"density: unknown value {d!r} for {self.name} (choose from {', '.join(self.traffic)})")
        return self.traffic[d]

    def seed_range(self, split: str) -> tuple[int, int]:
        if split not in SPLITS:
            raise UserInputError(f"split: unknown value {split!r} (choose from {', '.join(SPLITS)})")
        if split not in self.seeds:
            raise UserInputError(f"{self.name}: the catalogue gives no {split} seed range (add seeds.{split}: [lo, hi])")
        return self.seeds[split]

    def replace(self, **changes: Any) -> Scenario:
        return dataclasses.replace(self, **changes)


_ENTRY_KEYS = {"description", "net", "traffic", "density", "ego", "goal", "max_steps", "seeds"}
_REQUIRED = {"net", "traffic", "ego", "goal", "max_steps", "seeds"}
_EGO_KEYS = {"route", "depart_lane", "depart_pos", "depart_speed", "warmup_s"}


def _number(value: Any, where: str, *, integer: bool = False, minimum: float | None = None) -> float:
    ok = isinstance(value, int) if integer else isinstance(value, (int, float))
    if isinstance(value, bool) or not ok:
        kind = "an integer" if integer else "a number"
        raise UserInputError(f"{where}: must be {kind}, got {value!r}")
    if minimum is not None and value < minimum:
        raise UserInputError(f"{where}: must be >= {minimum}, got {value!r}")
    return value


def _pair(value: Any, where: str, *, integer: bool) -> tuple:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise UserInputError(f"{where}: must be a pair [low, high], got {value!r}")
    lo, hi = (_number(v, where, integer=integer) for v in value)
    if not lo < hi if integer else not lo <= hi:
        raise UserInputError(f"{where}: low must be below high, got {value!r}")
    return (lo, hi)


def parse_entry(name: str, raw: Any, source: str, base: Path = PROJECT_ROOT) -> Scenario:
    """Check one catalogue entry's keys and values and build the Scenario (no file access)."""
    where = f"{source}: scenarios.{name}"
    if not isinstance(raw, dict):
        raise UserInputError(f"{where}: must be a mapping")
    unknown = set(raw) - _ENTRY_KEYS
    if unknown:
        raise UserInputError(f"{where}: unknown key {sorted(unknown)[0]!r} (allowed: {', '.join(sorted(_ENTRY_KEYS))})")
    missing = _REQUIRED - set(raw)
    if missing:
        raise UserInputError(f"{where}: missing key {sorted(missing)[0]!r}")
    traffic = raw["traffic"]
    if not isinstance(traffic, dict) or not traffic:
        raise UserInputError(f"{where}.traffic: must map densities ({', '.join(DENSITIES)}) to .rou.xml files")
    for d, p in traffic.items():
        if not isinstance(p, str):
            raise UserInputError(f"{where}.traffic.{d}: must be a file path")
    density = raw.get("density", next(iter(traffic)))
    if density not in traffic:
        raise UserInputError(f"{where}.density: {density!r} is not one of the traffic keys ({', '.join(traffic)})")
    ego = raw["ego"]
    if not isinstance(ego, dict):
        raise UserInputError(f"{where}.ego: must be a mapping")
    unknown = set(ego) - _EGO_KEYS
    if unknown:
        raise UserInputError(f"{where}.ego: unknown key {sorted(unknown)[0]!r} (allowed: {', '.join(sorted(_EGO_KEYS))})")
    route = ego.get("route")
    if not isinstance(route, list) or not route or not all(isinstance(e, str) for e in route):
        raise UserInputError(f"{where}.ego.route: must be a non-empty list of edge ids")
    ego_spec = EgoSpec(
        route=tuple(route),
        depart_lane=int(_number(ego.get("depart_lane", 0), f"{where}.ego.depart_lane", integer=True, minimum=0)),
        depart_pos=float(_number(ego.get("depart_pos", 0.0), f"{where}.ego.depart_pos", minimum=0)),
        depart_speed=float(_number(ego.get("depart_speed", 0.0), f"{where}.ego.depart_speed", minimum=0)),
        warmup_s=tuple(float(v) for v in _pair(ego.get("warmup_s", [20.0, 40.0]), f"{where}.ego.warmup_s", integer=False)),
    )
    if ego_spec.warmup_s[0] < 0:
        raise UserInputError(f"{where}.ego.warmup_s: must be >= 0")
    goal = raw["goal"]
    if not isinstance(goal, dict) or set(goal) != {"edge", "pos"} or not isinstance(goal["edge"], str):
        raise UserInputError(f"{where}.goal: must be {{edge: <edge id>, pos: <metres>}}")
    goal_pos = float(_number(goal["pos"], f"{where}.goal.pos", minimum=0))
    if goal["edge"] not in route:
        raise UserInputError(f"{where}.goal.edge: {goal['edge']!r} is not on the ego's route")
    max_steps = int(_number(raw["max_steps"], f"{where}.max_steps", integer=True, minimum=1))
    seeds = raw["seeds"]
    if not isinstance(seeds, dict) or not set(REQUIRED_SPLITS) <= set(seeds) <= set(SPLITS):
        raise UserInputError(f"{where}.seeds: must be {{train: [lo, hi], val: [lo, hi], test: [lo, hi]}} (val optional)")
    seed_ranges = {s: _pair(seeds[s], f"{where}.seeds.{s}", integer=True) for s in SPLITS if s in seeds}
    names = list(seed_ranges)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            (lo_a, hi_a), (lo_b, hi_b) = seed_ranges[a], seed_ranges[b]
            if lo_a < hi_b and lo_b < hi_a:
                raise UserInputError(f"{where}.seeds: {a} {list(seed_ranges[a])} and {b} {list(seed_ranges[b])} "
                                     "overlap: validation and test traffic must be held out")
    return Scenario(
        name=name,
        description=str(raw.get("description", "")),
        net=resolve(raw["net"], base),
        traffic={d: resolve(p, base) for d, p in traffic.items()},
        density=density,
        ego=ego_spec,
        goal_edge=goal["edge"],
        goal_pos=goal_pos,
        max_steps=max_steps,
        seeds=seed_ranges,
    )


def load_catalogue(path: str | Path | None = None, *, check_files: bool = True) -> dict[str, Scenario]:
    """All scenarios of a catalogue file; with check_files, their networks and routes are validated."""
    path = resolve(path) if path is not None else CATALOGUE_PATH
    raw = read_yaml(path)
    shown = display(path)
    if not isinstance(raw, dict) or not isinstance(raw.get("scenarios"), dict) or set(raw) != {"scenarios"}:
        raise UserInputError(f"{shown}: must hold one top-level key 'scenarios' mapping names to entries")
    base = path.parent.parent if path.parent.name == "experiments" else path.parent
    catalogue = {name: parse_entry(str(name), entry, shown, base) for name, entry in raw["scenarios"].items()}
    if check_files:
        for scenario in catalogue.values():
            check_scenario_files(scenario, where=f"{shown}: scenarios.{scenario.name}")
    return catalogue


_CHECKED: dict[tuple, Any] = {}


def _file_key(path: Path) -> tuple:
    st = path.stat()
    return (str(path), st.st_size, st.st_mtime_ns)


def check_scenario_files(scenario: Scenario, density: str | None = None, where: str | None = None) -> None:
    """Validate the scenario's net, route files and ego route before SUMO sees them.

    Results are memoised per (file, size, mtime) so that env resets do not re-parse unchanged files.
    """
    where = where or f"scenario {scenario.name}"
    if not scenario.net.is_file():
        raise UserInputError(f"{display(scenario.net)}: no such file ({where}.net)")
    net_key = _file_key(scenario.net)
    net_info = _CHECKED.get(net_key)
    if net_info is None:
        net_info = validation.validate_net(scenario.net)
        _CHECKED[net_key] = net_info
    validation.check_route_edges(list(scenario.ego.route), net_info, f"{where}.ego.route")
    goal_edge_info = net_info.edges.get(scenario.goal_edge)
    if goal_edge_info is not None and scenario.goal_pos > goal_edge_info.length:
        raise UserInputError(f"{where}.goal.pos: {scenario.goal_pos} m is beyond the end of edge {scenario.goal_edge!r}")
    densities = [density] if density else list(scenario.traffic)
    for route_file in [scenario.routes_for(d) for d in densities] + [EGO_ROUTES]:
        if not route_file.is_file():
            raise UserInputError(f"{display(route_file)}: no such file ({where}.traffic)")
        key = (net_key, _file_key(route_file))
        if key not in _CHECKED:
            validation.validate_routes(route_file, net_info, scenario.net)
            _CHECKED[key] = True


def validate_catalogue_file(path: str | Path) -> None:
    """Raise UserInputError when a scenario catalogue yaml (or a file of its referenced files) is bad."""
    load_catalogue(path, check_files=True)


def get_scenario(name: str, catalogue_path: str | Path | None = None) -> Scenario:
    """A scenario of the catalogue by name (not yet file-checked: environments check on creation)."""
    catalogue = load_catalogue(catalogue_path, check_files=False)
    if name not in catalogue:
        raise UserInputError(f"scenario: unknown value {name!r} (choose from {', '.join(catalogue)})")
    return catalogue[name]


def scenario_names(catalogue_path: str | Path | None = None) -> list[str]:
    return list(load_catalogue(catalogue_path, check_files=False))


def format_table(catalogue: dict[str, Scenario]) -> str:
    """The catalogue as a plain-text table for the `scenarios` command."""
    rows = [("scenario", "network", "density", "ego route", "goal", "steps", "train seeds", "test seeds")]
    for s in catalogue.values():
        rows.append((
            s.name, display(s.net), s.density, " > ".join(s.ego.route), f"{s.goal_edge}@{s.goal_pos:g}m",
            str(s.max_steps), "{}-{}".format(*s.seeds["train"]), "{}-{}".format(*s.seeds["test"]),
        ))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def main_scenarios(args) -> int:
    print(format_table(load_catalogue(args.catalogue, check_files=False)))
    return 0
