"""Validation of user files (SUMO networks, route files, scenario yaml) before SUMO sees them.

SUMO can segfault on a broken net and libsumo only reports ``TraCIException('Process Error')``,
so every user file is checked here first and a problem becomes one line ``FILE: reason``.

XML is read with expat in a streaming way and never processes DTDs: a DOCTYPE or ENTITY
declaration is rejected outright, so neither internal entity expansion ("billion laughs") nor
external entities can happen.
"""
from __future__ import annotations

import codecs
import importlib
import importlib.util
import math
import os
import re
import subprocess
import sys
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple
from xml.parsers import expat

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import display as _display

MAX_FILE_BYTES = 200 * 1024 * 1024
SNIFF_BYTES = 64 * 1024
CHUNK_BYTES = 1024 * 1024
MAX_DEPTH = 64
LENGTH_TOLERANCE = 10.0  # a lane's length attribute may differ from its drawn shape by this factor

# ----------------------------------------------------------------------------------------------
# value vocabularies (from SUMO 1.28's schemas and sources; checked against the sumo binary)

EDGE_FUNCTIONS = {"normal", "internal", "connector", "crossing", "walkingarea"}
LINK_DIRECTIONS = {"s", "t", "T", "l", "r", "L", "R"}
LINK_STATES = {"M", "m", "O", "o", "=", "-", "s", "w", "Z"}  # net_file.xsd
BOOL_WORDS = {"true", "false", "True", "False", "yes", "no", "on", "off", "1", "0", "x", "-"}
JUNCTION_TYPES = {
    "traffic_light", "traffic_light_unregulated", "traffic_light_right_on_red", "rail_signal",
    "rail_crossing", "priority", "priority_stop", "left_before_right", "right_before_left",
    "allway_stop", "zipper", "district", "unregulated", "internal", "dead_end", "unknown",
}
NET_TOP_ELEMENTS = {
    "location", "type", "edge", "tlLogic", "junction", "connection", "prohibition", "roundabout",
    "taz", "param",
}
ROUTE_TOP_ELEMENTS = {
    "vType", "vTypeDistribution", "route", "routeDistribution", "vehicle", "flow", "trip",
    "person", "personFlow", "container", "containerFlow", "interval", "param",
}
DEFAULT_VTYPES = {
    "DEFAULT_VEHTYPE", "DEFAULT_PEDTYPE", "DEFAULT_BIKETYPE", "DEFAULT_CONTAINERTYPE",
    "DEFAULT_TAXITYPE", "DEFAULT_RAILTYPE",
}
VEHICLE_CLASSES = {
    "ignoring", "private", "emergency", "authority", "army", "vip", "passenger", "hov", "taxi",
    "bus", "coach", "delivery", "truck", "trailer", "tram", "rail_urban", "rail", "rail_electric",
    "rail_fast", "motorcycle", "moped", "bicycle", "pedestrian", "evehicle", "ship", "container",
    "cable_car", "subway", "aircraft", "wheelchair", "scooter", "drone", "custom1", "custom2",
    # deprecated spellings SUMO still accepts
    "public_emergency", "public_authority", "public_army", "public_transport", "transport",
    "lightrail", "cityrail", "rail_slow",
}
CAR_FOLLOW_MODELS = {
    "Krauss", "KraussOrig1", "KraussPS", "KraussX", "SmartSK", "Daniel1", "PWagner2009", "BKerner",
    "IDM", "IDMM", "EIDM", "Wiedemann", "W99", "ACC", "CACC", "Rail", "CC",
}
LANE_CHANGE_MODELS = {"default", "DK2008", "LC2013", "LC2013_CC", "SL2015"}
COLOR_NAMES = {
    "red", "green", "blue", "yellow", "cyan", "magenta", "orange", "white", "black", "grey",
    "gray", "invisible", "random",
}
DEPART_WORDS = {"triggered", "containerTriggered", "split", "begin", "now"}
DEPART_LANE_WORDS = {"random", "free", "allowed", "first", "best", "best_prob"}
DEPART_POS_WORDS = {"random", "random_free", "random_location", "free", "base", "last", "stop",
                    "splitFront"}
DEPART_SPEED_WORDS = {"random", "max", "desired", "speedLimit", "last", "avg"}
ARRIVAL_LANE_WORDS = {"current", "first", "random"}
ARRIVAL_POS_WORDS = {"random", "max"}
ARRIVAL_SPEED_WORDS = {"current"}
FLOW_RATE_ATTRS = ("period", "vehsPerHour", "perHour", "probability")

_DIST_RE = re.compile(r"^(norm|normc)\(([^()]*)\)$")
_EXP_RE = re.compile(r"^exp\(([^()]*)\)$")
_HEX_COLOR_RE = re.compile(r"^#(?:[0-9a-fA-F]{6}|[0-9a-fA-F]{8})$")
_BAD_ID_CHARS = set(" \t\n\r|\\;,'")  # SUMO refuses these in vehicle and type ids


# ----------------------------------------------------------------------------------------------
# results


class EdgeInfo(NamedTuple):
    """What route checks need about one edge."""

    n_lanes: int
    length: float
    function: str


@dataclass
class NetInfo:
    """A validated network, reduced to what route and scenario checks need."""

    path: str
    edges: dict[str, EdgeInfo] = field(default_factory=dict)
    # normal edge -> normal edges reachable through one connection (internal `via` lanes skipped)
    successors: dict[str, set[str]] = field(default_factory=dict)
    lanes: dict[str, tuple[str, int]] = field(default_factory=dict)  # lane id -> (edge, index)
    junctions: dict[str, tuple[float, float]] = field(default_factory=dict)
    tl_ids: set[str] = field(default_factory=set)
    location: dict[str, str] = field(default_factory=dict)

    @property
    def normal_edges(self) -> list[str]:
        return [e for e, info in self.edges.items() if info.function == "normal"]

    def connected(self, a: str, b: str) -> bool:
        """True when a connection leads from edge `a` straight onto edge `b`."""
        return b in self.successors.get(a, ())

    def find_path(self, src: str, dst: str) -> list[str] | None:
        """Shortest edge sequence (by edge count) from `src` to `dst`, or None (BFS)."""
        if src == dst:
            return [src]
        prev: dict[str, str] = {src: src}
        queue = deque([src])
        while queue:
            edge = queue.popleft()
            for nxt in self.successors.get(edge, ()):
                if nxt in prev:
                    continue
                prev[nxt] = edge
                if nxt == dst:
                    path = [dst]
                    while path[-1] != src:
                        path.append(prev[path[-1]])
                    return path[::-1]
                queue.append(nxt)
        return None


@dataclass
class RoutesInfo:
    """A validated route file: the ids it defines."""

    path: str
    routes: dict[str, list[str]] = field(default_factory=dict)  # named routes -> edges
    route_distributions: set[str] = field(default_factory=set)
    vtypes: set[str] = field(default_factory=set)
    vtype_distributions: set[str] = field(default_factory=set)
    vehicles: set[str] = field(default_factory=set)  # vehicles and trips
    flows: set[str] = field(default_factory=set)
    persons: set[str] = field(default_factory=set)

    @property
    def route_ids(self) -> set[str]:
        return set(self.routes)


# ----------------------------------------------------------------------------------------------
# small value parsers: each returns the value or raises _Bad(reason)


def _show(path: str | os.PathLike) -> str:
    """A path as users should read it (relative to the current folder when inside it); never raises."""
    if not str(path):
        return "''"
    try:
        return _display(path)
    except Exception:  # noqa: BLE001 - odd paths (NUL bytes, loops) are shown as given
        return str(path)


def _a(word: str) -> str:
    return f"an {word}" if word[:1] in "aeiou" else f"a {word}"


class _Bad(Exception):
    """A reason without the file/line prefix (added by the parser driver)."""


def _float(text: str) -> float:
    # Python's float() also takes "1_0", which SUMO does not.
    if "_" in text:
        raise ValueError(text)
    return float(text)


