"""The scenario catalogue, config schema, `make nets` output and CLI error handling."""
import os
import shutil

import pytest
import yaml
from helpers.cli import run_cli
from helpers.sumo_probe import probe_load_in_subprocess

from dgmrl_sumo.core.config import load_config, merge, parse_set
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import CATALOGUE_PATH, NETWORKS_DIR, PROJECT_ROOT
from dgmrl_sumo.scenarios.catalogue import format_table, load_catalogue
from dgmrl_sumo.scenarios.netconvert import build_networks, netconvert
from dgmrl_sumo.scenarios.validation import validate_net

SCENARIOS = ["left_turn", "roundabout_easy", "roundabout_medium", "roundabout_hard"]


def test_catalogue_loads_with_its_files():
    catalogue = load_catalogue(check_files=True)
    assert list(catalogue) == SCENARIOS
    for sc in catalogue.values():
        assert sc.net.is_file() and sc.goal_edge in sc.ego.route
        ranges = [sc.seeds[s] for s in ("train", "val", "test")]
        for i, (lo_a, hi_a) in enumerate(ranges):  # held-out validation and test traffic
            assert all(hi_a <= lo_b or hi_b <= lo_a for lo_b, hi_b in ranges[i + 1:])
    assert catalogue["left_turn"].max_steps == 400 and catalogue["roundabout_hard"].max_steps == 600
    easy, med, hard = (catalogue[f"roundabout_{d}"] for d in ("easy", "medium", "hard"))
    assert len(easy.ego.route) < len(med.ego.route) < len(hard.ego.route)  # first, second, third exit
    assert (easy.density, med.density, hard.density) == ("low", "medium", "high")


@pytest.mark.slow
def test_scenarios_command_lists_the_four():
    proc = run_cli("scenarios")
    assert proc.returncode == 0, proc.stderr
    for name in SCENARIOS:
        assert name in proc.stdout
    assert format_table(load_catalogue(check_files=False)).count("\n") == len(SCENARIOS) + 1


def _write_catalogue(tmp_path, mutate):
    raw = yaml.safe_load(CATALOGUE_PATH.read_text())
    mutate(raw["scenarios"]["left_turn"])
    exp = tmp_path / "experiments"
    exp.mkdir()
    for sub in ("networks", "routes"):
        (tmp_path / sub).symlink_to(PROJECT_ROOT / sub)
    path = exp / "scenarios.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


@pytest.mark.parametrize("mutate, reason", [
    (lambda e: e.update(colour="red"), "unknown key 'colour'"),
    (lambda e: e.pop("net"), "missing key 'net'"),
    (lambda e: e.update(max_steps="many"), "max_steps: must be an integer"),
    (lambda e: e["ego"].update(route=["west_in", "no_such_edge", "north_out"]), "no_such_edge"),
    (lambda e: e["ego"].update(route=["west_in", "east_in", "north_out"]), "not connected"),
    (lambda e: e["goal"].update(edge="east_out"), "not on the ego's route"),
    (lambda e: e["seeds"].update(test=[10, 30]), "train .* and test .* overlap"),
    (lambda e: e["seeds"].update(val=[1100, 1300]), "val .* and test .* overlap"),
    (lambda e: e["seeds"].update(val=[900, 1001]), "train .* and val .* overlap"),
    (lambda e: e["seeds"].update(holdout=[5000, 5100]), "seeds: must be"),
    (lambda e: e.update(net="networks/missing.net.xml"), "no such file"),
])
@pytest.mark.slow
def test_bad_catalogue_entries_are_named(tmp_path, mutate, reason):
    path = _write_catalogue(tmp_path, mutate)
    with pytest.raises(UserInputError, match=reason):
        load_catalogue(path, check_files=True)
    proc = run_cli("validate", str(path))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "scenarios.yaml" in lines[0] and "Traceback" not in proc.stderr


def test_config_schema_rejects_unknown_keys_and_types():
    config = load_config("dgmrl")
    assert config["encoder"]["graph_encoder"] == "stc_dgnn" and config["sac"]["lr"] == 5e-5
    assert config["total_steps"] == 200_000 and config["method"] == "dgmrl"
    assert load_config("eprl")["encoder"]["modalities"] == "image"
    with pytest.raises(UserInputError, match="unknown key 'sac.lrr'"):
        load_config("dgmrl", parse_set(["sac.lrr=1"]))
    with pytest.raises(UserInputError, match="sac.batch_size must be int"):
        load_config("dgmrl", parse_set(["sac.batch_size=big"]))
    with pytest.raises(UserInputError, match="--algo: unknown value 'nope'"):
        load_config("nope")
    assert merge({"a": 1.0}, {"a": 2}, "x") == {"a": 2.0}
    assert parse_set(["a.b=3", "c=[1, 2]"]) == {"a": {"b": 3}, "c": [1, 2]}


def test_torch_threads_auto_resolves_to_a_count(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(16)))
    assert load_config("dgmrl")["torch_threads"] == 4  # auto: usable CPUs, at most 4
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    assert load_config("dgmrl")["torch_threads"] == 2
    assert load_config("dgmrl", parse_set(["torch_threads=1"]))["torch_threads"] == 1
    for bad in ("torch_threads=0", "torch_threads=many", "torch_threads=true"):
        with pytest.raises(UserInputError, match="--set: torch_threads: must be a positive int or 'auto'"):
            load_config("dgmrl", parse_set([bad]))
    with pytest.raises(UserInputError, match="device must be str"):  # other "auto" keys keep their type check
        load_config("dgmrl", parse_set(["device=3"]))


@pytest.mark.parametrize("args, needle", [
    (["train", "--algo", "nope"], "--algo: unknown value"),
    (["train", "--set", "sac.nope=1"], "unknown key"),
    (["train", "--scenario", "mars"], "scenario: unknown value"),
    (["bench-env", "--steps", "0"], "--steps"),
    (["frobnicate"], "invalid choice"),
    (["evaluate", "--run", "/nonexistent/run"], "/nonexistent/run"),
])
@pytest.mark.slow
def test_bad_options_give_one_line_and_exit_2(args, needle):
    proc = run_cli(*args)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.slow
def test_make_nets_output_loads(tmp_path):
    for name in ("left_turn", "roundabout"):
        for suffix in (".nod.xml", ".edg.xml", ".netccfg"):
            shutil.copy(NETWORKS_DIR / f"{name}{suffix}", tmp_path)
    written = build_networks(tmp_path)
    assert sorted(p.name for p in written) == ["left_turn.net.xml", "roundabout.net.xml"]
    for net in written:
        shipped = validate_net(NETWORKS_DIR / net.name)
        rebuilt = validate_net(net)
        assert set(rebuilt.edges) == set(shipped.edges)
        routes = PROJECT_ROOT / "routes" / f"{net.name.split('.')[0]}_medium.rou.xml"
        assert probe_load_in_subprocess(net, [routes]) is None


@pytest.mark.slow
def test_failed_netconvert_leaves_the_old_net(tmp_path):
    for suffix in (".nod.xml", ".edg.xml", ".netccfg"):
        shutil.copy(NETWORKS_DIR / f"left_turn{suffix}", tmp_path)
    out = tmp_path / "left_turn.net.xml"
    out.write_text("old")
    (tmp_path / "left_turn.edg.xml").write_text("<edges><edge id='x' from='NOPE' to='C'/></edges>")
    with pytest.raises(UserInputError, match="left_turn.netccfg"):
        netconvert(tmp_path / "left_turn.netccfg", out)
    assert out.read_text() == "old" and not list(tmp_path.glob(".*.tmp"))
