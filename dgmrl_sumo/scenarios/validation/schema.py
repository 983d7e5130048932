"""What attributes of SUMO files may hold: value parsers, rules, and a table of rules per element.

`RULES` maps an element to its attributes' rules; `check_attrs` applies them in order.
"""
from __future__ import annotations

import math
import re
from collections.abc import Iterable, Set
from dataclasses import dataclass
from typing import Any, ClassVar

from dgmrl_sumo.scenarios.validation.vocabulary import (
    ARRIVAL_LANE_WORDS,
    ARRIVAL_POS_WORDS,
    ARRIVAL_SPEED_WORDS,
    CAR_FOLLOW_MODELS,
    COLOR_NAMES,
    DEPART_LANE_WORDS,
    DEPART_POS_WORDS,
    DEPART_SPEED_WORDS,
    DEPART_WORDS,
    EDGE_FUNCTIONS,
    JUNCTION_TYPES,
    LANE_CHANGE_MODELS,
    LINK_DIRECTIONS,
    LINK_STATES,
    VEHICLE_CLASSES,
)
from dgmrl_sumo.scenarios.validation.xml_reader import Bad

_DIST_RE = re.compile(r"^(norm|normc)\(([^()]*)\)$")
_EXP_RE = re.compile(r"^exp\(([^()]*)\)$")
_HEX_COLOR_RE = re.compile(r"^#(?:[0-9a-fA-F]{6}|[0-9a-fA-F]{8})$")
_BAD_ID_CHARS = set(" \t\n\r|\\;,'")  # SUMO refuses these in vehicle and type ids


# ----------------------------------------------------------------------------------------------
# value parsers: each returns the value or raises Bad (or ValueError, for the plain ones)


def parse_float(text: str) -> float:
    # Python's float() also takes "1_0", which SUMO does not.
    if "_" in text:
        raise ValueError(text)
    return float(text)


def parse_time(raw: str) -> float:
    """SUMO time: seconds, or [d:]h:m:s. Raises ValueError."""
    parts = raw.strip().split(":")
    if len(parts) == 1:
        value = parse_float(parts[0])
    elif len(parts) in (3, 4):
        nums = [parse_float(p) for p in parts]
        scale = [86400.0, 3600.0, 60.0, 1.0][-len(nums):]
        value = sum(n * s for n, s in zip(nums, scale))
    else:
        raise ValueError(raw)
    if not math.isfinite(value):
        raise ValueError(raw)
    return value


def parse_shape(raw: str, what: str, min_points: int) -> list[tuple[float, ...]]:
    """Parse 'x,y x,y ...' (or x,y,z) into finite float tuples."""
    points = []
    for token in raw.split():
        parts = token.split(",")
        if len(parts) not in (2, 3):
            raise Bad(f"{what}: shape point {token!r} is not 'x,y'")
        try:
            point = tuple(parse_float(p) for p in parts)
        except ValueError:
            raise Bad(f"{what}: shape point {token!r} is not numeric") from None
        if not all(math.isfinite(c) for c in point):
            raise Bad(f"{what}: shape point {token!r} is not finite")
        points.append(point)
    if len(points) < min_points:
        raise Bad(f"{what}: shape needs at least {min_points} points, has {len(points)}")
    return points


def required(attrs: dict, name: str, what: str) -> str:
    """A text attribute that must be there and not blank (an id that names the element in messages)."""
    return Text(required=True).check(attrs, name, what)


def element_id(attrs: dict, kind: str) -> str:
    """The id of a vehicle, type or person: there, and without characters SUMO refuses."""
    return Id(required=True).check(attrs, "id", kind)


# ----------------------------------------------------------------------------------------------
# attribute rules: `check` returns the parsed value (None when absent) or raises Bad


@dataclass(frozen=True, kw_only=True)
class Rule:
    """Any value; with `required`, the attribute must be there; the words of `allow` always pass."""

    required: bool = False
    allow: Set[str] = frozenset()
    blank_is_missing: ClassVar[bool] = False  # True: a required attribute must not be blank either

    def check(self, attrs: dict, name: str, what: str) -> Any:
        raw = attrs.get(name)
        if raw is None:
            if self.required:
                raise Bad(f"{what}: attribute '{name}' is missing")
            return None
        if self.required and self.blank_is_missing and not raw.strip():
            raise Bad(f"{what}: attribute '{name}' is empty")
        return raw if raw in self.allow else self.parse(raw, attrs, name, what)

    def parse(self, raw: str, attrs: dict, name: str, what: str) -> Any:
        return raw


