"""Validation of user files: a bad file gives one line `FILE: reason` and exit code 2, never a traceback.

The corpus of bad files is tests/data/bad/ (written by hand; route files there refer to the
edges of the network that the `good_net` fixture builds with netconvert).
"""
from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest
import sumo
from helpers import DATA, ROOT, sumo_probe

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import display
from dgmrl_sumo.scenarios import check
from dgmrl_sumo.scenarios import validation as V
from dgmrl_sumo.scenarios.validation import xml_reader

BAD = DATA / "bad"

NODES = """<nodes>
    <node id="W" x="-100" y="0" type="priority"/>
    <node id="C" x="0" y="0" type="priority"/>
    <node id="E" x="100" y="0" type="priority"/>
    <node id="S" x="0" y="-100" type="priority"/>
    <node id="X1" x="0" y="200" type="priority"/>
    <node id="X2" x="100" y="200" type="priority"/>
</nodes>
"""
# A T-junction W-C-E with S below, no U-turns; X is an island edge that no road reaches.
EDGES = """<edges>
    <edge id="WC" from="W" to="C" numLanes="2" speed="13.9"/>
    <edge id="CW" from="C" to="W" numLanes="1" speed="13.9"/>
    <edge id="CE" from="C" to="E" numLanes="1" speed="13.9"/>
    <edge id="EC" from="E" to="C" numLanes="1" speed="13.9"/>
    <edge id="SC" from="S" to="C" numLanes="1" speed="13.9"/>
    <edge id="CS" from="C" to="S" numLanes="1" speed="13.9"/>
    <edge id="X" from="X1" to="X2" numLanes="1" speed="13.9"/>
</edges>
"""
# Uses many features SUMO accepts, so that the validator is shown not to reject them.
GOOD_ROUTES = """<?xml version="1.0" encoding="UTF-8"?>
<routes>
    <vType id="car" accel="2.6" decel="4.5" sigma="0.5" length="5" minGap="2.5" maxSpeed="13.9"
           speedFactor="normc(1,0.1,0.5,1.5)" vClass="passenger" color="1,1,0" impatience="off"/>
    <vType id="DEFAULT_VEHTYPE" maxSpeed="12"/>
    <vTypeDistribution id="mix">
        <vType id="slow" maxSpeed="8" probability="0.3" speedFactor="0.9"/>
        <vType id="fast" maxSpeed="15" probability="0.7" speedFactor="norm(1.1,0.05)">
            <param key="note" value="a parameter"/>
        </vType>
    </vTypeDistribution>
    <route id="west_east" edges="WC CE" color="#ff0000"/>
    <route id="south_west" edges="SC CW"/>
    <routeDistribution id="from_west">
        <route id="west_south" edges="WC CS" probability="1"/>
        <route refId="west_east" probability="2"/>
    </routeDistribution>
    <vehicle id="v0" type="car" depart="0" route="west_east" departLane="1" departSpeed="max" departPos="random"/>
    <vehicle id="v1" type="mix" depart="0:00:02" route="from_west"/>
    <vehicle id="v2" depart="3">
        <route edges="EC CS"/>
        <stop lane="CS_0" duration="2"/>
    </vehicle>
    <trip id="t0" type="car" depart="4" from="SC" to="CE"/>
    <flow id="f0" type="car" begin="0" end="60" vehsPerHour="600" from="WC" to="CE"/>
    <flow id="f1" type="mix" begin="0" number="5" route="south_west"/>
    <flow id="f2" begin="0" end="60" probability="0.1" route="from_west"/>
    <flow id="f3" begin="0" end="60" period="exp(0.2)">
        <route edges="SC CE"/>
    </flow>
    <person id="p0" depart="0">
        <walk edges="WC CE"/>
    </person>
</routes>
"""


def _sumo_bin(name: str) -> str:
    return str(Path(sumo.SUMO_HOME) / "bin" / name)