def _number(attrs: dict, name: str, what: str, *, gt: float | None = None, ge: float | None = None,
            le: float | None = None, required: bool = False) -> float | None:
    """A finite float attribute with optional bounds; None when absent and not required."""
    raw = attrs.get(name)
    if raw is None:
        if required:
            raise _Bad(f"{what}: attribute '{name}' is missing")
        return None
    try:
        value = _float(raw)
    except ValueError:
        raise _Bad(f"{what}: {name}={raw!r} is not a number") from None
    if not math.isfinite(value):
        raise _Bad(f"{what}: {name}={raw!r} must be a finite number")
    if gt is not None and not value > gt:
        raise _Bad(f"{what}: {name}={raw!r} must be > {gt:g}")
    if ge is not None and not value >= ge:
        raise _Bad(f"{what}: {name}={raw!r} must be >= {ge:g}")
    if le is not None and not value <= le:
        raise _Bad(f"{what}: {name}={raw!r} must be <= {le:g}")
    return value


def _int(attrs: dict, name: str, what: str, *, ge: int | None = None, required: bool = False) -> int | None:
    raw = attrs.get(name)
    if raw is None:
        if required:
            raise _Bad(f"{what}: attribute '{name}' is missing")
        return None
    text = raw.strip()
    if not re.fullmatch(r"[-+]?\d+", text):
        raise _Bad(f"{what}: {name}={raw!r} is not an integer")
    value = int(text)
    if ge is not None and value < ge:
        raise _Bad(f"{what}: {name}={raw!r} must be >= {ge}")
    return value


def _required(attrs: dict, name: str, what: str) -> str:
    value = attrs.get(name)
    if value is None:
        raise _Bad(f"{what}: attribute '{name}' is missing")
    if not value.strip():
        raise _Bad(f"{what}: attribute '{name}' is empty")
    return value


def _id(attrs: dict, what: str) -> str:
    ident = _required(attrs, "id", what)
    bad = sorted(set(ident) & _BAD_ID_CHARS)
    if bad:
        raise _Bad(f"{what} id {ident!r} contains characters SUMO does not allow ({' '.join(map(repr, bad))})")
    return ident


def _shape(raw: str, what: str, min_points: int) -> list[tuple[float, ...]]:
    """Parse 'x,y x,y ...' (or x,y,z) into finite float tuples."""
    points = []
    for token in raw.split():
        parts = token.split(",")
        if len(parts) not in (2, 3):
            raise _Bad(f"{what}: shape point {token!r} is not 'x,y'")
        try:
            point = tuple(_float(p) for p in parts)
        except ValueError:
            raise _Bad(f"{what}: shape point {token!r} is not numeric") from None
        if not all(math.isfinite(c) for c in point):
            raise _Bad(f"{what}: shape point {token!r} is not finite")
        points.append(point)
    if len(points) < min_points:
        raise _Bad(f"{what}: shape needs at least {min_points} points, has {len(points)}")
    return points


def _polyline_length(points: list[tuple[float, ...]]) -> float:
    total = 0.0
    for a, b in zip(points, points[1:]):
        if len(a) != len(b):  # mixed 2D/3D points: compare in the plane
            a, b = a[:2], b[:2]
        total += math.dist(a, b)
    return total


def _time(raw: str) -> float:
    """SUMO time: seconds, or [d:]h:m:s. Raises ValueError."""
    parts = raw.strip().split(":")
    if len(parts) == 1:
        value = _float(parts[0])
    elif len(parts) in (3, 4):
        nums = [_float(p) for p in parts]
        scale = [86400.0, 3600.0, 60.0, 1.0][-len(nums):]
        value = sum(n * s for n, s in zip(nums, scale))
    else:
        raise ValueError(raw)
    if not math.isfinite(value):
        raise ValueError(raw)
    return value


def _time_attr(attrs: dict, name: str, what: str, *, required: bool = False) -> float | None:
    raw = attrs.get(name)
    if raw is None:
        if required:
            raise _Bad(f"{what}: attribute '{name}' is missing")
        return None
    try:
        value = _time(raw)
    except ValueError:
        raise _Bad(f"{what}: {name}={raw!r} is not a time (seconds or h:m:s)") from None
    if value < 0:
        raise _Bad(f"{what}: {name}={raw!r} must be >= 0")
    return value


def _distribution(attrs: dict, name: str, what: str) -> None:
    """A positive number or norm(mean,dev[,min[,max]]) / normc(...), as SUMO takes for speedFactor.

    SUMO rejects a distribution whose cut-offs lie more than 3 deviations beyond the mean; a plain
    number is the mean of the vClass default (passenger: deviation 0.1, cut-offs 0.2 and 2).
    """
    raw = attrs.get(name)
    if raw is None:
        return
    text = raw.strip()
    match = _DIST_RE.match(text)
    if match is None:
        try:
            mean = _number(attrs, name, what, gt=0)
        except _Bad:
            raise _Bad(f"{what}: {name}={raw!r} must be a number > 0, norm(mean,dev[,min[,max]])"
                       " or normc(mean,dev[,min[,max]])") from None
        if attrs.get("vClass", "passenger") == "passenger":
            dev = _number(attrs, "speedDev", what, ge=0)
            dev = 0.1 if dev is None else dev
            if mean - 3 * dev > 2.0:
                raise _Bad(f"{what}: {name}={raw!r} is above SUMO's default cap of 2 "
                           f"(use normc(mean,dev,min,max) with a larger max)")
        return
    args = match.group(2).split(",")
    if not 2 <= len(args) <= 4:
        raise _Bad(f"{what}: {name}={raw!r}: {match.group(1)}() takes 2 to 4 numbers")
    try:
        nums = [_float(a) for a in args]
    except ValueError:
        raise _Bad(f"{what}: {name}={raw!r} has a non-numeric argument") from None
    if not all(math.isfinite(n) for n in nums):
        raise _Bad(f"{what}: {name}={raw!r} has a non-finite argument")
    mean, dev = nums[0], nums[1]
    if mean <= 0:
        raise _Bad(f"{what}: {name}={raw!r}: mean must be > 0")
    if dev < 0:
        raise _Bad(f"{what}: {name}={raw!r}: deviation must be >= 0")
    if len(nums) > 2:
        lo = nums[2]
        if lo < 0:
            raise _Bad(f"{what}: {name}={raw!r}: minimum must be >= 0")
        if lo > mean + 3 * dev:
            raise _Bad(f"{what}: {name}={raw!r}: minimum is more than 3 deviations above the mean")
    if len(nums) > 3:
        hi = nums[3]
        if hi < nums[2]:
            raise _Bad(f"{what}: {name}={raw!r}: maximum is below the minimum")
        if hi < mean - 3 * dev:
            raise _Bad(f"{what}: {name}={raw!r}: maximum is more than 3 deviations below the mean")


def _color(attrs: dict, what: str) -> None:
    raw = attrs.get("color")
    if raw is None:
        return
    text = raw.strip()
    if text in COLOR_NAMES or _HEX_COLOR_RE.match(text):
        return
    parts = text.split(",")
    ok = len(parts) in (3, 4)
    if ok:
        try:
            nums = [_float(p) for p in parts]
            ok = all(math.isfinite(n) and 0 <= n <= 255 for n in nums)
        except ValueError:
            ok = False
    if not ok:
        raise _Bad(f"{what}: color={raw!r} is not a colour (name, 'r,g,b[,a]' or #rrggbb)")


def _word_or_number(attrs: dict, name: str, what: str, words: set[str], *, ge: float | None = None,
                    integer: bool = False) -> float | str | None:
    raw = attrs.get(name)
    if raw is None:
        return None
    if raw in words:
        return raw
    try:
        value = (_int if integer else _number)(attrs, name, what, ge=ge)
    except _Bad:
        kind = "an integer" if integer else "a number"
        bound = f" >= {ge:g}" if ge is not None else ""
        raise _Bad(f"{what}: {name}={raw!r} must be {kind}{bound} or one of {', '.join(sorted(words))}") from None
    return value


# ----------------------------------------------------------------------------------------------
# safe streaming XML reading