class Text(Rule):
    """Text; with `required`, not blank either."""

    blank_is_missing = True


@dataclass(frozen=True)
class Num(Rule):
    """A finite number within the bounds."""

    gt: float | None = None
    ge: float | None = None
    le: float | None = None

    def parse(self, raw, attrs, name, what):
        try:
            value = parse_float(raw)
        except ValueError:
            raise Bad(f"{what}: {name}={raw!r} is not a number") from None
        if not math.isfinite(value):
            raise Bad(f"{what}: {name}={raw!r} must be a finite number")
        if self.gt is not None and not value > self.gt:
            raise Bad(f"{what}: {name}={raw!r} must be > {self.gt:g}")
        if self.ge is not None and not value >= self.ge:
            raise Bad(f"{what}: {name}={raw!r} must be >= {self.ge:g}")
        if self.le is not None and not value <= self.le:
            raise Bad(f"{what}: {name}={raw!r} must be <= {self.le:g}")
        return value


class NumList(Num):
    """Numbers separated by white space, each within the bounds."""

    def parse(self, raw, attrs, name, what):
        return [Num.parse(self, v, attrs, name, what) for v in raw.split()]


@dataclass(frozen=True)
class Int(Rule):
    """An integer >= `ge`."""

    ge: int | None = None

    def parse(self, raw, attrs, name, what):
        text = raw.strip()
        if not re.fullmatch(r"[-+]?\d+", text):
            raise Bad(f"{what}: {name}={raw!r} is not an integer")
        value = int(text)
        if self.ge is not None and value < self.ge:
            raise Bad(f"{what}: {name}={raw!r} must be >= {self.ge}")
        return value


@dataclass(frozen=True)
class NumOrWord(Rule):
    """One of `words`, or a number (an integer with `integer`) >= `ge`."""

    words: Set[str]
    ge: int | None = None
    integer: bool = False

    def parse(self, raw, attrs, name, what):
        if raw in self.words:
            return raw
        try:
            return (Int(ge=self.ge) if self.integer else Num(ge=self.ge)).parse(raw, attrs, name, what)
        except Bad:
            kind = "an integer" if self.integer else "a number"
            bound = f" >= {self.ge:g}" if self.ge is not None else ""
            raise Bad(f"{what}: {name}={raw!r} must be {kind}{bound} or one of {', '.join(sorted(self.words))}") from None


class Time(Rule):
    """A time >= 0 (seconds or [d:]h:m:s)."""

    def parse(self, raw, attrs, name, what):
        try:
            value = parse_time(raw)
        except ValueError:
            raise Bad(f"{what}: {name}={raw!r} is not a time {self.expected()}") from None
        if value < 0:
            raise Bad(f"{what}: {name}={raw!r} must be >= 0")
        return value

    def expected(self) -> str:
        return "(seconds or h:m:s)"


class Depart(Time):
    """A time or one of the words of `allow`, which its message names."""

    def expected(self) -> str:
        return f"(or one of {', '.join(sorted(self.allow))})"


class Period(Rule):
    """A flow's period: a time > 0 or exp(rate)."""

    def parse(self, raw, attrs, name, what):
        match = _EXP_RE.match(raw.strip())
        if match is not None:
            return Num(gt=0).parse(match.group(1), attrs, name, f"{what} (exp rate)")
        try:
            value = parse_time(raw)
        except ValueError:
            raise Bad(f"{what}: {name}={raw!r} is not a time or exp(rate)") from None
        if value <= 0:
            raise Bad(f"{what}: {name}={raw!r} must be > 0")
        return value


@dataclass(frozen=True)
class OneOf(Text):
    """One of `words`; else the message says `reason` ('{}': the words, joined by `sep`)."""

    words: Set[str]
    reason: str = "is not one of {}"
    sep: str = ", "

    def parse(self, raw, attrs, name, what):
        if raw not in self.words:
            raise Bad(f"{what}: {name}={raw!r} {self.reason.format(self.sep.join(sorted(self.words)))}")
        return raw


class Id(Text):
    """An id without the characters SUMO refuses in ids."""

    def parse(self, raw, attrs, name, what):
        bad = sorted(set(raw) & _BAD_ID_CHARS)
        if bad:
            raise Bad(f"{what} {name} {raw!r} contains characters SUMO does not allow ({' '.join(map(repr, bad))})")
        return raw


