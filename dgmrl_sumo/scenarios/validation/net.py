"""Checks of SUMO networks (.net.xml): attributes by the rules of `schema`, then cross-references.

Hand-written here: references between edges, lanes, junctions and connections, the junctions'
request matrices, and lane lengths against their drawn shapes.
"""
from __future__ import annotations

import math
import os
import re
from collections import deque
from dataclasses import dataclass, field
from typing import NamedTuple

from dgmrl_sumo.scenarios.validation.schema import Int, OneOf, check_attrs, required
from dgmrl_sumo.scenarios.validation.vocabulary import BOOL_WORDS, NET_TOP_ELEMENTS
from dgmrl_sumo.scenarios.validation.xml_reader import Bad, XmlHandler, parse_xml, show_path

LENGTH_TOLERANCE = 10.0  # a lane's length attribute may differ from its drawn shape by this factor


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


def _polyline_length(points: list[tuple[float, ...]]) -> float:
    total = 0.0
    for a, b in zip(points, points[1:]):
        if len(a) != len(b):  # mixed 2D/3D points: compare in the plane
            a, b = a[:2], b[:2]
        total += math.dist(a, b)
    return total


class _NetHandler(XmlHandler):
    root_names = ("net",)
    kind = "SUMO network (.net.xml)"

    def __init__(self, shown: str, path: str):
        super().__init__(shown)
        self.info = NetInfo(path=str(path))
        self.edge: str | None = None
        self.edge_function = "normal"
        self.edge_lanes: dict[int, tuple[str, float]] = {}
        self.edge_line = 0
        self.edge_mismatch: tuple[int, str] | None = None  # first lane whose length does not fit its shape
        self.edge_consistent = False  # some lane's length fits its shape
        self.edge_nodes: dict[str, tuple[str, str, int]] = {}  # edge -> (from, to, line)
        self.tl_programs: set[tuple[str, str]] = set()
        self.tl: tuple[str, int] | None = None  # current tlLogic (id, state length or -1)
        # references resolved at the end: (line, kind, id, what)
        self.refs: list[tuple[int, str, str, str]] = []
        self.connections: list[tuple[int, str, str, int, int, str | None]] = []
        self.junction: str | None = None
        self.internal_lanes: list[tuple[int, str, str, int]] = []
        self.junction_requests: list[tuple[int, dict]] | None = None

    def root(self, name, attrs):
        version = attrs.get("version")
        if version is None:
            raise Bad("<net> has no 'version' attribute (not written by netconvert/netedit?)")
        if not re.fullmatch(r"\d+(\.\d+)*", version.strip()):
            raise Bad(f"<net> version={version!r} is not a version number like 1.20")

    def start(self, name, attrs):
        depth = len(self.stack)
        parent = self.stack[-2]
        if depth == 2 and name not in NET_TOP_ELEMENTS:
            raise Bad(f"unknown element <{name}> in a network (expected one of {', '.join(sorted(NET_TOP_ELEMENTS))})")
        if name == "edge" and depth == 2:
            self._edge(attrs)
        elif name == "lane" and parent == "edge":
            self._lane(attrs)
        elif name == "junction" and depth == 2:
            self._junction(attrs)
        elif name == "connection" and depth == 2:
            self._connection(attrs)
        elif name == "location" and depth == 2:
            self.info.location = dict(attrs)
            check_attrs("location", attrs, "location")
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
            lane = check_attrs("neigh", attrs, "neigh")["lane"]
            self.refs.append((self.line, "lane", lane, "neigh of lane"))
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
        eid = required(attrs, "id", "edge")
        what = f"edge {eid!r}"
        if eid in self.info.edges or eid == self.edge:
            raise Bad(f"{what}: duplicate edge id")
        function = attrs.get("function", "normal")
        values = check_attrs("edge", attrs, what, skip=() if function == "normal" else ("from", "to"))
        if function == "normal":
            self.edge_nodes[eid] = (values["from"], values["to"], self.line)
        self.edge, self.edge_function, self.edge_lanes, self.edge_line = eid, function, {}, self.line
        self.edge_mismatch, self.edge_consistent = None, False

    def _lane(self, attrs):
        if self.edge is None:
            raise Bad("<lane> outside an <edge>")
        lid = required(attrs, "id", f"lane of edge {self.edge!r}")
        what = f"lane {lid!r}"
        if lid in self.info.lanes:
            raise Bad(f"{what}: duplicate lane id")
        index = Int(ge=0, required=True).check(attrs, "index", what)  # the lane's id within its edge
        if index in self.edge_lanes:
            raise Bad(f"{what}: edge {self.edge!r} has two lanes with index {index}")
        values = check_attrs("lane", attrs, what)
        length = values["length"]
        if self.edge_function == "normal":
            drawn = _polyline_length(values["shape"])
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
            raise Bad(f"edge {eid!r} has no lanes")
        if sorted(lanes) != list(range(len(lanes))):
            self.line = self.edge_line
            raise Bad(f"edge {eid!r}: lane indices {sorted(lanes)} are not 0..{len(lanes) - 1}")
        if self.edge_mismatch is not None and not self.edge_consistent:
            self.line = self.edge_mismatch[0]
            raise Bad(self.edge_mismatch[1])
        self.info.edges[eid] = EdgeInfo(len(lanes), lanes[0][1], self.edge_function)
        if self.edge_function == "normal":
            self.info.successors.setdefault(eid, set())
        self.edge = None

    def _junction(self, attrs):
        jid = required(attrs, "id", "junction")
        what = f"junction {jid!r}"
        if jid in self.info.junctions:
            raise Bad(f"{what}: duplicate junction id")
        values = check_attrs("junction", attrs, what)
        for key in ("incLanes", "intLanes"):
            for lane in attrs.get(key, "").split():
                self.refs.append((self.line, "lane", lane, f"{what} {key}"))
        self.info.junctions[jid] = (values["x"], values["y"])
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
            index = Int(ge=0, required=True).check(attrs, "index", what)
            if index >= n or index in seen:
                raise Bad(f"{what}: index {index} is repeated or not below the number of requests ({n})")
            seen.add(index)
            for key in ("response", "foes"):
                value = required(attrs, key, what)
                if len(value) != n or set(value) - {"0", "1"}:
                    raise Bad(f"{what} {index}: {key}={value!r} must be a string of {n} 0/1 characters")
            OneOf(BOOL_WORDS, "is not a boolean").check(attrs, "cont", f"{what} {index}")

    def _connection(self, attrs):
        frm = required(attrs, "from", "connection")
        to = required(attrs, "to", "connection")
        what = f"connection {frm}->{to}"
        values = check_attrs("connection", attrs, what)
        via = attrs.get("via")
        if via is not None:
            self.refs.append((self.line, "lane", via, f"{what} via"))
        # `tl` is not cross-checked: rail signals get their logic from SUMO, not from a <tlLogic>
        self.connections.append((self.line, frm, to, values["fromLane"], values["toLane"], via))

    def _tl_logic(self, attrs):
        tid = required(attrs, "id", "tlLogic")
        program = attrs.get("programID", "0")
        if (tid, program) in self.tl_programs:
            raise Bad(f"tlLogic {tid!r}: program {program!r} defined twice")
        self.tl_programs.add((tid, program))
        self.info.tl_ids.add(tid)
        check_attrs("tlLogic", attrs, f"tlLogic {tid!r}")
        self.tl = (tid, -1)

    def _phase(self, attrs):
        if self.tl is None:
            return
        tid, n_links = self.tl
        what = f"tlLogic {tid!r} phase"
        state = check_attrs("phase", attrs, what)["state"]
        if n_links >= 0 and len(state) != n_links:
            raise Bad(f"{what}: state {state!r} has {len(state)} signals, earlier phases have {n_links}")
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
            raise Bad(f"line {line}: {reason}")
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
            raise Bad(f"line {line}: {reason}")
        if not any(e.function == "normal" for e in info.edges.values()):
            raise Bad("the network has no normal (non-internal) edge")


def validate_net(path: str | os.PathLike) -> NetInfo:
    """Check a SUMO network file; returns what route checks need. Raises UserInputError."""
    handler = _NetHandler(show_path(path), str(path))
    parse_xml(path, handler)
    return handler.info