def _open_checked(path: str | os.PathLike, shown: str):
    """Cheap pre-checks; returns (open binary file, first chunk) positioned after that chunk."""
    p = Path(path)
    if not p.exists():
        raise UserInputError(f"{shown}: no such file")
    if p.is_dir():
        raise UserInputError(f"{shown}: is a directory, not a file")
    if not p.is_file():
        raise UserInputError(f"{shown}: not a regular file")
    size = p.stat().st_size
    if size == 0:
        raise UserInputError(f"{shown}: empty file")
    if size > MAX_FILE_BYTES:
        raise UserInputError(f"{shown}: file too large ({size / 2**20:.0f} MB > {MAX_FILE_BYTES / 2**20:.0f} MB)")
    try:
        f = open(p, "rb")
    except OSError as exc:
        raise UserInputError(f"{shown}: cannot read: {exc.strerror or exc}") from None
    try:
        head = f.read(SNIFF_BYTES)
        _sniff_text(head, shown, more=len(head) < size)
    except BaseException:
        f.close()
        raise
    return f, head


def _sniff_text(head: bytes, shown: str, more: bool) -> None:
    """Reject binary or non-text data from the first bytes."""
    utf16 = head.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE))
    if utf16:
        return  # expat decodes UTF-16 itself (NUL bytes are legitimate there)
    nul = head.find(b"\x00")
    if nul >= 0:
        raise UserInputError(f"{shown}: binary file (NUL byte at offset {nul}), not a text file")
    body = head[3:] if head.startswith(codecs.BOM_UTF8) else head
    if not body.strip():
        if not more:
            raise UserInputError(f"{shown}: empty file (only white space)")
        return
    declared = re.match(rb"\s*<\?xml[^>]*encoding\s*=\s*[\"']([A-Za-z0-9._-]+)", body)
    if declared is None or declared.group(1).lower().replace(b"-", b"") in (b"utf8", b"usascii", b"ascii"):
        try:
            codecs.getincrementaldecoder("utf-8")().decode(body, final=not more)
        except UnicodeDecodeError as exc:
            line = body[: exc.start].count(b"\n") + 1
            raise UserInputError(f"{shown}: line {line}: not UTF-8 text (undecodable byte {body[exc.start]:#04x});"
                                 " binary file or wrong encoding?") from None


def _check_xml_start(head: bytes, shown: str) -> None:
    body = head[3:] if head.startswith(codecs.BOM_UTF8) else head
    if head.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        return
    stripped = body.lstrip()
    if stripped and not stripped.startswith(b"<"):
        preview = stripped[:20].decode("utf-8", "replace").splitlines()[0] if stripped else ""
        raise UserInputError(f"{shown}: not an XML file (starts with {preview!r})")


class _XmlHandler:
    """Base for streamed XML checks. Subclasses implement start(name, attrs) / end(name)."""

    root_names: tuple[str, ...] = ()
    kind = "XML"

    def __init__(self, shown: str):
        self.shown = shown
        self.line = 0
        self.stack: list[str] = []

    def root(self, name: str, attrs: dict) -> None:  # pragma: no cover - overridden
        pass

    def start(self, name: str, attrs: dict) -> None:  # pragma: no cover - overridden
        pass

    def end(self, name: str) -> None:
        pass

    def finish(self) -> None:
        pass


def _parse_xml(path: str | os.PathLike, handler: _XmlHandler) -> None:
    """Stream `path` through expat into `handler`; every problem becomes UserInputError."""
    shown = handler.shown
    f, head = _open_checked(path, shown)
    with f:
        _check_xml_start(head, shown)
        parser = expat.ParserCreate()
        parser.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)

        def doctype(name, *_):
            handler.line = parser.CurrentLineNumber
            raise _Bad(f"DOCTYPE declaration ({name!r}) not allowed: DTDs and entities are never processed")

        def entity(name, *_):
            handler.line = parser.CurrentLineNumber
            raise _Bad(f"ENTITY declaration ({name!r}) not allowed: entities are never expanded")

        def external_ref(*_):
            handler.line = parser.CurrentLineNumber
            raise _Bad("external entity reference not allowed")

        def start(name, attrs):
            handler.line = parser.CurrentLineNumber
            stack = handler.stack
            if not stack:
                if handler.root_names and name not in handler.root_names:
                    raise _Bad(f"root element is <{name}>, expected <{handler.root_names[0]}>"
                               f" (not a {handler.kind} file?)")
                stack.append(name)
                handler.root(name, attrs)
                return
            if len(stack) >= MAX_DEPTH:
                raise _Bad(f"elements nested deeper than {MAX_DEPTH} levels")
            stack.append(name)
            handler.start(name, attrs)

        def end(name):
            handler.line = parser.CurrentLineNumber
            handler.end(name)
            handler.stack.pop()

        def xml_decl(version, encoding, standalone):
            handler.line = parser.CurrentLineNumber
            if version not in ("1.0", "1.1"):
                raise _Bad(f"unsupported XML version {version!r} in the XML declaration (use 1.0)")

        parser.XmlDeclHandler = xml_decl
        parser.StartDoctypeDeclHandler = doctype
        parser.EntityDeclHandler = entity
        parser.UnparsedEntityDeclHandler = entity
        parser.ExternalEntityRefHandler = external_ref
        parser.StartElementHandler = start
        parser.EndElementHandler = end

        at_end = False
        try:
            chunk = head
            while chunk:
                parser.Parse(chunk, False)
                chunk = f.read(CHUNK_BYTES)
            at_end = True
            parser.Parse(b"", True)
        except expat.ExpatError as exc:
            reason = expat.ErrorString(exc.code)
            if at_end and exc.code in (expat.errors.codes[expat.errors.XML_ERROR_NO_ELEMENTS],
                                       expat.errors.codes[expat.errors.XML_ERROR_UNCLOSED_TOKEN],
                                       expat.errors.codes[expat.errors.XML_ERROR_PARTIAL_CHAR],
                                       expat.errors.codes[expat.errors.XML_ERROR_UNCLOSED_CDATA_SECTION]):
                reason += " (the file ends before the XML is complete: truncated?)"
            raise UserInputError(f"{shown}: line {exc.lineno}: {reason}") from None
        except _Bad as exc:
            raise UserInputError(f"{shown}: line {handler.line}: {exc}") from None
        except OSError as exc:
            raise UserInputError(f"{shown}: cannot read: {exc.strerror or exc}") from None
        except (LookupError, ValueError) as exc:
            # expat's handling of the declared encoding: unknown or multi-byte codecs
            if "encoding" not in str(exc):
                raise
            raise UserInputError(f"{shown}: line {parser.CurrentLineNumber}: unsupported encoding in the XML"
                                 f" declaration ({exc}); save the file as UTF-8") from None
    try:
        handler.finish()
    except _Bad as exc:
        raise UserInputError(f"{shown}: {exc}") from None


# ----------------------------------------------------------------------------------------------
# networks


