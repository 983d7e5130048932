"""Checks of SUMO route files (.rou.xml) against a validated network.

Attributes are checked by the rules of `schema`; hand-written here are the references between
ids (defined before use, as SUMO reads the file in order) and the routes' connectivity.
"""
from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.scenarios.validation.net import NetInfo
from dgmrl_sumo.scenarios.validation.schema import Rule, check_attrs, element_id, required
from dgmrl_sumo.scenarios.validation.vocabulary import DEFAULT_VTYPES, DEPART_LANE_WORDS, ROUTE_TOP_ELEMENTS
from dgmrl_sumo.scenarios.validation.xml_reader import Bad, XmlHandler, parse_xml, show_path

FLOW_RATE_ATTRS = ("period", "vehsPerHour", "perHour", "probability")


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


def _a(word: str) -> str:
    return f"an {word}" if word[:1] in "aeiou" else f"a {word}"


def check_route_edges(edges: list[str], net: NetInfo, where: str) -> None:
    """All edges known normal edges of `net` and each one connected to the next; else UserInputError."""
    if not edges:
        raise UserInputError(f"{where}: the route has no edges")
    net_name = show_path(net.path)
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


class _RouteHandler(XmlHandler):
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

    # -- references ---------------------------------------------------------------------------

    def _ref(self, kind: str, ref: str, defined: Callable[[str], bool], what: str) -> None:
        """Remember the first reference to an id not (yet) defined; SUMO needs definition before use."""
        if not defined(ref) and self.pending is None:
            self.pending = (self.line, kind, ref, what)

    def _note_defined(self, kind: str, ident: str) -> None:
        if self.pending is not None and self.pending[1] == kind and self.pending[2] == ident:
            self.later.setdefault((kind, ident), self.line)

    def _new_type_id(self, ident: str, what: str) -> None:
        """A vType or vTypeDistribution id: a default type may be redefined once, others never."""
        if ident in DEFAULT_VTYPES:
            if ident in self.defined_defaults:
                raise Bad(f"{what}: defined twice")
            self.defined_defaults.add(ident)
        elif ident in self.type_ids:
            raise Bad(f"{what}: another vType or vTypeDistribution has this id")

    def _route_ok(self, edges: list[str], what: str) -> None:
        try:
            check_route_edges(edges, self.net, what)
        except UserInputError as exc:
            raise Bad(str(exc)) from None

    def _check_edge(self, edge: str, what: str, attr: str) -> None:
        info = self.net.edges.get(edge)
        if info is None:
            raise Bad(f"{what}: {attr} edge {edge!r} is not in the network {show_path(self.net.path)}")
        if info.function != "normal":
            raise Bad(f"{what}: {attr} edge {edge!r} is {_a(info.function)} edge; use a normal edge")

    def pending_error(self) -> str | None:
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
                raise Bad("<include> is not supported: put everything in one route file so it can be checked")
            raise Bad(f"unknown element <{name}> in a route file (expected one of {', '.join(sorted(ROUTE_TOP_ELEMENTS))})")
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
            what = f"{name} {element_id(attrs, name)!r}"
            self.info.persons.add(attrs["id"])
            if name in ("person", "container"):
                check_attrs(name, attrs, what)
        elif name == "stop" and parent in ("vehicle", "flow", "trip", "route"):
            self._stop(attrs, parent_ctx)
        elif name == "interval" and depth == 2:
            values = check_attrs("interval", attrs, "interval")
            begin, end = values["begin"], values["end"]
            if begin is not None and end is not None and end < begin:
                raise Bad(f"interval: end {end:g} is before begin {begin:g}")
        self.ctx.append(ctx)

    def end(self, name):
        ctx = self.ctx.pop()
        if ctx is None:
            return
        if ctx["kind"] in ("vTypeDistribution", "routeDistribution") and ctx["n"] == 0:
            self.line = ctx["line"]
            name = repr(ctx["id"]) if ctx["id"] else "(inline)"
            raise Bad(f"{ctx['kind']} {name} is empty")
        if ctx["kind"] in ("vehicle", "flow", "trip"):
            self._vehicle_end(ctx)

    # -- elements -----------------------------------------------------------------------------

    def _vtype(self, attrs, dist_ctx):
        vid = element_id(attrs, "vType")
        self._new_type_id(vid, f"vType {vid!r}")
        max_speed = check_attrs("vType", attrs, f"vType {vid!r}")["maxSpeed"]
        if max_speed is not None:
            self.max_speed[vid] = max_speed
        self.type_ids.add(vid)
        self._note_defined("vType", vid)
        self.info.vtypes.add(vid)
        if dist_ctx is not None:
            dist_ctx["n"] += 1

    def _vtype_distribution(self, attrs):
        did = required(attrs, "id", "vTypeDistribution")
        what = f"vTypeDistribution {did!r}"
        self._new_type_id(did, what)
        members = attrs.get("vTypes", "").split()
        for member in members:
            if member not in self.type_ids:
                raise Bad(f"{what}: vType {member!r} is not defined (before this line)")
        probabilities = attrs.get("probabilities", "").split()
        if "probabilities" in attrs and len(probabilities) != len(members):
            raise Bad(f"{what}: {len(probabilities)} probabilities for {len(members)} vTypes")
        check_attrs("vTypeDistribution", attrs, what)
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
            self._ref("route", attrs["refId"], lambda r: r in self.info.routes, "routeDistribution")
            check_attrs("route", attrs, what, skip=("color",))
            parent_ctx["n"] += 1
            return
        if top:
            rid = required(attrs, "id", "route")
            what = f"route {rid!r}"
        if rid and not inline:
            if rid in self.info.routes or rid in self.info.route_distributions:
                raise Bad(f"{what}: another route or routeDistribution has this id")
        edges = Rule(required=True).check(attrs, "edges", what).split()  # none: check_route_edges says so
        self._route_ok(edges, what)
        check_attrs("route", attrs, what, skip=() if in_dist else ("probability",))
        if in_dist:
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
            did = required(attrs, "id", "routeDistribution")
            if did in self.info.routes or did in self.info.route_distributions:
                raise Bad(f"routeDistribution {did!r}: another route or routeDistribution has this id")
            self.info.route_distributions.add(did)
            self._note_defined("route", did)
        else:
            parent_ctx["inline_route"] = True
        return {"kind": "routeDistribution", "id": did, "n": 0, "line": self.line,
                "vehicle": None if top else parent_ctx}

    def _vehicle(self, kind, attrs):
        vid = element_id(attrs, kind)
        what = f"{kind} {vid!r}"
        ids = self.info.flows if kind == "flow" else self.info.vehicles
        if vid in ids:
            raise Bad(f"{what}: another {'flow' if kind == 'flow' else 'vehicle or trip'} has this id")
        ids.add(vid)
        timing = check_attrs(kind, attrs, what)
        if kind == "flow":
            self._flow_timing(attrs, what, timing)
        vtype = attrs.get("type")
        if vtype is not None:
            self._ref("vType", vtype, lambda t: t in self.type_ids, what)
        speed = check_attrs("ride", attrs, what)["departSpeed"]
        if isinstance(speed, float) and vtype in self.max_speed and speed > self.max_speed[vtype]:
            raise Bad(f"{what}: departSpeed {speed:g} exceeds maxSpeed {self.max_speed[vtype]:g} of vType {vtype!r}")

        ctx = {"kind": kind, "id": vid, "what": what, "line": self.line, "attrs": attrs,
               "inline_route": False, "edges": None}
        route = attrs.get("route")
        has_from_to = "from" in attrs or "to" in attrs
        if kind == "trip" or (kind == "flow" and has_from_to and route is None):
            if route is not None:
                raise Bad(f"{what}: a trip takes from/to edges, not a route")
            if "from" in attrs:
                ctx["edges"] = self._trip_path(attrs, what)
            # else SUMO routes the trip along its stops (checked at the end of the element)
        elif route is not None:
            if has_from_to:
                raise Bad(f"{what}: give either a route or from/to edges, not both")
            self._ref("route", route, lambda r: r in self.info.routes or r in self.info.route_distributions, what)
            ctx["edges"] = self.info.routes.get(route)
        elif has_from_to:
            ctx["edges"] = self._trip_path(attrs, what)
            ctx["inline_route"] = True
        return ctx

    def _trip_path(self, attrs, what):
        frm = attrs.get("from")
        if frm is None:
            raise Bad(f"{what}: attribute 'from' is missing")
        to = attrs.get("to", frm)
        waypoints = [frm, *attrs.get("via", "").split(), to]
        for edge, role in zip(waypoints, ["from", *["via"] * (len(waypoints) - 2), "to"]):
            self._check_edge(edge, what, role)
        path = [frm]
        for a, b in zip(waypoints, waypoints[1:]):
            leg = self.net.find_path(a, b)
            if leg is None:
                raise Bad(f"{what}: no path from edge {a!r} to edge {b!r} in {show_path(self.net.path)}")
            path.extend(leg[1:])
        return path

    @staticmethod
    def _flow_timing(attrs, what, values):
        """How many vehicles and when: begin/end in order, one rate or a number (then the rate's value)."""
        begin, end, number = values["begin"], values["end"], values["number"]
        if begin is not None and end is not None and end < begin:
            raise Bad(f"{what}: end {end:g} is before begin {begin:g}")
        rates = [key for key in FLOW_RATE_ATTRS if key in attrs]
        if len(rates) > 1:
            raise Bad(f"{what}: give only one of {', '.join(FLOW_RATE_ATTRS)} (has {', '.join(rates)})")
        if not rates and number is None:
            raise Bad(f"{what}: needs one of {', '.join(FLOW_RATE_ATTRS)} or number")
        if rates and number is not None and end is not None:
            raise Bad(f"{what}: with {rates[0]}, give end or number, not both")
        check_attrs("flow rate", attrs, what)

    def _vehicle_end(self, ctx):
        what = ctx["what"]
        attrs = ctx["attrs"]
        self.line = ctx["line"]
        if ctx["kind"] != "trip" and ctx["edges"] is None and not ctx["inline_route"] and "route" not in attrs:
            raise Bad(f"{what} has no route: give route=, an inline <route> or from/to")
        if ctx["kind"] == "trip" and "from" not in attrs and not ctx.get("stops") and not ctx.get("n_stops"):
            raise Bad(f"{what}: attribute 'from' is missing (a trip needs from/to edges or stops)")
        edges = ctx["edges"]
        lane = attrs.get("departLane")
        if edges and lane is not None and lane not in DEPART_LANE_WORDS:
            n_lanes = self.net.edges[edges[0]].n_lanes
            if int(lane) >= n_lanes:
                raise Bad(f"{what}: departLane {lane} but edge {edges[0]!r} has {n_lanes} lane(s)")
        for line, edge, stop_what in ctx.get("stops", ()):
            if edges and edge not in edges:
                self.line = line
                raise Bad(f"{stop_what}: edge {edge!r} is not on the route of {what}")

    def _stop(self, attrs, parent_ctx):
        what = "stop"
        edge = None
        if "lane" in attrs:
            lane = attrs["lane"]
            if lane not in self.net.lanes:
                raise Bad(f"{what}: lane {lane!r} is not in the network {show_path(self.net.path)}")
            edge = self.net.lanes[lane][0]
        elif "edge" in attrs:
            edge = attrs["edge"]
            self._check_edge(edge, what, "stop")
        check_attrs("stop", attrs, what)
        if isinstance(parent_ctx, dict):
            parent_ctx["n_stops"] = parent_ctx.get("n_stops", 0) + 1
            if edge is not None:
                parent_ctx.setdefault("stops", []).append((self.line, edge, what))

    def finish(self):
        pending = self.pending_error()
        if pending is not None:
            raise Bad(pending)


def validate_routes(path: str | os.PathLike, net: NetInfo, net_path: str | os.PathLike | None = None) -> RoutesInfo:
    """Check a SUMO route file against a validated network. Raises UserInputError."""
    del net_path  # net.path names the network; kept for callers that pass it
    handler = _RouteHandler(show_path(path), str(path), net)
    try:
        parse_xml(path, handler)
    except UserInputError:
        # an undefined id used earlier in the file is the first problem SUMO would hit
        pending = handler.pending_error()
        if pending is not None:
            raise UserInputError(f"{handler.shown}: {pending}") from None
        raise
    return handler.info
