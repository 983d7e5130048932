"""`bench --shift` (issue 31): the shift file's bad entries are one line and exit 2 before any
episode, each cell is paired with the same policy in distribution, the evaluation store makes a
rerun free and an edited shift drives again, a shift that does not fit refuses only its cells."""
import csv
import importlib.util
import math

import pytest
import yaml

import dgmrl_sumo.evaluation.evaluate as evaluate
from dgmrl_sumo.cli import main
from dgmrl_sumo.core.paths import PROJECT_ROOT
from dgmrl_sumo.evaluation.stats import mcnemar_exact_p
from dgmrl_sumo.report.shift import run_shift_bench
from dgmrl_sumo.rollout.episodes import EpisodeResult
from dgmrl_sumo.scenarios.catalogue import Scenario, get_scenario
from dgmrl_sumo.scenarios.shifts import check_shifted, load_shifts

ROOT = PROJECT_ROOT
LEFT_TURN_3LANE = str(ROOT / "networks" / "left_turn_3lane.net.xml")


@pytest.fixture(autouse=True)
def own_store(tmp_path, monkeypatch):
    monkeypatch.setenv("DGMRL_CACHE", str(tmp_path / "cache"))


def _shift_file(tmp_path, shifts, methods=("constant_speed",), **extra):
    path = tmp_path / "shifts.yaml"
    path.write_text(yaml.safe_dump({"methods": list(methods), "shifts": shifts, **extra}))
    return path


def _rows(out):
    with open(out / "shift.csv", newline="") as fh:
        return {(r["shift"], r["method"], r["scenario"]): r for r in csv.DictReader(fh)}


@pytest.fixture
def episodes_run(monkeypatch):
    """Counts the episodes the evaluation store does not hold, and drives them for real."""
    real, count = evaluate.iter_episodes, []

    def counting(scenario, driver, seeds, **kwargs):
        count.extend(seeds)
        return real(scenario, driver, seeds, **kwargs)

    monkeypatch.setattr(evaluate, "iter_episodes", counting)
    return count


@pytest.fixture
def fake_episodes(monkeypatch):
    """No SUMO: an episode succeeds on even seeds at the scenario's own density, on seeds divisible by
    three under any other traffic; the seeds driven are counted."""
    count = []

    def fake(scenario, driver, seeds, **kwargs):
        sc = scenario if isinstance(scenario, Scenario) else get_scenario(scenario)
        own = sc.density == get_scenario(sc.name).density
        count.extend(seeds)
        for s in seeds:
            ok = s % 2 == 0 if own else s % 3 == 0
            yield EpisodeResult(s, 1000 + s, ok, not ok, False, 1.0 if ok else -1.0, 10, 1.0 if ok else math.nan)

    monkeypatch.setattr(evaluate, "iter_episodes", fake)
    return count


def test_the_shipped_shifts_load_and_fit_every_scenario_they_name():
    catalogue = load_shifts()
    assert len(catalogue.shifts) >= 4 and {"expert", "constant_speed", "prior", "dgmrl"} <= set(catalogue.methods)
    for shift in catalogue.shifts.values():
        for name in shift.changes:
            shifted = shift.applied(get_scenario(name))
            assert check_shifted(shifted) is None, f"{shift.name}/{name}"
            digest = evaluate.scenario_digest(shifted, shift=shift.name)
            assert digest != evaluate.scenario_digest(name)
            assert digest != evaluate.scenario_digest(shifted, shift="renamed")  # a store entry names its shift


