"""SUMO's words (vehicle classes, edge functions, depart keywords...), mostly read from its XSD schemas.

The schemas are those of the eclipse-sumo package; each is read once, when a word of it is first needed.
"""
from __future__ import annotations

import functools
from collections.abc import Iterable, Iterator, Set
from pathlib import Path
from xml.etree import ElementTree

import sumo

_XS = "{http://www.w3.org/2001/XMLSchema}"


@functools.cache
def _xsd_words(file: str) -> dict[str, tuple[str, ...]]:
    """The enumerations of one of SUMO's XSD files ({} when it is missing or unreadable).

    Keys: 'simpleTypeName', 'complexTypeName@attribute', and 'complexTypeName/' for the names
    of the elements a complex type may hold.
    """
    try:
        # SUMO's own schema files, not user input: ElementTree may expand their internal entities
        root = ElementTree.parse(Path(sumo.SUMO_HOME, "data", "xsd", file)).getroot()
    except (OSError, ElementTree.ParseError):
        return {}

    def enumerations(node: ElementTree.Element) -> tuple[str, ...]:
        return tuple(e.get("value", "") for e in node.iter(f"{_XS}enumeration"))

    words = {node.get("name", ""): enumerations(node) for node in root.iter(f"{_XS}simpleType")}
    for node in root.iter(f"{_XS}complexType"):
        name = node.get("name", "")
        words[f"{name}/"] = tuple(e.get("name", "") for e in node.iter(f"{_XS}element"))
        for attr in node.iter(f"{_XS}attribute"):
            words[f"{name}@{attr.get('name')}"] = enumerations(attr)
    return words


class Vocab(Set):
    """A set of words read once, on first use, from SUMO's XSD files.

    `sources` are (file, key) pairs of `_xsd_words`, united; of their words, `prefix` keeps only
    those that start with it (stripped) and `drop` removes some. When an XSD or key is missing,
    the `fallback` words stand in for them. `extra` words are always added.
    """

    def __init__(self, *sources: tuple[str, str], fallback: Iterable[str], extra: Iterable[str] = (),
                 drop: Iterable[str] = (), prefix: str = ""):
        self._spec = (sources, tuple(fallback), tuple(extra), frozenset(drop), prefix)
        self._words: frozenset[str] | None = None

    @property
    def words(self) -> frozenset[str]:
        if self._words is None:
            sources, fallback, extra, drop, prefix = self._spec
            found = [_xsd_words(file).get(key) for file, key in sources]
            if all(found):
                read = {w[len(prefix):] for ws in found for w in ws if w.startswith(prefix)} - drop
            else:
                read = set(fallback)
            self._words = frozenset(read | set(extra))
        return self._words

    def __contains__(self, word: object) -> bool:
        return word in self.words

    def __iter__(self) -> Iterator[str]:
        return iter(self.words)

    def __len__(self) -> int:
        return len(self.words)


# ----------------------------------------------------------------------------------------------
# vocabularies: each from the XSD type it names, (file, 'simpleType'), (file, 'complexType@attribute')
# or (file, 'complexType/') for the elements a type holds; the fallback only when the XSD is missing

_NET, _BASE, _ROUTE = "net_file.xsd", "types/base.xsd", "types/route.xsd"
EDGE_FUNCTIONS = Vocab((_NET, "edgeType@function"),
                       fallback=("normal", "internal", "connector", "crossing", "walkingarea"))
LINK_DIRECTIONS = Vocab((_NET, "connectionType@dir"), fallback=("s", "t", "T", "l", "r", "L", "R"))
LINK_STATES = Vocab((_NET, "connectionType@state"), fallback=("M", "m", "O", "o", "=", "-", "s", "w", "Z"))
BOOL_WORDS = Vocab((_BASE, "boolType"),
                   fallback=("true", "false", "True", "False", "yes", "no", "on", "off", "1", "0", "x", "-"))