class _NetHandler(_XmlHandler):
    root_names = ("net",)
    kind = "SUMO network (.net.xml)"

    def __init__(self, shown: str, path: str):
        super().__init__(shown)
        self.info = NetInfo(path=str(path))
        self.edge: str | None = None
        self.edge_function = "normal"
        self.edge_lanes: dict[int, tuple[str, float]] = {}
        self.edge_line = 0
        self.edge_nodes: dict[str, tuple[str, str, int]] = {}  # edge -> (from, to, line)
        self.tl_programs: set[tuple[str, str]] = set()
        self.tl: tuple[str, int] | None = None  # current tlLogic (id, state length or -1)
        # references resolved at the end: (line, kind, id, what)
        self.refs: list[tuple[int, str, str, str]] = []
        self.connections: list[tuple[int, str, str, int, int]] = []
        self.junction: str | None = None
        self.internal_lanes: list[tuple[int, str, str, int]] = []
        self.junction_requests: list[tuple[int, dict]] | None = None

    def root(self, name, attrs):
        version = attrs.get("version")
        if version is None:
            raise _Bad("<net> has no 'version' attribute (not written by netconvert/netedit?)")
        if not re.fullmatch(r"\d+(\.\d+)*", version.strip()):
            raise _Bad(f"<net> version={version!r} is not a version number like 1.20")

    def start(self, name, attrs):
        depth = len(self.stack)
        parent = self.stack[-2]
        if depth == 2 and name not in NET_TOP_ELEMENTS:
            raise _Bad(f"unknown element <{name}> in a network (expected one of {', '.join(sorted(NET_TOP_ELEMENTS))})")
        if name == "edge" and depth == 2:
            self._edge(attrs)
        elif name == "lane" and parent == "edge":
            self._lane(attrs)
        elif name == "junction" and depth == 2:
            self._junction(attrs)
        elif name == "connection" and depth == 2:
            self._connection(attrs)
        elif name == "location" and depth == 2:
            self._location(attrs)
        elif name == "tlLogic" and depth == 2:
            self._tl_logic(attrs)
        elif name == "phase" and parent == "tlLogic":
            self._phase(attrs)
        elif name == "roundabout" and depth == 2:
            for node in attrs.get("nodes", "").split():
                self.refs.append((self.line, "junction", node, "roundabout"))
            for edge in attrs.get("edges", "").split():
                self.refs.append((self.line, "edge", edge, "roundabout"))
        elif name == "neigh" and parent == "lane":
            self.refs.append((self.line, "lane", _required(attrs, "lane", "neigh"), "neigh of lane"))
        elif name == "request" and parent == "junction" and self.junction_requests is not None:
            self.junction_requests.append((self.line, attrs))

    def end(self, name):
        if name == "edge" and len(self.stack) == 2:
            self._edge_end()
        elif name == "junction" and len(self.stack) == 2:
            self._junction_end()
        elif name == "tlLogic" and len(self.stack) == 2:
            self.tl = None

    def _edge(self, attrs):
        eid = _required(attrs, "id", "edge")
        what = f"edge {eid!r}"
        if eid in self.info.edges or eid == self.edge:
            raise _Bad(f"{what}: duplicate edge id")
        function = attrs.get("function", "normal")
        if function not in EDGE_FUNCTIONS:
            raise _Bad(f"{what}: function={function!r} is not one of {', '.join(sorted(EDGE_FUNCTIONS))}")
        if function == "normal":
            frm = _required(attrs, "from", what)
            to = _required(attrs, "to", what)
            self.edge_nodes[eid] = (frm, to, self.line)
        _int(attrs, "priority", what)
        self.edge, self.edge_function, self.edge_lanes, self.edge_line = eid, function, {}, self.line
        self.edge_mismatch: tuple[int, str] | None = None
        self.edge_consistent = False

    def _lane(self, attrs):
        if self.edge is None:
            raise _Bad("<lane> outside an <edge>")
        lid = _required(attrs, "id", f"lane of edge {self.edge!r}")
        what = f"lane {lid!r}"
        if lid in self.info.lanes:
            raise _Bad(f"{what}: duplicate lane id")
        index = _int(attrs, "index", what, ge=0, required=True)
        if index in self.edge_lanes:
            raise _Bad(f"{what}: edge {self.edge!r} has two lanes with index {index}")
        _number(attrs, "speed", what, gt=0, required=True)
        length = _number(attrs, "length", what, gt=0, required=True)
        if "width" in attrs:
            _number(attrs, "width", what, gt=0)
        if "shape" not in attrs:
            raise _Bad(f"{what}: attribute 'shape' is missing")
        points = _shape(attrs["shape"], what, min_points=2)
        if self.edge_function == "normal":
            drawn = _polyline_length(points)
            # netconvert's lengths differ from the drawn shape (junction cuts, lanes of one edge
            # spread apart, and edges given a custom length: 4.5x seen in a valid net), so only a
            # gross mismatch counts as a broken file; one consistent lane per edge is enough.
            if length > LENGTH_TOLERANCE * drawn + 5.0 or drawn > LENGTH_TOLERANCE * length + 5.0:
                if self.edge_mismatch is None:
                    self.edge_mismatch = (self.line, f"{what}: length={attrs['length']} does not match "
                                          f"its shape ({drawn:.1f} m long)")
            else:
                self.edge_consistent = True
        self.edge_lanes[index] = (lid, length)
        self.info.lanes[lid] = (self.edge, index)
        if self.edge_function == "internal":
            self.internal_lanes.append((self.line, lid, self.edge, index))

    def _edge_end(self):
        eid = self.edge
        lanes = self.edge_lanes
        if not lanes:
            self.line = self.edge_line
            raise _Bad(f"edge {eid!r} has no lanes")
        if sorted(lanes) != list(range(len(lanes))):
            self.line = self.edge_line
            raise _Bad(f"edge {eid!r}: lane indices {sorted(lanes)} are not 0..{len(lanes) - 1}")
        if self.edge_mismatch is not None and not self.edge_consistent:
            self.line = self.edge_mismatch[0]
            raise _Bad(self.edge_mismatch[1])
        self.info.edges[eid] = EdgeInfo(len(lanes), lanes[0][1], self.edge_function)
        if self.edge_function == "normal":
            self.info.successors.setdefault(eid, set())
        self.edge = None

    def _junction(self, attrs):
        jid = _required(attrs, "id", "junction")
        what = f"junction {jid!r}"
        if jid in self.info.junctions:
            raise _Bad(f"{what}: duplicate junction id")
        jtype = _required(attrs, "type", what)
        if jtype not in JUNCTION_TYPES:
            raise _Bad(f"{what}: type={jtype!r} is not a SUMO junction type")
        x = _number(attrs, "x", what, required=True)
        y = _number(attrs, "y", what, required=True)
        _number(attrs, "z", what)
        if "shape" in attrs:
            _shape(attrs["shape"], what, min_points=0)
        for key in ("incLanes", "intLanes"):
            for lane in attrs.get(key, "").split():
                self.refs.append((self.line, "lane", lane, f"{what} {key}"))
        self.info.junctions[jid] = (x, y)
        self.junction = jid
        self.junction_requests = []

    def _junction_end(self):
        """The right-of-way matrix: one <request> per link, each with n-character 0/1 strings."""
        requests, self.junction_requests = self.junction_requests, None
        what = f"junction {self.junction!r} request"
        n = len(requests)
        seen: set[int] = set()
        for line, attrs in requests:
            self.line = line
            index = _int(attrs, "index", what, ge=0, required=True)
            if index >= n or index in seen:
                raise _Bad(f"{what}: index {index} is repeated or not below the number of requests ({n})")
            seen.add(index)
            for key in ("response", "foes"):
                value = _required(attrs, key, what)
                if len(value) != n or set(value) - {"0", "1"}:
                    raise _Bad(f"{what} {index}: {key}={value!r} must be a string of {n} 0/1 characters")
            if attrs.get("cont", "0") not in BOOL_WORDS:
                raise _Bad(f"{what} {index}: cont={attrs['cont']!r} is not a boolean")

    def _connection(self, attrs):
        frm = _required(attrs, "from", "connection")
        to = _required(attrs, "to", "connection")
        what = f"connection {frm}->{to}"
        from_lane = _int(attrs, "fromLane", what, ge=0, required=True)
        to_lane = _int(attrs, "toLane", what, ge=0, required=True)
        for key, allowed in (("dir", LINK_DIRECTIONS), ("state", LINK_STATES)):
            value = _required(attrs, key, what)
            if value not in allowed:
                raise _Bad(f"{what}: {key}={value!r} is not one of {' '.join(sorted(allowed))}")
        via = attrs.get("via")
        if via is not None:
            self.refs.append((self.line, "lane", via, f"{what} via"))
        # `tl` is not cross-checked: rail signals get their logic from SUMO, not from a <tlLogic>
        _int(attrs, "linkIndex", what, ge=-1)
        self.connections.append((self.line, frm, to, from_lane, to_lane, via))

    def _location(self, attrs):
        self.info.location = dict(attrs)
        for key in ("netOffset", "convBoundary", "origBoundary"):
            _required(attrs, key, "location")
        if "projParameter" not in attrs:
            raise _Bad("location: attribute 'projParameter' is missing")
        offset = _shape(attrs["netOffset"], "location netOffset", min_points=1)
        if len(offset) != 1:
            raise _Bad(f"location: netOffset={attrs['netOffset']!r} is not 'x,y'")
        for key in ("convBoundary", "origBoundary"):
            raw = attrs[key]
            try:
                nums = [_float(v) for v in raw.split(",")]
            except ValueError:
                nums = []
            if len(nums) != 4 or not all(math.isfinite(v) for v in nums):
                raise _Bad(f"location: {key}={raw!r} is not 'xmin,ymin,xmax,ymax'")

    def _tl_logic(self, attrs):
        tid = _required(attrs, "id", "tlLogic")
        program = attrs.get("programID", "0")
        if (tid, program) in self.tl_programs:
            raise _Bad(f"tlLogic {tid!r}: program {program!r} defined twice")
        self.tl_programs.add((tid, program))
        self.info.tl_ids.add(tid)
        _number(attrs, "offset", f"tlLogic {tid!r}")
        self.tl = (tid, -1)

    def _phase(self, attrs):
        if self.tl is None:
            return
        tid, n_links = self.tl
        what = f"tlLogic {tid!r} phase"
        _number(attrs, "duration", what, gt=0, required=True)
        for key in ("minDur", "maxDur"):
            _number(attrs, key, what, ge=0)
        state = _required(attrs, "state", what)
        if n_links >= 0 and len(state) != n_links:
            raise _Bad(f"{what}: state {state!r} has {len(state)} signals, earlier phases have {n_links}")
        self.tl = (tid, len(state))

    def finish(self):
        info = self.info
        items: list[tuple[int, str]] = []  # (line, reason) of every broken reference
        for eid, (frm, to, line) in self.edge_nodes.items():
            for node, role in ((frm, "from"), (to, "to")):
                if node not in info.junctions:
                    items.append((line, f"edge {eid!r}: {role}-junction {node!r} is not defined"))
        tables = {"lane": info.lanes, "edge": info.edges, "junction": info.junctions, "tl": info.tl_ids}
        names = {"lane": "lane", "edge": "edge", "junction": "junction", "tl": "tlLogic"}
        for line, kind, ref, what in self.refs:
            if ref not in tables[kind]:
                items.append((line, f"{what}: {names[kind]} {ref!r} is not defined"))
        for line, frm, to, from_lane, to_lane, _via in self.connections:
            what = f"connection {frm}->{to}"
            e_from, e_to = info.edges.get(frm), info.edges.get(to)
            if e_from is None or e_to is None:
                missing = frm if e_from is None else to
                items.append((line, f"{what}: edge {missing!r} is not defined"))
                continue
            if from_lane >= e_from.n_lanes:
                items.append((line, f"{what}: fromLane {from_lane} but edge {frm!r} has {e_from.n_lanes} lane(s)"))
                continue
            if to_lane >= e_to.n_lanes:
                items.append((line, f"{what}: toLane {to_lane} but edge {to!r} has {e_to.n_lanes} lane(s)"))
                continue
            if e_from.function == "normal" and e_to.function == "normal":
                info.successors[frm].add(to)
        if items:  # broken references first: they are the cause of what follows
            line, reason = min(items)
            raise _Bad(f"line {line}: {reason}")
        # SUMO segfaults or refuses a net whose internal (junction) lanes are not wired up:
        # each one must be the `via` of a connection and lead on through a connection of its own.
        vias = {c[5] for c in self.connections if c[5] is not None}
        onward = {(c[1], c[3]) for c in self.connections}
        for line, lane, edge, index in self.internal_lanes:
            if lane not in vias:
                items.append((line, f"internal lane {lane!r} is not the 'via' of any connection"
                                    " (a connection was deleted or edited by hand?)"))
            elif (edge, index) not in onward:
                items.append((line, f"internal lane {lane!r} has no connection leading on"
                                    " (a connection was deleted or edited by hand?)"))
        if items:
            line, reason = min(items)
            raise _Bad(f"line {line}: {reason}")
        if not any(e.function == "normal" for e in info.edges.values()):
            raise _Bad("the network has no normal (non-internal) edge")