def _script(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "experiments" / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_committed_route_variants_are_the_rule_applied_to_their_originals():
    script = _script("shift_routes")
    for name in script.variants():
        assert (ROOT / "routes" / name).read_text() == script.variant_text(name), f"rerun shift_routes.py: {name}"
    aggressive = (ROOT / "routes" / "left_turn_medium_aggressive.rou.xml").read_text()
    assert 'id="calm" probability="0.35" accel="2.0" decel="4.5" sigma="0.5" minGap="1.5" tau="0.84"' in aggressive
    assert 'impatience="1"' in aggressive  # 0.6 + 0.4, at most 1
    very_high = (ROOT / "routes" / "roundabout_very_high.rou.xml").read_text()
    assert very_high.count('probability="0.056"') == 12


BAD_ENTRIES = {
    "unknown top-level key": ({"top": 1}, "unknown key 'top'"),
    "unknown shift key": ({"shifts": {"x": {"description": "", "seeds": [1], "scenarios": {"left_turn": {"density": "high"}}}}},
                          "shifts.x: unknown key 'seeds'"),
    "unknown change key": ({"shifts": {"x": {"scenarios": {"left_turn": {"lanes": 3}}}}}, "unknown key 'lanes'"),
    "missing file": ({"shifts": {"x": {"scenarios": {"left_turn": {"routes": "routes/nope.rou.xml"}}}}},
                     "nope.rou.xml: no such file"),
    "missing net": ({"shifts": {"x": {"scenarios": {"left_turn": {"net": "networks/nope.net.xml"}}}}},
                    "nope.net.xml: no such file"),
    "a density the scenario lacks": ({"shifts": {"x": {"scenarios": {"left_turn": {"density": "rush_hour"}}}}},
                                     "left_turn has no density 'rush_hour'"),
    "density and routes": ({"shifts": {"x": {"scenarios": {"left_turn": {
        "density": "high", "routes": "routes/left_turn_low.rou.xml"}}}}}, "give density or routes, not both"),
    "unknown scenario": ({"shifts": {"x": {"scenarios": {"left_turnn": {"density": "high"}}}}},
                         "unknown scenario 'left_turnn'"),
    "bad lane": ({"shifts": {"x": {"scenarios": {"left_turn": {"net": LEFT_TURN_3LANE, "depart_lane": -1}}}}},
                 "depart_lane: must be an integer >= 0"),
    "unknown method": ({"methods": ["dgmrll"]}, "methods: unknown 'dgmrll'"),
    "unknown --shift": ({"shifts": {"y": {"scenarios": {"left_turn": {"density": "high"}}}}},
                        "--shift: unknown value 'x' (choose from y, all)"),
}


@pytest.mark.parametrize("case", sorted(BAD_ENTRIES))
def test_a_bad_shift_entry_is_one_line_and_exit_2_before_any_episode(case, tmp_path, fake_episodes, capsys):
    change, reason = BAD_ENTRIES[case]
    raw = {"methods": ["constant_speed"], "shifts": {"x": {"scenarios": {"left_turn": {"density": "high"}}}}, **change}
    path = tmp_path / "shifts.yaml"
    path.write_text(yaml.safe_dump(raw))
    code = main(["bench", "--shift", "x", "--shifts", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and reason in err, err
    assert fake_episodes == [] and not (tmp_path / "out" / "shift.csv").exists()


def test_cells_are_paired_with_the_same_policy_in_distribution_and_a_changed_shift_drives_again(tmp_path, fake_episodes):
    shifts = _shift_file(tmp_path, {"denser": {"description": "up", "scenarios": {"left_turn": {"density": "high"}}}})
    out = tmp_path / "out"
    run_shift_bench(["denser"], episodes=6, workers=1, roots=[tmp_path / "no_runs"], out_dir=out, progress=False,
                    shifts_file=shifts)
    assert len(fake_episodes) == 12  # 6 in distribution, 6 under the shift
    rows = _rows(out)
    cell = rows[("denser", "constant_speed", "left_turn")]
    # in distribution seeds 0, 2, 4 succeed; under the shift 0 and 3: one win (3), two losses (2, 4)
    assert (cell["status"], cell["wins"], cell["losses"]) == ("ok", "1", "2")
    assert float(cell["success_rate"]) == pytest.approx(2 / 6, abs=1e-4)
    assert float(cell["in_distribution"]) == pytest.approx(3 / 6, abs=1e-4)
    assert float(cell["delta"]) == pytest.approx(-1 / 6, abs=1e-4)
    assert float(cell["p_value"]) == pytest.approx(mcnemar_exact_p(1, 2))
    assert rows[("in_distribution", "constant_speed", "left_turn")]["success_rate"] == "0.5"
    assert rows[("denser", "constant_speed", "roundabout_easy")]["status"] == "n/a"
    md = (out / "shift.md").read_text()
    assert "## denser: up" in md and "| constant_speed | 0.333 (-0.167; 1 / 2, p = 1) | n/a |" in md
    assert (out / "shift.png").stat().st_size > 0

    fake_episodes.clear()
    run_shift_bench(["all"], episodes=6, workers=1, roots=[tmp_path / "no_runs"], out_dir=out, progress=False,
                    shifts_file=shifts)
    assert fake_episodes == []  # all stored
    _shift_file(tmp_path, {"denser": {"description": "up", "scenarios": {"left_turn": {"density": "low"}}}})
    run_shift_bench(["denser"], episodes=6, workers=1, roots=[tmp_path / "no_runs"], out_dir=out, progress=False,
                    shifts_file=shifts)
    assert fake_episodes == list(range(6))  # only the edited shift's cell, in distribution is stored


def test_a_shift_that_does_not_fit_refuses_only_its_cells(tmp_path, fake_episodes, capsys):
    run = tmp_path / "runs" / "left_turn" / "dgmrl" / "seed0"
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints" / "best.pt").write_bytes(b"never loaded")
    (run / "config.yaml").write_text(yaml.safe_dump({"scenario": "left_turn", "method": "dgmrl",
                                                     "env": {"density": "medium"}}))
    shifts = _shift_file(tmp_path, {"odd": {"description": "", "scenarios": {
        "left_turn": {"density": "high"},
        "roundabout_easy": {"net": str(ROOT / "networks" / "left_turn.net.xml")}}}},
        methods=("constant_speed", "dgmrl"))
    out = tmp_path / "out"
    run_shift_bench(["odd"], episodes=2, workers=1, roots=[tmp_path / "runs"], out_dir=out, progress=False,
                    shifts_file=shifts)
    rows = _rows(out)
    assert rows[("odd", "constant_speed", "left_turn")]["status"] == "ok"
    no_route = rows[("odd", "constant_speed", "roundabout_easy")]
    assert no_route["status"] == "refused" and "'south_in' is not in the network" in no_route["reason"]
    fixed = rows[("odd", "dgmrl", "left_turn")]
    assert fixed["status"] == "refused" and "env.density 'medium' fixed" in fixed["reason"]
    assert rows[("odd", "dgmrl", "roundabout_easy")]["status"] == "not trained"
    assert sorted(fake_episodes) == [0, 0, 1, 1]  # constant_speed on left_turn only
    md = (out / "shift.md").read_text()
    refused = md.split("## Refused cells")[1].strip().splitlines()
    assert len(refused) == 2 and all(line.startswith("- odd / ") for line in refused)
    assert capsys.readouterr().err.count("bench --shift: refused") == 2


@pytest.mark.slow
def test_a_tiny_shift_bench_on_sumo_is_paired_and_free_the_second_time(tmp_path, episodes_run):
    shifts = _shift_file(tmp_path, {"more_lanes": {"description": "three lanes", "scenarios": {
        "left_turn": {"net": LEFT_TURN_3LANE, "depart_lane": 2}}}})
    out = tmp_path / "out"
    (tmp_path / "no_runs").mkdir()
    args = ["bench", "--shift", "more_lanes", "--shifts", str(shifts), "--episodes", "2", "--workers", "1",
            "--runs", str(tmp_path / "no_runs"), "--out", str(out), "--quiet"]
    assert main(args) == 0
    assert sorted(episodes_run) == [0, 0, 1, 1]
    cell = _rows(out)[("more_lanes", "constant_speed", "left_turn")]
    assert cell["status"] == "ok" and cell["episodes"] == "2"
    shifted = evaluate.evaluate_policy("constant_speed", load_shifts(shifts).shifts["more_lanes"].applied(
        get_scenario("left_turn")), 2, workers=1, progress=False, shift="more_lanes")
    unshifted = evaluate.evaluate_policy("constant_speed", "left_turn", 2, workers=1, progress=False)
    wins = sum(a.success and not b.success for a, b in zip(shifted, unshifted))
    losses = sum(b.success and not a.success for a, b in zip(shifted, unshifted))
    assert (int(cell["wins"]), int(cell["losses"])) == (wins, losses)
    assert len(episodes_run) == 4  # the two calls above came from the store
    assert main(args) == 0
    assert len(episodes_run) == 4