@dataclass(frozen=True)
class Shape(Rule):
    """'x,y[,z] x,y[,z] ...' with at least `min_points` points."""

    min_points: int = 0

    def parse(self, raw, attrs, name, what):
        return parse_shape(raw, what, self.min_points)


class Position(Text):
    """One 'x,y[,z]' point."""

    def parse(self, raw, attrs, name, what):
        points = parse_shape(raw, f"{what} {name}", min_points=1)
        if len(points) != 1:
            raise Bad(f"{what}: {name}={raw!r} is not 'x,y'")
        return points[0]


class Boundary(Text):
    """'xmin,ymin,xmax,ymax'."""

    def parse(self, raw, attrs, name, what):
        try:
            nums = [parse_float(v) for v in raw.split(",")]
        except ValueError:
            nums = []
        if len(nums) != 4 or not all(math.isfinite(v) for v in nums):
            raise Bad(f"{what}: {name}={raw!r} is not 'xmin,ymin,xmax,ymax'")
        return nums


class Color(Rule):
    """A colour name, 'r,g,b[,a]' (each 0 to 255) or #rrggbb[aa]."""

    def parse(self, raw, attrs, name, what):
        text = raw.strip()
        if text in COLOR_NAMES or _HEX_COLOR_RE.match(text):
            return raw
        parts = text.split(",")
        try:
            ok = len(parts) in (3, 4) and all(math.isfinite(n) and 0 <= n <= 255 for n in map(parse_float, parts))
        except ValueError:
            ok = False
        if not ok:
            raise Bad(f"{what}: {name}={raw!r} is not a colour (name, 'r,g,b[,a]' or #rrggbb)")
        return raw


class Distribution(Rule):
    """A number > 0 or norm(mean,dev[,min[,max]]) / normc(...), as SUMO takes for speedFactor.

    SUMO rejects a distribution whose cut-offs lie more than 3 deviations beyond the mean; a plain
    number is the mean of the vClass default (passenger: deviation 0.1, cut-offs 0.2 and 2).
    """

    def parse(self, raw, attrs, name, what):
        match = _DIST_RE.match(raw.strip())
        if match is None:
            return self._mean(raw, attrs, name, what)
        args = match.group(2).split(",")
        if not 2 <= len(args) <= 4:
            raise Bad(f"{what}: {name}={raw!r}: {match.group(1)}() takes 2 to 4 numbers")
        try:
            nums = [parse_float(a) for a in args]
        except ValueError:
            raise Bad(f"{what}: {name}={raw!r} has a non-numeric argument") from None
        if not all(math.isfinite(n) for n in nums):
            raise Bad(f"{what}: {name}={raw!r} has a non-finite argument")
        mean, dev, lo, hi = nums + [math.nan] * (4 - len(nums))  # NaN compares False: no cut-off, no error
        for failed, problem in ((mean <= 0, "mean must be > 0"), (dev < 0, "deviation must be >= 0"),
                                (lo < 0, "minimum must be >= 0"),
                                (lo > mean + 3 * dev, "minimum is more than 3 deviations above the mean"),
                                (hi < lo, "maximum is below the minimum"),
                                (hi < mean - 3 * dev, "maximum is more than 3 deviations below the mean")):
            if failed:
                raise Bad(f"{what}: {name}={raw!r}: {problem}")
        return raw

    @staticmethod
    def _mean(raw, attrs, name, what):
        try:
            mean = Num(gt=0).parse(raw, attrs, name, what)
        except Bad:
            raise Bad(f"{what}: {name}={raw!r} must be a number > 0, norm(mean,dev[,min[,max]])"
                      " or normc(mean,dev[,min[,max]])") from None
        if attrs.get("vClass", "passenger") == "passenger":
            dev = Num(ge=0).check(attrs, "speedDev", what)
            if mean - 3 * (0.1 if dev is None else dev) > 2.0:
                raise Bad(f"{what}: {name}={raw!r} is above SUMO's default cap of 2 "
                          f"(use normc(mean,dev,min,max) with a larger max)")
        return mean


class Unsupported(Rule):
    """An attribute that SUMO takes only with extra options: refused."""

    def parse(self, raw, attrs, name, what):
        raise Bad(f"{what}: '{name}' is not supported here (needs extra SUMO options); use from/to edges")