def validate_net(path: str | os.PathLike) -> NetInfo:
    """Check a SUMO network file; returns what route checks need. Raises UserInputError."""
    handler = _NetHandler(_show(path), str(path))
    _parse_xml(path, handler)
    return handler.info


# ----------------------------------------------------------------------------------------------
# routes


def check_route_edges(edges: list[str], net: NetInfo, where: str) -> None:
    """All edges known normal edges of `net` and each one connected to the next; else UserInputError."""
    if not edges:
        raise UserInputError(f"{where}: the route has no edges")
    net_name = _show(net.path)
    for edge in edges:
        info = net.edges.get(edge)
        if info is None:
            raise UserInputError(f"{where}: edge {edge!r} is not in the network {net_name}")
        if info.function != "normal":
            raise UserInputError(f"{where}: edge {edge!r} is {_a(info.function)} edge; routes use normal edges only")
    for a, b in zip(edges, edges[1:]):
        if not net.connected(a, b):
            onward = sorted(net.successors.get(a, ()))
            hint = f"from {a!r} one can go to {', '.join(map(repr, onward[:6]))}" if onward else f"{a!r} leads nowhere"
            raise UserInputError(f"{where}: edges {a!r} and {b!r} are not connected in {net_name} ({hint})")


class _RouteHandler(_XmlHandler):
    root_names = ("routes", "route-alternatives")
    kind = "SUMO route (.rou.xml)"

    def __init__(self, shown: str, path: str, net: NetInfo):
        super().__init__(shown)
        self.net = net
        self.info = RoutesInfo(path=str(path))
        self.type_ids = set(DEFAULT_VTYPES)  # vTypes and vTypeDistributions defined so far
        self.defined_defaults: set[str] = set()
        self.max_speed: dict[str, float] = {}
        self.later: dict[tuple[str, str], int] = {}  # ids defined after use -> line defined
        self.pending: tuple[int, str, str, str] | None = None  # first use of an undefined id
        self.ctx: list[dict | None] = []  # per open element: state of vehicles / distributions

    # -- helpers ------------------------------------------------------------------------------

    def _ref(self, kind: str, ref: str, defined: Callable[[str], bool], what: str) -> None:
        """Remember the first reference to an id not (yet) defined; SUMO needs definition before use."""
        if not defined(ref) and self.pending is None:
            self.pending = (self.line, kind, ref, what)

    def _note_defined(self, kind: str, ident: str) -> None:
        if self.pending is not None and self.pending[1] == kind and self.pending[2] == ident:
            self.later.setdefault((kind, ident), self.line)

    def _route_ok(self, edges: list[str], what: str) -> None:
        try:
            check_route_edges(edges, self.net, what)
        except UserInputError as exc:
            raise _Bad(str(exc)) from None

    def _check_edge(self, edge: str, what: str, attr: str) -> None:
        info = self.net.edges.get(edge)
        if info is None:
            raise _Bad(f"{what}: {attr} edge {edge!r} is not in the network {_show(self.net.path)}")
        if info.function != "normal":
            raise _Bad(f"{what}: {attr} edge {edge!r} is {_a(info.function)} edge; use a normal edge")

    def _pending_error(self) -> str | None:
        if self.pending is None:
            return None
        line, kind, ref, what = self.pending
        defined_at = self.later.get((kind, ref))
        if defined_at is not None:
            return (f"line {line}: {what}: {kind} {ref!r} is used before it is defined (line {defined_at});"
                    " SUMO reads the file in order")
        return f"line {line}: {what}: {kind} {ref!r} is not defined"

    # -- dispatch -----------------------------------------------------------------------------

    def root(self, name, attrs):
        self.ctx.append(None)

    def start(self, name, attrs):
        depth = len(self.stack)
        parent = self.stack[-2]
        parent_ctx = self.ctx[-1]
        ctx = None
        if depth == 2 and name not in ROUTE_TOP_ELEMENTS:
            if name == "include":
                raise _Bad("<include> is not supported: put everything in one route file so it can be checked")
            raise _Bad(f"unknown element <{name}> in a route file (expected one of {', '.join(sorted(ROUTE_TOP_ELEMENTS))})")
        top = depth == 2 or parent == "interval"
        if name == "vType" and (top or parent == "vTypeDistribution"):
            self._vtype(attrs, parent_ctx if parent == "vTypeDistribution" else None)
        elif name == "vTypeDistribution" and top:
            ctx = self._vtype_distribution(attrs)
        elif name == "route" and (top or (parent in ("routeDistribution", "vehicle", "flow") and parent_ctx)):
            self._route(attrs, parent, parent_ctx, top)
        elif name == "routeDistribution" and (top or (parent in ("vehicle", "flow") and parent_ctx)):
            ctx = self._route_distribution(attrs, top, parent_ctx)
        elif name in ("vehicle", "flow", "trip") and top:
            ctx = self._vehicle(name, attrs)
        elif name in ("person", "personFlow", "container", "containerFlow") and top:
            what = f"{name} {_id(attrs, name)!r}"
            self.info.persons.add(attrs["id"])
            if name in ("person", "container"):
                self._depart(attrs, what)
        elif name == "stop" and parent in ("vehicle", "flow", "trip", "route"):
            self._stop(attrs, parent_ctx)
        elif name == "interval" and depth == 2:
            begin = _time_attr(attrs, "begin", "interval")
            end = _time_attr(attrs, "end", "interval")
            if begin is not None and end is not None and end < begin:
                raise _Bad(f"interval: end {end:g} is before begin {begin:g}")
        self.ctx.append(ctx)

    def end(self, name):
        ctx = self.ctx.pop()
        if ctx is None:
            return
        if ctx["kind"] in ("vTypeDistribution", "routeDistribution") and ctx["n"] == 0:
            self.line = ctx["line"]
            name = repr(ctx["id"]) if ctx["id"] else "(inline)"
            raise _Bad(f"{ctx['kind']} {name} is empty")
        if ctx["kind"] in ("vehicle", "flow", "trip"):
            self._vehicle_end(ctx)

    # -- elements -----------------------------------------------------------------------------

    def _vtype(self, attrs, dist_ctx):
        vid = _id(attrs, "vType")
        what = f"vType {vid!r}"
        if vid in DEFAULT_VTYPES:
            if vid in self.defined_defaults:
                raise _Bad(f"{what}: defined twice")
            self.defined_defaults.add(vid)
        elif vid in self.type_ids:
            raise _Bad(f"{what}: another vType or vTypeDistribution has this id")
        for name in ("accel", "decel", "emergencyDecel", "apparentDecel", "length", "maxSpeed",
                     "desiredMaxSpeed", "width", "height", "actionStepLength", "tau"):
            _number(attrs, name, what, gt=0)
        for name in ("minGap", "speedDev", "probability"):
            _number(attrs, name, what, ge=0)
        if attrs.get("impatience") != "off":
            _number(attrs, "impatience", what)
        _number(attrs, "sigma", what, ge=0, le=1)
        _distribution(attrs, "speedFactor", what)
        _color(attrs, what)
        for name, allowed in (("vClass", VEHICLE_CLASSES), ("carFollowModel", CAR_FOLLOW_MODELS),
                              ("laneChangeModel", LANE_CHANGE_MODELS)):
            value = attrs.get(name)
            if value is not None and value not in allowed:
                raise _Bad(f"{what}: {name}={value!r} is not known to SUMO")
        if "maxSpeed" in attrs:
            self.max_speed[vid] = float(attrs["maxSpeed"])
        self.type_ids.add(vid)
        self._note_defined("vType", vid)
        self.info.vtypes.add(vid)
        if dist_ctx is not None:
            dist_ctx["n"] += 1

    def _vtype_distribution(self, attrs):
        did = _required(attrs, "id", "vTypeDistribution")
        what = f"vTypeDistribution {did!r}"
        if did in DEFAULT_VTYPES:
            if did in self.defined_defaults:
                raise _Bad(f"{what}: defined twice")
            self.defined_defaults.add(did)
        elif did in self.type_ids:
            raise _Bad(f"{what}: another vType or vTypeDistribution has this id")
        members = attrs.get("vTypes", "").split()
        for member in members:
            if member not in self.type_ids:
                raise _Bad(f"{what}: vType {member!r} is not defined (before this line)")
        probs = attrs.get("probabilities")
        if probs is not None:
            values = probs.split()
            if len(values) != len(members):
                raise _Bad(f"{what}: {len(values)} probabilities for {len(members)} vTypes")
            for v in values:
                _number({"probabilities": v}, "probabilities", what, ge=0)
        # the id becomes usable once the element is complete; members may follow as children
        self.type_ids.add(did)
        self._note_defined("vType", did)
        self.info.vtype_distributions.add(did)
        return {"kind": "vTypeDistribution", "id": did, "n": len(members), "line": self.line}

    def _route(self, attrs, parent, parent_ctx, top):
        rid = attrs.get("id")
        inline = parent in ("vehicle", "flow")
        in_dist = parent == "routeDistribution"
        what = f"route {rid!r}" if rid else "route"
        if in_dist and "refId" in attrs:
            ref = attrs["refId"]
            self._ref("route", ref, lambda r: r in self.info.routes, "routeDistribution")
            _number(attrs, "probability", what, ge=0)
            parent_ctx["n"] += 1
            return
        if top:
            rid = _required(attrs, "id", "route")
            what = f"route {rid!r}"
        if rid and not inline:
            if rid in self.info.routes or rid in self.info.route_distributions:
                raise _Bad(f"{what}: another route or routeDistribution has this id")
        if "edges" not in attrs:
            raise _Bad(f"{what}: attribute 'edges' is missing")
        edges = attrs["edges"].split()
        self._route_ok(edges, what)
        _color(attrs, what)
        if in_dist:
            _number(attrs, "probability", what, ge=0)
            parent_ctx["n"] += 1
            if parent_ctx.get("vehicle") is not None:
                parent_ctx["vehicle"]["edges"] = parent_ctx["vehicle"]["edges"] or edges
        if inline:
            parent_ctx["inline_route"] = True
            parent_ctx["edges"] = edges
        elif rid:
            self.info.routes[rid] = edges
            self._note_defined("route", rid)

    def _route_distribution(self, attrs, top, parent_ctx):
        did = attrs.get("id")
        if top:
            did = _required(attrs, "id", "routeDistribution")
            if did in self.info.routes or did in self.info.route_distributions:
                raise _Bad(f"routeDistribution {did!r}: another route or routeDistribution has this id")
            self.info.route_distributions.add(did)
            self._note_defined("route", did)
        else:
            parent_ctx["inline_route"] = True
        return {"kind": "routeDistribution", "id": did, "n": 0, "line": self.line,
                "vehicle": None if top else parent_ctx}

    def _depart(self, attrs, what):
        raw = attrs.get("depart")
        if raw is None:
            raise _Bad(f"{what}: attribute 'depart' is missing")
        if raw in DEPART_WORDS:
            return
        try:
            value = _time(raw)
        except ValueError:
            raise _Bad(f"{what}: depart={raw!r} is not a time (or one of {', '.join(sorted(DEPART_WORDS))})") from None
        if value < 0:
            raise _Bad(f"{what}: depart={raw!r} must be >= 0")

    def _vehicle(self, kind, attrs):
        vid = _id(attrs, kind)
        what = f"{kind} {vid!r}"
        ids = self.info.flows if kind == "flow" else self.info.vehicles
        if vid in ids:
            raise _Bad(f"{what}: another {'flow' if kind == 'flow' else 'vehicle or trip'} has this id")
        ids.add(vid)
        if kind == "flow":
            self._flow_timing(attrs, what)
        else:
            self._depart(attrs, what)
        vtype = attrs.get("type")
        if vtype is not None:
            self._ref("vType", vtype, lambda t: t in self.type_ids, what)
        for key in ("fromJunction", "toJunction", "viaJunctions", "fromTaz", "toTaz", "fromXY",
                    "toXY", "fromLonLat", "toLonLat"):
            if key in attrs:
                raise _Bad(f"{what}: '{key}' is not supported here (needs extra SUMO options); use from/to edges")
        _word_or_number(attrs, "departLane", what, DEPART_LANE_WORDS, ge=0, integer=True)
        _word_or_number(attrs, "departPos", what, DEPART_POS_WORDS)
        speed = _word_or_number(attrs, "departSpeed", what, DEPART_SPEED_WORDS, ge=0)
        _word_or_number(attrs, "arrivalLane", what, ARRIVAL_LANE_WORDS, ge=0, integer=True)
        _word_or_number(attrs, "arrivalPos", what, ARRIVAL_POS_WORDS)
        _word_or_number(attrs, "arrivalSpeed", what, ARRIVAL_SPEED_WORDS, ge=0)
        _color(attrs, what)
        if "speedFactor" in attrs:
            _number(attrs, "speedFactor", what, gt=0)
        if isinstance(speed, float) and vtype in self.max_speed and speed > self.max_speed[vtype]:
            raise _Bad(f"{what}: departSpeed {speed:g} exceeds maxSpeed {self.max_speed[vtype]:g} of vType {vtype!r}")

        ctx = {"kind": kind, "id": vid, "what": what, "line": self.line, "attrs": attrs,
               "inline_route": False, "edges": None}
        route = attrs.get("route")
        has_from_to = "from" in attrs or "to" in attrs
        if kind == "trip" or (kind == "flow" and has_from_to and route is None):
            if route is not None:
                raise _Bad(f"{what}: a trip takes from/to edges, not a route")
            if "from" in attrs:
                ctx["edges"] = self._trip_path(attrs, what)
            # else SUMO routes the trip along its stops (checked at the end of the element)
        elif route is not None:
            if has_from_to:
                raise _Bad(f"{what}: give either a route or from/to edges, not both")
            self._ref("route", route, lambda r: r in self.info.routes or r in self.info.route_distributions, what)
            ctx["edges"] = self.info.routes.get(route)
        elif has_from_to:
            ctx["edges"] = self._trip_path(attrs, what)
            ctx["inline_route"] = True
        return ctx

    def _trip_path(self, attrs, what):
        frm = attrs.get("from")
        if frm is None:
            raise _Bad(f"{what}: attribute 'from' is missing")
        to = attrs.get("to", frm)
        waypoints = [frm, *attrs.get("via", "").split(), to]
        for edge, role in zip(waypoints, ["from", *["via"] * (len(waypoints) - 2), "to"]):
            self._check_edge(edge, what, role)
        path = [frm]
        for a, b in zip(waypoints, waypoints[1:]):
            leg = self.net.find_path(a, b)
            if leg is None:
                raise _Bad(f"{what}: no path from edge {a!r} to edge {b!r} in {_show(self.net.path)}")
            path.extend(leg[1:])
        return path

    def _flow_timing(self, attrs, what):
        begin = _time_attr(attrs, "begin", what)
        end = _time_attr(attrs, "end", what)
        if begin is not None and end is not None and end < begin:
            raise _Bad(f"{what}: end {end:g} is before begin {begin:g}")
        rates = [key for key in FLOW_RATE_ATTRS if key in attrs]
        if len(rates) > 1:
            raise _Bad(f"{what}: give only one of {', '.join(FLOW_RATE_ATTRS)} (has {', '.join(rates)})")
        number = _int(attrs, "number", what, ge=0)
        if not rates and number is None:
            raise _Bad(f"{what}: needs one of {', '.join(FLOW_RATE_ATTRS)} or number")
        if rates and number is not None and end is not None:
            raise _Bad(f"{what}: with {rates[0]}, give end or number, not both")
        if rates:
            key = rates[0]
            raw = attrs[key]
            if key == "probability":
                _number(attrs, key, what, gt=0, le=1)
            elif key == "period" and _EXP_RE.match(raw.strip()):
                rate = _EXP_RE.match(raw.strip()).group(1)
                _number({"period": rate}, "period", f"{what} (exp rate)", gt=0)
            elif key == "period":
                try:
                    value = _time(raw)
                except ValueError:
                    raise _Bad(f"{what}: period={raw!r} is not a time or exp(rate)") from None
                if value <= 0:
                    raise _Bad(f"{what}: period={raw!r} must be > 0")
            else:
                _number(attrs, key, what, gt=0)

    def _vehicle_end(self, ctx):
        what = ctx["what"]
        attrs = ctx["attrs"]
        self.line = ctx["line"]
        if ctx["kind"] != "trip" and ctx["edges"] is None and not ctx["inline_route"] and "route" not in attrs:
            raise _Bad(f"{what} has no route: give route=, an inline <route> or from/to")
        if ctx["kind"] == "trip" and "from" not in attrs and not ctx.get("stops") and not ctx.get("n_stops"):
            raise _Bad(f"{what}: attribute 'from' is missing (a trip needs from/to edges or stops)")
        edges = ctx["edges"]
        lane = attrs.get("departLane")
        if edges and lane is not None and lane not in DEPART_LANE_WORDS:
            n_lanes = self.net.edges[edges[0]].n_lanes
            if int(lane) >= n_lanes:
                raise _Bad(f"{what}: departLane {lane} but edge {edges[0]!r} has {n_lanes} lane(s)")
        for line, edge, stop_what in ctx.get("stops", ()):
            if edges and edge not in edges:
                self.line = line
                raise _Bad(f"{stop_what}: edge {edge!r} is not on the route of {what}")

    def _stop(self, attrs, parent_ctx):
        what = "stop"
        edge = None
        if "lane" in attrs:
            lane = attrs["lane"]
            if lane not in self.net.lanes:
                raise _Bad(f"{what}: lane {lane!r} is not in the network {_show(self.net.path)}")
            edge = self.net.lanes[lane][0]
        elif "edge" in attrs:
            edge = attrs["edge"]
            self._check_edge(edge, what, "stop")
        for key in ("duration", "until", "arrival", "started", "ended", "extension"):
            if key in attrs and attrs[key] != "-1":
                _time_attr(attrs, key, what)
        _number(attrs, "startPos", what)
        _number(attrs, "endPos", what)
        if isinstance(parent_ctx, dict):
            parent_ctx["n_stops"] = parent_ctx.get("n_stops", 0) + 1
            if edge is not None:
                parent_ctx.setdefault("stops", []).append((self.line, edge, what))

    def finish(self):
        pending = self._pending_error()
        if pending is not None:
            raise _Bad(pending)