# a net's junction types, and 'unknown', which only the node type has
JUNCTION_TYPES = Vocab((_NET, "junctionType@type"), (_BASE, "nodeTypeType"), fallback=(
    "traffic_light", "traffic_light_unregulated", "traffic_light_right_on_red", "rail_signal",
    "rail_crossing", "priority", "priority_stop", "left_before_right", "right_before_left",
    "allway_stop", "zipper", "district", "unregulated", "internal", "dead_end", "unknown"))
# <param> is not in the schemas' lists but SUMO reads it anywhere
NET_TOP_ELEMENTS = Vocab((_NET, "netType/"), extra=("param",), fallback=(
    "location", "type", "edge", "tlLogic", "junction", "connection", "prohibition", "roundabout", "taz"))
# <include> is refused on its own: a file that pulls in others cannot be checked alone
ROUTE_TOP_ELEMENTS = Vocab(("routes_file.xsd", "routesType/"), extra=("param",), drop=("include",), fallback=(
    "vType", "vTypeDistribution", "route", "routeDistribution", "vehicle", "flow", "trip",
    "person", "personFlow", "container", "containerFlow", "interval"))
# the models with a <carFollowing-NAME> element, and two that SUMO knows without one
CAR_FOLLOW_MODELS = Vocab((_ROUTE, "vTypeBaseType/"), prefix="carFollowing-", extra=("KraussX", "Rail"), fallback=(
    "Krauss", "KraussOrig1", "KraussPS", "SmartSK", "Daniel1", "PWagner2009", "BKerner", "IDM", "IDMM",
    "EIDM", "Wiedemann", "W99", "ACC", "CACC", "CC"))
LANE_CHANGE_MODELS = Vocab((_ROUTE, "vTypeBaseType@laneChangeModel"),
                           fallback=("default", "DK2008", "LC2013", "LC2013_CC", "SL2015"))
COLOR_NAMES = Vocab((_BASE, "colorType"), fallback=(
    "red", "green", "blue", "yellow", "cyan", "magenta", "orange", "white", "black", "grey", "gray",
    "invisible", "random"))
# 'now' is accepted by SUMO's parser but not listed in departType
DEPART_WORDS = Vocab((_ROUTE, "departType"), extra=("now",),
                     fallback=("triggered", "containerTriggered", "split", "begin"))
DEPART_LANE_WORDS = Vocab((_ROUTE, "departLaneType"),
                          fallback=("random", "free", "allowed", "first", "best", "best_prob"))
DEPART_POS_WORDS = Vocab((_ROUTE, "departPosType"), fallback=(
    "random", "random_free", "random_location", "free", "base", "last", "stop", "splitFront"))
DEPART_SPEED_WORDS = Vocab((_ROUTE, "departSpeedType"),
                           fallback=("random", "max", "desired", "speedLimit", "last", "avg"))
ARRIVAL_LANE_WORDS = Vocab((_ROUTE, "arrivalLaneType"), fallback=("current", "first", "random"))
ARRIVAL_POS_WORDS = Vocab((_ROUTE, "arrivalPosType"), fallback=("random", "max"))
ARRIVAL_SPEED_WORDS = Vocab((_ROUTE, "arrivalSpeedType"), fallback=("current",))

# The schemas type vClass as a plain string: SUMO 1.28's classes, checked against the sumo binary.
VEHICLE_CLASSES = frozenset({
    "ignoring", "private", "emergency", "authority", "army", "vip", "passenger", "hov", "taxi",
    "bus", "coach", "delivery", "truck", "trailer", "tram", "rail_urban", "rail", "rail_electric",
    "rail_fast", "motorcycle", "moped", "bicycle", "pedestrian", "evehicle", "ship", "container",
    "cable_car", "subway", "aircraft", "wheelchair", "scooter", "drone", "custom1", "custom2",
    # deprecated spellings SUMO still accepts
    "public_emergency", "public_authority", "public_army", "public_transport", "transport",
    "lightrail", "cityrail", "rail_slow",
})
DEFAULT_VTYPES = frozenset({
    "DEFAULT_VEHTYPE", "DEFAULT_PEDTYPE", "DEFAULT_BIKETYPE", "DEFAULT_CONTAINERTYPE",
    "DEFAULT_TAXITYPE", "DEFAULT_RAILTYPE",
})
