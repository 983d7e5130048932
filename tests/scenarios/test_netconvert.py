"""Reproducible nets and a content digest (issue 28, item 3): `make nets` on unchanged sources gives
the committed bytes wherever it runs; a comment does not change the scenario digest, an edit does;
the one-time migration moves evaluations keyed by the old digest to the new one."""
import importlib.util
import json
import shutil

import pytest

import dgmrl_sumo.evaluation.evaluate as evaluate
from dgmrl_sumo.core.paths import NETWORKS_DIR, PROJECT_ROOT
from dgmrl_sumo.rollout.episodes import EpisodeResult
from dgmrl_sumo.scenarios.catalogue import get_scenario
from dgmrl_sumo.scenarios.netconvert import build_networks

MIGRATION = PROJECT_ROOT / "experiments" / "scripts" / "rekey_scenario_digests.py"


def _sources(folder):
    folder.mkdir()
    for pattern in ("*.netccfg", "*.nod.xml", "*.edg.xml"):
        for path in NETWORKS_DIR.glob(pattern):
            shutil.copy(path, folder / path.name)
    return folder


def test_nets_built_twice_anywhere_are_the_committed_bytes(tmp_path):
    first, second = _sources(tmp_path / "a"), _sources(tmp_path / "elsewhere")
    built = build_networks(first)
    assert built, "no .netccfg in networks/"
    build_networks(second)
    build_networks(first)  # again, over its own output
    for net in built:
        committed = (NETWORKS_DIR / net.name).read_bytes()
        assert net.read_bytes() == committed, f"{net.name}: differs from networks/{net.name}"
        assert (second / net.name).read_bytes() == committed
        assert b"generated on" not in committed and str(tmp_path).encode() not in committed


@pytest.fixture
def own_net(tmp_path, monkeypatch):
    """left_turn with its net copied to a file the test may edit."""
    scenario = get_scenario("left_turn")
    net = tmp_path / scenario.net.name
    shutil.copy(scenario.net, net)
    monkeypatch.setattr(evaluate, "get_scenario", lambda name: scenario.replace(net=net))
    return net


def test_the_scenario_digest_ignores_comments_and_layout_but_not_an_edit(own_net):
    before = evaluate.scenario_digest("left_turn")
    text = own_net.read_text()
    head, body = text.split("?>", 1)
    own_net.write_text(f"{head}?>\n<!-- generated on 2031-01-01 by netconvert, /home/someone/x.netccfg -->\n"
                       f"{body.replace('<edge ', '<!-- an edge -->' + chr(10) + '  <edge ', 1)}")
    assert evaluate.scenario_digest("left_turn") == before
    assert ' speed="' in text
    own_net.write_text(text.replace(' speed="', ' speed="1', 1))
    assert evaluate.scenario_digest("left_turn") != before


def _migration():
    spec = importlib.util.spec_from_file_location("rekey_scenario_digests", MIGRATION)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_migration_rekeys_evaluations_of_the_old_digest_only(tmp_path):
    migration = _migration()
    moves = migration.digest_moves(["left_turn"])
    old = evaluate.scenario_digest("left_turn", evaluate._file_digest)
    new = evaluate.scenario_digest("left_turn")
    assert old != new and old in moves["left_turn"][0] and moves["left_turn"][1] == new
    episodes = {s: EpisodeResult(s, 100 + s, s % 2 == 0, False, False, 1.0, 10, 2.0) for s in range(3)}

    exported, foreign = tmp_path / "run" / "eval.json", tmp_path / "other" / "eval.json"
    for path, sha in ((exported, old), (foreign, "0123456789abcdef")):
        key = evaluate.EvalKey("c0ffee", "left_turn", sha)
        evaluate.write_stored(path.with_suffix(".csv"), path, key, episodes)
    assert [migration.rekey_export(p, moves) for p in (exported, foreign)] == ["move", "other"]
    assert json.loads(exported.read_text())["scenario_sha"] == new
    assert json.loads(foreign.read_text())["scenario_sha"] == "0123456789abcdef"
    assert migration.rekey_export(exported, moves) == "current"

    store = tmp_path / "store"
    old_key = evaluate.EvalKey("c0ffee", "left_turn", old, "val")
    evaluate.write_stored(*old_key.store_files(store), old_key, episodes)
    assert migration.rekey_store_entry(old_key.store_files(store)[1], moves) == "move"
    new_key = evaluate.EvalKey("c0ffee", "left_turn", new, "val")
    assert evaluate.read_stored(*new_key.store_files(store), new_key) == episodes
    assert old_key.store_files(store)[1].is_file()  # kept for processes still running older code
    assert migration.rekey_store_entry(old_key.store_files(store)[1], moves) == "current"