def validate_routes(path: str | os.PathLike, net: NetInfo, net_path: str | os.PathLike | None = None) -> RoutesInfo:
    """Check a SUMO route file against a validated network. Raises UserInputError."""
    del net_path  # net.path names the network; kept for callers that pass it
    handler = _RouteHandler(_show(path), str(path), net)
    try:
        _parse_xml(path, handler)
    except UserInputError:
        # an undefined id used earlier in the file is the first problem SUMO would hit
        pending = handler._pending_error()
        if pending is not None:
            raise UserInputError(f"{handler.shown}: {pending}") from None
        raise
    return handler.info


# ----------------------------------------------------------------------------------------------
# yaml


def _validate_yaml(path: str | os.PathLike) -> None:
    """The scenario catalogue's own checks when that module exists, else a safe parse to a mapping."""
    shown = _show(path)
    if importlib.util.find_spec("dgmrl_sumo.scenarios.catalogue") is not None:
        module = importlib.import_module("dgmrl_sumo.scenarios.catalogue")
        check = getattr(module, "validate_catalogue_file", None)
        if check is not None:
            _open_checked(path, shown)[0].close()  # cheap checks first (size, binary)
            check(Path(path).resolve())  # the catalogue takes relative paths from the project root
            return
    f, head = _open_checked(path, shown)
    with f:
        data = head + f.read()
    from dgmrl_sumo.core.yamlfile import parse_yaml

    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise UserInputError(f"{shown}: not UTF-8 text") from None
    doc = parse_yaml(text, shown)
    if not isinstance(doc, dict):
        raise UserInputError(f"{shown}: expected a YAML mapping at the top, got {type(doc).__name__}")