# ----------------------------------------------------------------------------------------------
# the tables: element (or a part of one) -> attribute -> rule, applied in this order

_KNOWN = "is not known to SUMO"
_DEPART = {"depart": Depart(allow=DEPART_WORDS, required=True)}

RULES: dict[str, dict[str, Rule]] = {
    # networks
    "edge": {"function": OneOf(EDGE_FUNCTIONS), "from": Text(required=True), "to": Text(required=True),
             "priority": Int()},
    "lane": {"speed": Num(gt=0, required=True), "length": Num(gt=0, required=True), "width": Num(gt=0),
             "shape": Shape(min_points=2, required=True)},
    "junction": {"type": OneOf(JUNCTION_TYPES, "is not a SUMO junction type", required=True),
                 "x": Num(required=True), "y": Num(required=True), "z": Num(), "shape": Shape()},
    "connection": {"fromLane": Int(ge=0, required=True), "toLane": Int(ge=0, required=True),
                   "dir": OneOf(LINK_DIRECTIONS, sep=" ", required=True),
                   "state": OneOf(LINK_STATES, sep=" ", required=True), "linkIndex": Int(ge=-1)},
    "location": {"netOffset": Position(required=True), "convBoundary": Boundary(required=True),
                 "origBoundary": Boundary(required=True), "projParameter": Rule(required=True)},
    "tlLogic": {"offset": Num()},
    "phase": {"duration": Num(gt=0, required=True), "minDur": Num(ge=0), "maxDur": Num(ge=0),
              "state": Text(required=True)},
    "neigh": {"lane": Text(required=True)},
    # routes
    "vType": {
        **dict.fromkeys(("accel", "decel", "emergencyDecel", "apparentDecel", "length", "maxSpeed",
                         "desiredMaxSpeed", "width", "height", "actionStepLength", "tau"), Num(gt=0)),
        **dict.fromkeys(("minGap", "speedDev", "probability"), Num(ge=0)),
        "impatience": Num(allow={"off"}),
        "sigma": Num(ge=0, le=1),
        "speedFactor": Distribution(),
        "color": Color(),
        "vClass": OneOf(VEHICLE_CLASSES, _KNOWN),
        "carFollowModel": OneOf(CAR_FOLLOW_MODELS, _KNOWN),
        "laneChangeModel": OneOf(LANE_CHANGE_MODELS, _KNOWN),
    },
    "vTypeDistribution": {"probabilities": NumList(ge=0)},
    "route": {"color": Color(), "probability": Num(ge=0)},
    "vehicle": _DEPART,
    "trip": _DEPART,
    "flow": {"begin": Time(), "end": Time(), "number": Int(ge=0)},
    "flow rate": {"period": Period(), "vehsPerHour": Num(gt=0), "perHour": Num(gt=0), "probability": Num(gt=0, le=1)},
    "ride": {  # what vehicles, trips and flows share
        **dict.fromkeys(("fromJunction", "toJunction", "viaJunctions", "fromTaz", "toTaz", "fromXY", "toXY",
                         "fromLonLat", "toLonLat"), Unsupported()),
        "departLane": NumOrWord(DEPART_LANE_WORDS, ge=0, integer=True),
        "departPos": NumOrWord(DEPART_POS_WORDS),
        "departSpeed": NumOrWord(DEPART_SPEED_WORDS, ge=0),
        "arrivalLane": NumOrWord(ARRIVAL_LANE_WORDS, ge=0, integer=True),
        "arrivalPos": NumOrWord(ARRIVAL_POS_WORDS),
        "arrivalSpeed": NumOrWord(ARRIVAL_SPEED_WORDS, ge=0),
        "color": Color(),
        "speedFactor": Num(gt=0),
    },
    "person": _DEPART,
    "container": _DEPART,
    "stop": {**dict.fromkeys(("duration", "until", "arrival", "started", "ended", "extension"), Time(allow={"-1"})),
             "startPos": Num(), "endPos": Num()},
    "interval": {"begin": Time(), "end": Time()},
}


def check_attrs(element: str, attrs: dict, what: str, skip: Iterable[str] = ()) -> dict[str, Any]:
    """Apply the rules of RULES[element] (but those of `skip`) to `attrs`; returns the parsed values.

    `what` names the element in messages, e.g. "lane 'AB_0'". Raises Bad.
    """
    return {name: rule.check(attrs, name, what) for name, rule in RULES[element].items() if name not in skip}