@pytest.fixture(scope="session")
def good_net(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("net")
    (folder / "t.nod.xml").write_text(NODES)
    (folder / "t.edg.xml").write_text(EDGES)
    out = folder / "t.net.xml"
    subprocess.run([_sumo_bin("netconvert"), "-n", "t.nod.xml", "-e", "t.edg.xml", "-o", out.name,
                    "--offset.disable-normalization", "true", "--no-turnarounds", "true"],
                   cwd=folder, check=True, capture_output=True, timeout=60)
    return out


@pytest.fixture(scope="session")
def good_routes(good_net) -> Path:
    path = good_net.parent / "t_traffic.rou.xml"
    path.write_text(GOOD_ROUTES)
    return path


@pytest.fixture(scope="session")
def empty_routes(good_net) -> Path:
    path = good_net.parent / "empty.rou.xml"
    path.write_text("<routes/>\n")
    return path


def _run(capsys, paths, net=None) -> tuple[int, str, str]:
    rc = check.main_validate([str(p) for p in paths], net=str(net) if net else None)
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def _assert_one_line(rc: int, out: str, err: str, path: Path, expected: str = "") -> str:
    assert rc == 2
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(display(path) + ": "), lines[0]
    assert "Traceback" not in err
    assert expected in lines[0], lines[0]
    return lines[0]


# (file in tests/data/bad, a part of the reason that must be there)
BAD_CASES = [
    # pre-checks
    ("empty.net.xml", "empty file"),
    ("whitespace.rou.xml", "empty file (only white space)"),
    ("garbage.net.xml", "not an XML file"),
    ("binary.net.xml", "binary file (NUL byte at offset 10)"),
    ("latin1_in_utf8.rou.xml", "line 3: not UTF-8 text"),
    ("notes.txt", "unknown file kind"),
    # XML syntax and safety
    ("html.net.xml", "line 1: DOCTYPE declaration ('html') not allowed"),
    ("billion_laughs.net.xml", "line 2: DOCTYPE declaration ('net') not allowed"),
    ("external_entity.rou.xml", "DOCTYPE declaration ('routes') not allowed"),
    ("parameter_entity.net.xml", "DOCTYPE declaration"),
    ("undefined_entity.net.xml", "line 3: undefined entity"),
    ("syntax_error.net.xml", "line 12: not well-formed (invalid token)"),
    ("mismatched_tag.rou.xml", "line 4: mismatched tag"),
    ("junk_after_root.rou.xml", "line 3: junk after document element"),
    ("truncated.net.xml", "line 15: unclosed token (the file ends before the XML is complete: truncated?)"),
    ("truncated_between_elements.net.xml", "no element found (the file ends before the XML is complete"),
    # wrong kind of file
    ("html_no_doctype.net.xml", "line 1: root element is <html>, expected <net>"),
    ("routes_as_net.net.xml", "line 2: root element is <routes>, expected <net>"),
    ("net_as_routes.rou.xml", "line 3: root element is <net>, expected <routes>"),
    # network contents
    ("lane_speed_negative.net.xml", "line 12: lane 'AB_0': speed='-5' must be > 0"),
    ("lane_speed_zero.net.xml", "speed='0' must be > 0"),
    ("lane_length_abc.net.xml", "line 12: lane 'AB_0': length='abc' is not a number"),
    ("lane_length_nan.net.xml", "length='NaN' must be a finite number"),
    ("lane_length_inf.net.xml", "length='inf' must be a finite number"),
    ("lane_length_vs_shape.net.xml", "length=5000.00 does not match its shape (100.0 m long)"),
    ("lane_shape_one_point.net.xml", "shape needs at least 2 points, has 1"),
    ("lane_shape_non_numeric.net.xml", "shape point 'abc,def' is not numeric"),
    ("lane_shape_missing.net.xml", "attribute 'shape' is missing"),
    ("lane_width_zero.net.xml", "width='0' must be > 0"),
    ("lane_index_gap.net.xml", "line 11: edge 'AB': lane indices [1] are not 0..0"),
    ("edge_no_lanes.net.xml", "line 14: edge 'BC' has no lanes"),
    ("duplicate_edge.net.xml", "line 14: edge 'AB': duplicate edge id"),
    ("edge_unknown_junction.net.xml", "edge 'BC': to-junction 'Z' is not defined"),
    ("junction_bad_type.net.xml", "junction 'B': type='prio' is not a SUMO junction type"),
    ("junction_x_abc.net.xml", "junction 'C': x='abc' is not a number"),
    ("junction_unknown_lane.net.xml", "lane 'XY_0' is not defined"),
    ("connection_unknown_edge.net.xml", "line 24: connection AX->BC: edge 'AX' is not defined"),
    ("connection_bad_lane.net.xml", "fromLane 3 but edge 'AB' has 1 lane(s)"),
    ("connection_via_unknown.net.xml", "lane ':B_9_0' is not defined"),
    ("unknown_element.net.xml", "line 24: unknown element <junktion>"),
    ("no_normal_edge.net.xml", "the network has no normal (non-internal) edge"),
    ("request_bad_foes.net.xml", "line 20: junction 'B' request 0: foes='01' must be a string of 1 0/1 characters"),
    ("connection_bad_dir.net.xml", "connection AB->BC: dir='x' is not one of"),
    ("xml_version.net.xml", "line 1: unsupported XML version '2.0'"),
    ("segfault_deleted_connection.net.xml", "line 8: internal lane ':B_0_0' is not the 'via' of any connection"),
    ("segfault_via_removed.net.xml", "line 8: internal lane ':B_0_0' is not the 'via' of any connection"),
    ("internal_no_onward.net.xml", "line 8: internal lane ':B_0_0' has no connection leading on"),
    ("connection_no_state.net.xml", "connection AB->BC: attribute 'state' is missing"),
    ("location_incomplete.net.xml", "line 5: location: attribute 'convBoundary' is missing"),
    ("net_no_version.net.xml", "line 3: <net> has no 'version' attribute"),
    # route files (checked against good_net)
    ("unknown_edge.rou.xml", "line 5: route 'r': edge 'NOPE' is not in the network"),
    ("disconnected.rou.xml", "line 5: route 'r': edges 'CE' and 'EC' are not connected"),
    ("internal_edge.rou.xml", "edge ':C_0' is an internal edge"),
    ("empty_edges.rou.xml", "route 'r': the route has no edges"),
    ("trip_no_path.rou.xml", "trip 't': no path from edge 'WC' to edge 'X'"),
    ("trip_unknown_edge.rou.xml", "trip 't': from edge 'QQ' is not in the network"),
    ("vtype_sigma.rou.xml", "line 5: vType 'bad': sigma='1.5' must be <= 1"),
    ("vtype_accel_negative.rou.xml", "accel='-2' must be > 0"),
    ("vtype_length_abc.rou.xml", "length='abc' is not a number"),
    ("vtype_speedfactor.rou.xml", "speedFactor='uniform(0.5,1.5)' must be a number > 0, norm("),
    ("vtype_vclass.rou.xml", "vClass='passanger' is not known to SUMO"),
    ("vtype_duplicate.rou.xml", "vType 'car': another vType or vTypeDistribution has this id"),
    ("undefined_vtype.rou.xml", "line 6: vehicle 'v': vType 'truck' is not defined"),
    ("vtype_after_use.rou.xml", "vType 'late' is used before it is defined (line 7)"),
    ("undefined_route.rou.xml", "vehicle 'v': route 'nowhere' is not defined"),
    ("vehicle_no_route.rou.xml", "vehicle 'v' has no route"),
    ("vehicle_duplicate.rou.xml", "line 7: vehicle 'v': another vehicle or trip has this id"),
    ("depart_negative.rou.xml", "depart='-1' must be >= 0"),
    ("depart_abc.rou.xml", "depart='soon' is not a time"),
    ("depart_lane.rou.xml", "departLane 2 but edge 'WC' has 2 lane(s)"),
    ("depart_speed_too_high.rou.xml", "departSpeed 20 exceeds maxSpeed 13.9 of vType 'car'"),
    ("flow_no_rate.rou.xml", "flow 'f': needs one of period, vehsPerHour, perHour, probability or number"),
    ("flow_probability.rou.xml", "probability='1.5' must be <= 1"),
    ("flow_end_before_begin.rou.xml", "flow 'f': end 10 is before begin 100"),
    ("flow_period_zero.rou.xml", "period='0' must be > 0"),
    ("flow_two_rates.rou.xml", "give only one of period"),
    ("unknown_element.rou.xml", "line 6: unknown element <vehicel>"),
    ("include.rou.xml", "<include> is not supported"),
    ("route_distribution_empty.rou.xml", "routeDistribution 'd' is empty"),
    ("stop_unknown_lane.rou.xml", "line 7: stop: lane 'CE_5' is not in the network"),
    ("from_junction.rou.xml", "'fromJunction' is not supported"),
    ("vehicle_bad_id.rou.xml", "vehicle id 'car;1' contains characters SUMO does not allow"),
    # yaml (the scenario catalogue's checks)
    ("bad.yaml", "line 4"),
    ("list.yaml", ""),
    ("binary.yaml", "binary file"),
]


def test_corpus_and_cases_agree():
    assert sorted(p.name for p in BAD.iterdir()) == sorted(name for name, _ in BAD_CASES)


@pytest.mark.parametrize("name, expected", BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_file_gives_one_line(name, expected, good_net, capsys):
    path = BAD / name
    net = good_net if name.endswith(".rou.xml") else None
    rc, out, err = _run(capsys, [path], net)
    _assert_one_line(rc, out, err, path, expected)
    assert check.validate_files([path], net=net) == [err.strip()]


# Files SUMO itself refuses (or crashes on: net_no_version): so these rejections are not over-strict.
SUMO_ALSO_REJECTS = [
    "truncated.net.xml", "request_bad_foes.net.xml", "connection_bad_dir.net.xml", "xml_version.net.xml",
    "internal_no_onward.net.xml", "location_incomplete.net.xml", "net_no_version.net.xml",
    "trip_no_path.rou.xml", "vtype_sigma.rou.xml", "vtype_after_use.rou.xml",
    "vtype_speedfactor.rou.xml", "vehicle_bad_id.rou.xml",
]


@pytest.mark.slow
@pytest.mark.parametrize("name", SUMO_ALSO_REJECTS)
def test_sumo_rejects_them_too(name, good_net, empty_routes):
    path = BAD / name
    if name.endswith(".net.xml"):
        reason = sumo_probe.probe_load_in_subprocess(path, [empty_routes], timeout=60)
    else:
        reason = sumo_probe.probe_load_in_subprocess(good_net, [path], timeout=60)
    assert reason is not None and reason.startswith(("Error:", "SUMO crashed")), reason
    assert "\n" not in reason


@pytest.mark.slow
@pytest.mark.parametrize("name", ["segfault_deleted_connection.net.xml", "segfault_via_removed.net.xml"])
def test_nets_that_crash_sumo_are_caught(name, empty_routes, capsys):
    """SUMO 1.28 segfaults on these hand-edited nets: validation must stop them first."""
    path = BAD / name
    reason = sumo_probe.probe_load_in_subprocess(path, [empty_routes], timeout=60)
    assert reason is not None  # "SUMO crashed (signal 11, SIGSEGV)" with SUMO 1.28
    rc, out, err = _run(capsys, [path])
    _assert_one_line(rc, out, err, path, "is not the 'via' of any connection")


def test_route_file_without_network(capsys):
    path = BAD / "unknown_edge.rou.xml"
    rc, out, err = _run(capsys, [path])
    _assert_one_line(rc, out, err, path, "no network to check against: pass a .net.xml too")


def test_route_file_against_invalid_network(capsys):
    route, net = BAD / "unknown_edge.rou.xml", BAD / "truncated.net.xml"
    rc, out, err = _run(capsys, [net, route])
    lines = err.splitlines()
    assert rc == 2 and len(lines) == 2 and "Traceback" not in err
    assert lines[0].startswith(display(net) + ": ")
    assert lines[1] == f"{display(route)}: cannot check against network {display(net)}: it is invalid"


def test_missing_file_and_directory(tmp_path, capsys):
    missing = tmp_path / "nope.net.xml"
    rc, out, err = _run(capsys, [missing])
    _assert_one_line(rc, out, err, missing, "no such file")
    folder = tmp_path / "folder.net.xml"
    folder.mkdir()
    rc, out, err = _run(capsys, [folder])
    _assert_one_line(rc, out, err, folder, "is a directory")


# -- good files -----------------------------------------------------------------------------------


def test_good_net_and_routes(good_net, good_routes, capsys):
    rc, out, err = _run(capsys, [good_net, good_routes])
    assert (rc, err) == (0, "")
    assert out.splitlines() == [f"OK {display(good_net)}", f"OK {display(good_routes)}"]

    net = V.validate_net(good_net)
    assert net.edges["WC"] == V.EdgeInfo(2, net.edges["WC"].length, "normal")
    assert 80 < net.edges["WC"].length < 100
    assert set(net.normal_edges) == {"WC", "CW", "CE", "EC", "SC", "CS", "X"}
    assert any(info.function == "internal" for info in net.edges.values())
    assert net.successors["WC"] == {"CE", "CS"}
    assert net.successors["CE"] == set() and net.successors["X"] == set()
    assert net.find_path("SC", "CW") == ["SC", "CW"]
    assert net.find_path("WC", "X") is None
    assert set(net.junctions) >= {"W", "C", "E", "S", "X1", "X2"}

    routes = V.validate_routes(good_routes, net, good_net)
    assert routes.route_ids == {"west_east", "south_west", "west_south"}
    assert routes.routes["west_east"] == ["WC", "CE"]
    assert routes.route_distributions == {"from_west"}
    assert routes.vtypes == {"car", "DEFAULT_VEHTYPE", "slow", "fast"}
    assert routes.vtype_distributions == {"mix"}
    assert routes.vehicles == {"v0", "v1", "v2", "t0"}
    assert routes.flows == {"f0", "f1", "f2", "f3"}


def test_route_matched_to_net_by_name(good_net, good_routes, tmp_path, capsys):
    """routes/<net>_*.rou.xml goes with networks/<net>.net.xml when several nets are given."""
    other = tmp_path / "other.net.xml"
    other.write_bytes((BAD / "lane_speed_zero.net.xml").read_bytes().replace(b'speed="0"', b'speed="5"'))
    rc, out, err = _run(capsys, [other, good_net, good_routes])
    assert (rc, err) == (0, ""), err
    assert len(out.splitlines()) == 3
    bad = good_net.parent / "t_bad.rou.xml"  # named after t.net.xml: checked against that one only
    bad.write_bytes((BAD / "unknown_edge.rou.xml").read_bytes())
    rc, out, err = _run(capsys, [other, good_net, bad])
    _assert_one_line(rc, out.replace(f"OK {display(other)}\n", "").replace(f"OK {display(good_net)}\n", ""),
                     err, bad, f"edge 'NOPE' is not in the network {display(good_net)}")


def test_route_without_matching_name_tries_every_net(good_net, good_routes, tmp_path, capsys):
    other = tmp_path / "other.net.xml"
    other.write_bytes((BAD / "lane_speed_zero.net.xml").read_bytes().replace(b'speed="0"', b'speed="5"'))
    unnamed = tmp_path / "traffic.rou.xml"
    unnamed.write_text(GOOD_ROUTES)
    rc, out, err = _run(capsys, [other, good_net, unnamed])
    assert (rc, err) == (0, ""), err


@pytest.mark.slow
def test_good_files_load_in_sumo(good_net, good_routes):
    assert sumo_probe.probe_load_in_subprocess(good_net, [good_routes], timeout=60) is None


NETGENERATE_VARIANTS = {
    "pedestrians": ["--grid", "--grid.number", "3", "--sidewalks.guess", "--crossings.guess", "--tls.guess"],
    "no_internal_links": ["--spider", "--spider.arm-number", "4", "--spider.circle-number", "2", "--no-internal-links"],
    "lefthand": ["--rand", "--rand.iterations", "30", "--seed", "3", "--lefthand", "--default.lanenumber", "2"],
    "allway_roadcenter": ["--grid", "--grid.number", "3", "--default-junction-type", "allway_stop",
                          "--default.spreadtype", "roadCenter"],
}


@pytest.mark.slow
@pytest.mark.parametrize("variant", sorted(NETGENERATE_VARIANTS))
def test_generated_net_variants_are_accepted(variant, tmp_path, empty_routes):
    net = tmp_path / f"{variant}.net.xml"
    subprocess.run([_sumo_bin("netgenerate"), *NETGENERATE_VARIANTS[variant], "-o", str(net)],
                   check=True, capture_output=True, timeout=60)
    info = V.validate_net(net)
    assert info.normal_edges
    if variant == "pedestrians":
        assert {"crossing", "walkingarea"} <= {e.function for e in info.edges.values()}
    assert sumo_probe.probe_load_in_subprocess(net, [empty_routes], timeout=60) is None


def test_custom_length_and_3d_shapes_are_accepted(tmp_path):
    """netconvert keeps an edge's custom length (here 500 m on a ~110 m drawing) and z coordinates."""
    (tmp_path / "z.nod.xml").write_text('<nodes><node id="a" x="0" y="0" z="0"/><node id="b" x="100" y="0" z="10"/>'
                                        '<node id="c" x="200" y="50" z="0"/></nodes>')
    (tmp_path / "z.edg.xml").write_text('<edges><edge id="ab" from="a" to="b" numLanes="2" shape="0,0,0 50,20,5 100,0,10"/>'
                                        '<edge id="bc" from="b" to="c" length="500"/></edges>')
    subprocess.run([_sumo_bin("netconvert"), "-n", "z.nod.xml", "-e", "z.edg.xml", "-o", "z.net.xml"],
                   cwd=tmp_path, check=True, capture_output=True, timeout=60)
    info = V.validate_net(tmp_path / "z.net.xml")
    assert info.edges["bc"].length == 500.0 and info.connected("ab", "bc")


def test_check_route_edges(good_net):
    net = V.validate_net(good_net)
    V.check_route_edges(["WC", "CE"], net, "ego")
    with pytest.raises(UserInputError, match=r"^scen\.ego\.route: edge 'ZZ' is not in the network"):
        V.check_route_edges(["WC", "ZZ"], net, "scen.ego.route")
    with pytest.raises(UserInputError, match=r"^ego: edges 'CE' and 'EC' are not connected .*'CE' leads nowhere"):
        V.check_route_edges(["WC", "CE", "EC"], net, "ego")
    with pytest.raises(UserInputError, match=r"^ego: edges 'WC' and 'CW' are not connected .*'CE', 'CS'"):
        V.check_route_edges(["WC", "CW"], net, "ego")
    with pytest.raises(UserInputError, match="internal edge"):
        V.check_route_edges([next(e for e, i in net.edges.items() if i.function == "internal")], net, "ego")
    with pytest.raises(UserInputError, match="^ego: the route has no edges"):
        V.check_route_edges([], net, "ego")


# -- truncation, size, speed ------------------------------------------------------------------------


@pytest.mark.parametrize("fraction", [0.05, 0.2, 0.35, 0.5, 0.65, 0.8, 0.95, 0.999])
def test_truncated_net_rejected_with_line(fraction, good_net, tmp_path, capsys):
    data = good_net.read_bytes()
    cut = tmp_path / "cut.net.xml"
    cut.write_bytes(data[: int(len(data) * fraction)])
    rc, out, err = _run(capsys, [cut])
    line = _assert_one_line(rc, out, err, cut)
    assert ": line " in line and "truncated?" in line


def test_size_cap(good_net, monkeypatch, capsys):
    monkeypatch.setattr(xml_reader, "MAX_FILE_BYTES", 1000)
    rc, out, err = _run(capsys, [good_net])
    _assert_one_line(rc, out, err, good_net, "file too large")


@pytest.mark.parametrize("head, expected", [
    (b"", "binary file (NUL byte at offset 0)"),
    (b"junk junk junk " * 5000, "not an XML file"),
    (b'<net version="1.20">' + b"x" * 70000 + b"\x01", "line 1: not well-formed"),
    (b"<?xml version='1.0'?>\n<net>\n" + b"\xff" + b" " * 70000, "line 3: not UTF-8 text"),
])
def test_huge_junk_rejected_fast(head, expected, tmp_path, capsys):
    path = tmp_path / "huge.net.xml"
    with open(path, "wb") as f:
        f.write(head)
        f.truncate(150 * 2**20)  # sparse: 150 MB without writing them
    start = time.perf_counter()
    rc, out, err = _run(capsys, [path])
    assert time.perf_counter() - start < 2.0
    _assert_one_line(rc, out, err, path, expected)


def test_net_option_naming_a_missing_file(tmp_path, capsys):
    route, net = BAD / "unknown_edge.rou.xml", tmp_path / "none.net.xml"
    rc, out, err = _run(capsys, [route], net=net)
    assert rc == 2 and out == "" and "Traceback" not in err
    assert err.splitlines() == [f"{display(route)}: cannot check against network {display(net)}: it is invalid",
                                f"{display(net)}: no such file"]


def test_odd_paths_never_raise(capsys):
    rc, out, err = _run(capsys, ["bad\0name.net.xml", "bad\0name.txt", ""])
    assert rc == 2 and out == "" and "Traceback" not in err
    assert len(err.splitlines()) == 3


def test_deep_nesting_reason(good_net, tmp_path, capsys):
    path = tmp_path / "deep.rou.xml"
    path.write_text("<routes>\n" + "<param>" * 200 + "</param>" * 200 + "</routes>")
    rc, out, err = _run(capsys, [path], net=good_net)
    _assert_one_line(rc, out, err, path, "nested deeper than")


def test_one_megabyte_net_is_fast(tmp_path):
    net = tmp_path / "grid.net.xml"
    subprocess.run([_sumo_bin("netgenerate"), "--grid", "--grid.number", "10", "--grid.length", "100",
                    "--default.lanenumber", "2", "--default-junction-type", "traffic_light", "-o", str(net)],
                   check=True, capture_output=True, timeout=60)
    assert net.stat().st_size > 1_000_000
    start = time.perf_counter()
    info = V.validate_net(net)
    elapsed = time.perf_counter() - start
    assert len(info.normal_edges) == 360 and info.tl_ids
    assert elapsed < 1.0, elapsed


# -- never a traceback ------------------------------------------------------------------------------


def test_unexpected_exception_becomes_one_line(good_net, monkeypatch, capsys):
    def boom(path):
        raise RuntimeError("something\nunexpected")

    monkeypatch.setattr(V, "validate_net", boom)
    rc, out, err = _run(capsys, [good_net])
    _assert_one_line(rc, out, err, good_net, "internal error while validating: RuntimeError: something unexpected")


def test_no_files(capsys):
    assert check.main_validate([]) == 2
    assert capsys.readouterr().err.strip() == "validate: no files given"


# -- yaml ---------------------------------------------------------------------------------------------


def test_yaml_is_checked_as_a_catalogue(tmp_path, capsys):
    rc, out, err = _run(capsys, [BAD / "bad.yaml"])
    _assert_one_line(rc, out, err, BAD / "bad.yaml", "line 4: expected ',' or ']'")
    rc, out, err = _run(capsys, [BAD / "list.yaml"])
    _assert_one_line(rc, out, err, BAD / "list.yaml", "must hold one top-level key 'scenarios'")
    unsafe = tmp_path / "unsafe.yaml"
    unsafe.write_text('scenarios: !!python/object/apply:os.system ["echo pwned"]\n')
    rc, out, err = _run(capsys, [unsafe])
    _assert_one_line(rc, out, err, unsafe, "line 1")
    good = tmp_path / "good.yml"
    good.write_text("scenarios: {}\n")
    assert _run(capsys, [good])[0] == 0


# -- probe ------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_probe_reports_sumo_error(empty_routes):
    reason = sumo_probe.probe_load_in_subprocess(BAD / "connection_unknown_edge.net.xml", [empty_routes], timeout=60)
    assert reason == "Error: Unknown from-edge 'AX' in connection."


@pytest.mark.slow
def test_probe_reports_crash_and_timeout(good_net, monkeypatch):
    monkeypatch.setattr(sumo_probe, "_PROBE_CODE", "import os, signal; os.kill(os.getpid(), signal.SIGSEGV)")
    assert sumo_probe.probe_load_in_subprocess(good_net) == "SUMO crashed (signal 11, SIGSEGV)"
    monkeypatch.setattr(sumo_probe, "_PROBE_CODE", "import time; time.sleep(30)")
    assert sumo_probe.probe_load_in_subprocess(good_net, timeout=0.5) == "SUMO did not load the files within 0.5 s"


# -- the command line -----------------------------------------------------------------------------

needs_cli = pytest.mark.skipif(not (ROOT / "dgmrl_sumo" / "__main__.py").exists(), reason="no CLI yet")


@pytest.mark.slow
@needs_cli
@pytest.mark.parametrize("name", ["truncated.net.xml", "billion_laughs.net.xml", "binary.net.xml"])
def test_cli_bad_file(name):
    path = BAD / name
    proc = subprocess.run([sys.executable, "-m", "dgmrl_sumo", "validate", str(path)], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith(f"{display(path)}: ") or lines[0].startswith(f"{path}: ")


@pytest.mark.slow
@needs_cli
def test_cli_good_files(good_net, good_routes):
    proc = subprocess.run([sys.executable, "-m", "dgmrl_sumo", "validate", str(good_net), str(good_routes)],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert len([ln for ln in proc.stdout.splitlines() if ln.startswith("OK ")]) == 2


# -- shipped files and SUMO's own sample networks -----------------------------------------------------

SHIPPED_NETS = sorted((ROOT / "networks").glob("*.net.xml"))


def _shipped_pairs():
    pairs = []
    for route in sorted((ROOT / "routes").glob("*.rou.xml")):
        named = [n for n in SHIPPED_NETS if route.name.startswith(n.name[: -len(".net.xml")] + "_")]
        for net in named or SHIPPED_NETS:  # e.g. ego.rou.xml goes with every network
            pairs.append(pytest.param(net, route, id=f"{route.name}@{net.name}"))
    return pairs or [pytest.param(None, None, marks=pytest.mark.skip(reason="no shipped route files yet"))]


@pytest.mark.slow
@pytest.mark.parametrize("net", SHIPPED_NETS or [pytest.param(None, marks=pytest.mark.skip(reason="no shipped networks yet"))],
                         ids=lambda p: getattr(p, "name", "none"))
def test_shipped_network_validates_and_loads(net, empty_routes):
    info = V.validate_net(net)
    assert info.normal_edges
    assert sumo_probe.probe_load_in_subprocess(net, [empty_routes], timeout=60) is None


@pytest.mark.slow
@pytest.mark.parametrize("net, route", _shipped_pairs())
def test_shipped_routes_validate_and_load(net, route):
    V.validate_routes(route, V.validate_net(net), net)
    assert sumo_probe.probe_load_in_subprocess(net, [route], timeout=60) is None


def _sumo_samples():
    return sorted(Path(sumo.SUMO_HOME).glob("tools/**/*.net.xml"))


def test_sumo_sample_files_validate():
    """SUMO's own sample networks and their route files: the validator must not reject them."""
    nets = _sumo_samples()
    if not nets:
        pytest.skip("no SUMO sample networks installed")
    checked = 0
    for net in nets:
        info = V.validate_net(net)
        siblings = [n for n in net.parent.glob("*.net.xml")]
        if len(siblings) == 1:
            for route in net.parent.glob("*.rou.xml"):
                V.validate_routes(route, info, net)
                checked += 1
    assert checked > 5


def test_validate_files_takes_a_netinfo(good_net, good_routes):
    net = V.validate_net(good_net)
    assert check.validate_files([good_routes], net=net) == []
    errors = check.validate_files([BAD / "disconnected.rou.xml", good_routes], net=net)
    assert len(errors) == 1 and errors[0].startswith(display(BAD / "disconnected.rou.xml") + ": line 5: ")