# ----------------------------------------------------------------------------------------------
# command line


def _kind(path: str) -> str:
    name = Path(path).name.lower()
    if name.endswith(".net.xml"):
        return "net"
    if name.endswith(".rou.xml"):
        return "routes"
    if name.endswith((".yaml", ".yml")):
        return "yaml"
    return "unknown"


def _unknown_kind(path: str) -> None:
    if not str(path):
        raise UserInputError(f"{_show(path)}: empty file name")
    if not Path(path).exists():
        raise UserInputError(f"{_show(path)}: no such file")
    raise UserInputError(f"{_show(path)}: unknown file kind (expected .net.xml, .rou.xml, .yaml or .yml)")


def _one_line(path: str, message: str) -> str:
    text = " ".join(str(message).split())
    text = "".join(c if c.isprintable() else "?" for c in text)
    shown = "".join(c if c.isprintable() else "?" for c in _show(path))
    if not (text.startswith(shown + ":") or text.startswith(str(path) + ":")):
        text = f"{shown}: {text}"
    return text


def _guarded(path: str, check: Callable[[], object]) -> tuple[object | None, str | None]:
    """Run one check; (result, None) on success, (None, one-line reason) on any failure."""
    try:
        return check(), None
    except UserInputError as exc:
        return None, _one_line(path, str(exc))
    except RecursionError:
        return None, _one_line(path, "structure too deeply nested")
    except MemoryError:
        return None, _one_line(path, "out of memory while reading the file")
    except Exception as exc:  # noqa: BLE001 - never a traceback to the user
        return None, _one_line(path, f"internal error while validating: {type(exc).__name__}: {exc}")


def _nets_for_routes(route: str, nets: list[str]) -> list[str]:
    """The networks to check a route file against: the only one given, else the one whose name
    prefixes the route file's name (left_turn_low.rou.xml -> left_turn.net.xml), else all of them."""
    if len(nets) <= 1:
        return nets
    stem = Path(route).name[: -len(".rou.xml")]
    best = None
    for net in nets:
        net_stem = Path(net).name[: -len(".net.xml")]
        if stem == net_stem or stem.startswith(net_stem + "_"):
            if best is None or len(net_stem) > len(Path(best).name) - len(".net.xml"):
                best = net
    return [best] if best is not None else nets


def _check_paths(paths: Iterable[str | os.PathLike],
                 net: str | os.PathLike | NetInfo | None = None) -> list[tuple[str, str | None]]:
    """(path, None) for each valid file, (path, one-line reason) for each bad one, in input order."""
    paths = [str(p) for p in paths]
    results: dict[int, str | None] = {}
    net_infos: dict[str, NetInfo | None] = {}
    net_errors: dict[str, str] = {}
    if isinstance(net, NetInfo):  # an already validated network
        net_infos[net.path] = net
        net = net.path

    def load_net(net_path: str) -> NetInfo | None:
        if net_path not in net_infos:
            info, err = _guarded(net_path, lambda: validate_net(net_path))
            net_infos[net_path] = info  # type: ignore[assignment]
            if err:
                net_errors[net_path] = err
        return net_infos[net_path]

    kinds = [_kind(p) for p in paths]
    given_nets = [p for p, k in zip(paths, kinds) if k == "net"]
    for i, (p, k) in enumerate(zip(paths, kinds)):
        if k == "net":
            load_net(p)
            results[i] = net_errors.get(p)
        elif k == "yaml":
            results[i] = _guarded(p, lambda p=p: _validate_yaml(p))[1]
        elif k == "unknown":
            results[i] = _guarded(p, lambda p=p: _unknown_kind(p))[1]
    for i, (p, k) in enumerate(zip(paths, kinds)):
        if k != "routes":
            continue
        candidates = [str(net)] if net is not None else _nets_for_routes(p, given_nets)
        if not candidates:
            results[i] = _one_line(p, "no network to check against: pass a .net.xml too")
            continue
        first_error = None
        for net_path in candidates:
            info = load_net(net_path)
            if info is None:
                err = _one_line(p, f"cannot check against network {_show(net_path)}: it is invalid")
            else:
                err = _guarded(p, lambda p=p, info=info, net_path=net_path: validate_routes(p, info, net_path))[1]
            if err is None:
                break  # valid against one of the candidate networks
            first_error = first_error or err
        else:
            results[i] = first_error
            continue
        results[i] = None
    out = [(p, results[i]) for i, p in enumerate(paths)]
    # a --net that was not itself listed still gets its own error line
    if net is not None and str(net) not in paths and str(net) in net_errors:
        out.append((str(net), net_errors[str(net)]))
    return out


def validate_files(paths: Iterable[str | os.PathLike], net: str | os.PathLike | NetInfo | None = None) -> list[str]:
    """One-line error messages (`FILE: reason`) for the bad files among `paths`; empty when all are valid.

    Route files are checked against `net` (a path or a NetInfo) when given, else against the
    .net.xml among `paths` whose name prefixes theirs (or the only one, or any that fits).
    """
    return [err for _, err in _check_paths(paths, net) if err]


def main_validate(paths: list[str], net: str | None = None) -> int:
    """Print `OK FILE` (stdout) or `FILE: reason` (stderr) per file; 0 when all valid, else 2."""
    try:
        if not paths:
            print("validate: no files given", file=sys.stderr)
            return 2
        bad = False
        for path, err in _check_paths(paths, net):
            if err:
                bad = True
                print(err, file=sys.stderr)
            else:
                print(f"OK {_show(path)}")
        return 2 if bad else 0
    except Exception as exc:  # noqa: BLE001 - last line of defence: never a traceback
        print(f"validate: internal error: {type(exc).__name__}: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2


# ----------------------------------------------------------------------------------------------
# probe load in a child process

_PROBE_CODE = r"""
import sys
import libsumo
try:
    libsumo.start(sys.argv[1:])
    libsumo.simulationStep()
    libsumo.close()
except Exception as exc:
    sys.stderr.write("PROBE-EXCEPTION: %s\n" % " ".join(str(exc).split()))
    sys.stderr.flush()
    sys.exit(1)
"""
_PROBE_MARK = "PROBE-EXCEPTION: "


def _signal_name(num: int) -> str:
    import signal

    try:
        return signal.Signals(num).name
    except ValueError:
        return "unknown signal"


def _sumo_errors(text: str) -> tuple[list[str], str | None]:
    """SUMO's `Error: ...` messages (continuation lines joined) and the child's exception message."""
    errors: list[list[str]] = []
    current: list[str] | None = None
    exception = None
    for raw in text.splitlines():
        if raw.startswith(_PROBE_MARK):
            exception = raw[len(_PROBE_MARK):].strip()
            current = None
        elif raw.startswith("Error:"):
            current = [raw.strip()]
            errors.append(current)
        elif current is not None and raw[:1] in (" ", "\t") and raw.strip():
            current.append(raw.strip())
        else:
            current = None
    return [" ".join(e) for e in errors], exception


def probe_load_in_subprocess(net_path: str | os.PathLike, route_paths: Iterable[str | os.PathLike] = (),
                             timeout: float = 60.0, extra_args: Iterable[str] = ()) -> str | None:
    """Load net + routes with libsumo in a child process and run one simulation step.

    Returns None when SUMO loads them, else a one-line reason: SUMO's first ``Error: ...``
    message, "SUMO crashed (signal N, NAME)" or a timeout. A crash never takes this process down.
    """
    from sumo import SUMO_HOME

    sumo_bin = str(Path(SUMO_HOME) / "bin" / "sumo")
    cmd = [sumo_bin, "-n", str(net_path)]
    routes = [str(r) for r in route_paths]
    if routes:
        cmd += ["-r", ",".join(routes)]
    cmd += ["--no-step-log", "--end", "1", *extra_args]
    # like the simulator session: SUMO_HOME set, so SUMO also checks files against its XML schemas
    env = {**os.environ, "SUMO_HOME": SUMO_HOME}
    try:
        proc = subprocess.run([sys.executable, "-c", _PROBE_CODE, *cmd], capture_output=True, text=True,
                              errors="replace", timeout=timeout, env=env, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        return f"SUMO did not load the files within {timeout:g} s"
    errors, exception = _sumo_errors(proc.stderr + "\n" + proc.stdout)
    if exception and exception != "Process Error" and not errors:
        errors = [f"Error: {exception}"]
    if proc.returncode < 0:
        reason = f"SUMO crashed (signal {-proc.returncode}, {_signal_name(-proc.returncode)})"
        return f"{reason} after {errors[0]}" if errors else reason
    if proc.returncode != 0:
        if errors:
            return errors[0]
        lines = [ln.strip() for ln in proc.stderr.splitlines() if ln.strip() and not ln.startswith("Warning")]
        return " ".join(lines[-1].split()) if lines else f"SUMO failed (exit code {proc.returncode})"
    return None
