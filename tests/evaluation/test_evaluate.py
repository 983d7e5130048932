"""Evaluating a run or a prior: a broken checkpoint refused before any worker starts, the evaluation
store (a smaller evaluation served by a larger one and never replacing it, a prior evaluated once
per contents, none reused across scenario definitions) and exports (an exported run serves its
copy of the evaluation, a committed prior its own; re-exporting replaces the earlier export whole)."""
import shutil

import pytest
import torch
from helpers.cli import one_line, run_cli
from helpers.runs import BROKEN, broken_run, fake_checkpoint_run, fake_episodes

import dgmrl_sumo.evaluation.evaluate as evaluate
from dgmrl_sumo.agents.run_files import checkpoint_of_run
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.evaluation.evaluate import EvalKey, read_stored, write_stored


@pytest.mark.slow
@pytest.mark.parametrize("kind", sorted(BROKEN))
def test_evaluate_with_two_workers_refuses_a_broken_checkpoint_at_once(tmp_path, kind):
    run = broken_run(tmp_path / "runs", kind)
    proc = run_cli("evaluate", "--run", run, "--workers", 2, "--episodes", 4, "--quiet",
                   env={"DGMRL_CACHE": str(tmp_path / "cache")})
    assert proc.returncode == 2
    line = one_line(proc)
    assert "last.pt: cannot be read as a checkpoint" in line
    assert "weights_only" not in line and len(line) < 300  # not torch's page of advice


def test_a_smaller_evaluation_never_replaces_a_larger_one_and_runs_are_not_written(tmp_path, monkeypatch):
    run = fake_checkpoint_run(tmp_path / "runs", 0)
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    asked = []

    def fake_iter_episodes(scenario, spec, seeds, workers, env_kwargs):
        asked.append(list(seeds))
        return iter(fake_episodes(seeds))

    monkeypatch.setattr(evaluate, "iter_episodes", fake_iter_episodes)
    store = tmp_path / "store"

    def ev(episodes, **kw):
        return [r.seed for r in evaluate.evaluate_run(run, episodes=episodes, progress=False, store_dir=store,
                                                       **kw)[0]]

    assert ev(6) == list(range(6)) and asked == [list(range(6))]
    assert ev(3) == [0, 1, 2] and len(asked) == 1  # served by the larger evaluation
    assert ev(8) == list(range(8)) and asked[-1] == [6, 7]  # only the missing seeds run
    assert ev(2, seed=7) == [7, 8] and asked[-1] == [8]
    assert ev(3, reuse=False) == [0, 1, 2] and asked[-1] == [0, 1, 2]  # --fresh
    key = evaluate.run_eval_key(run)[0]
    assert sorted(evaluate.read_stored(*key.store_files(store), key)) == list(range(9))  # nothing lost
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == before  # the run folder untouched


def test_a_prior_is_evaluated_once_per_contents(tmp_path, monkeypatch):
    asked = []

    def fake_iter_episodes(scenario, spec, seeds, workers, env_kwargs):
        asked.append((spec, list(seeds)))
        return iter(fake_episodes(seeds))

    monkeypatch.setattr(evaluate, "iter_episodes", fake_iter_episodes)
    store = tmp_path / "store"
    (tmp_path / "a").mkdir()
    prior = tmp_path / "a" / "prior.pt"
    prior.write_bytes(b"prior weights")
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "prior.pt").symlink_to(prior)  # a committed run's link to its scenario's prior
    first = evaluate.evaluate_prior(prior, "left_turn", episodes=4, progress=False, store_dir=store)
    assert [r.seed for r in first] == [0, 1, 2, 3] and asked == [({"prior": str(prior)}, [0, 1, 2, 3])]
    again = evaluate.evaluate_prior(tmp_path / "b" / "prior.pt", "left_turn", episodes=4, progress=False,
                                    store_dir=store)
    assert [r.success for r in again] == [r.success for r in first] and len(asked) == 1  # same bytes
    prior.write_bytes(b"refitted prior")
    evaluate.evaluate_prior(prior, "left_turn", episodes=4, progress=False, store_dir=store)
    assert len(asked) == 2  # new contents, new evaluation
    with pytest.raises(UserInputError, match="no such prior"):
        evaluate.evaluate_prior(tmp_path / "missing.pt", "left_turn", progress=False, store_dir=store)


def test_an_exported_evaluation_serves_its_copy(tmp_path, monkeypatch):
    run = fake_checkpoint_run(tmp_path / "runs", 0)
    store = tmp_path / "store"
    key = evaluate.run_eval_key(run)[0]
    evaluate.write_stored(*key.store_files(store), key, {r.seed: r for r in fake_episodes(range(5))})
    copy = tmp_path / "exported"
    shutil.copytree(run, copy)
    (copy / "checkpoints" / "best.pt").write_bytes(b"slim weights")  # what export_run writes
    assert evaluate.export_evaluation(run, key, copy, store_dir=store) == 5
    monkeypatch.setattr(evaluate, "iter_episodes", lambda *a, **kw: pytest.fail("should be served from eval.csv"))
    results, _ = evaluate.evaluate_run(copy, episodes=5, progress=False, store_dir=tmp_path / "empty_store")
    assert [r.success for r in results] == [True, False, True, False, True]


def _torch_checkpoint_run(root, seed):
    run = fake_checkpoint_run(root, seed)
    agent = {"nets": {"actor.0.weight": torch.zeros(1), "critic.0.weight": torch.zeros(1)}}
    torch.save({"format": 1, "config": {"family": "ppo"}, "step": seed, "agent": agent}, run / "checkpoints" / "best.pt")
    return run


def test_export_replaces_an_earlier_export_whole(tmp_path, monkeypatch):
    """Re-exporting into a folder leaves no file of the run exported there before (its last.pt), and
    a folder that is not a run is refused, not emptied."""
    monkeypatch.setenv("DGMRL_CACHE", str(tmp_path / "cache"))
    old, new = _torch_checkpoint_run(tmp_path / "a", 1), _torch_checkpoint_run(tmp_path / "b", 2)
    shutil.copyfile(old / "checkpoints" / "best.pt", old / "checkpoints" / "last.pt")
    out = tmp_path / "checkpoints" / "left_turn" / "dgmrl" / "seed0"
    evaluate.export_evaluated_run(old, out)
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["best.pt"]
    (out / "checkpoints" / "last.pt").write_bytes(b"an older run's checkpoint")
    evaluate.export_evaluated_run(new, out)
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["best.pt"]
    assert checkpoint_of_run(out).is_file() and not list(out.parent.glob(".*"))
    user_folder = tmp_path / "notes"
    user_folder.mkdir()
    (user_folder / "todo.txt").write_text("keep me")
    with pytest.raises(UserInputError, match="not a run folder"):
        evaluate.export_evaluated_run(new, user_folder)
    assert (user_folder / "todo.txt").read_text() == "keep me"


def test_an_export_keeps_its_priors_episodes_beside_the_shared_prior(tmp_path, monkeypatch):
    """A fresh clone's bench reads a committed prior's test episodes from prior_eval.csv beside the
    file its runs link to, and a refitted prior (other contents) is driven again, not served."""
    monkeypatch.setenv("DGMRL_CACHE", str(tmp_path / "cache"))
    run = _torch_checkpoint_run(tmp_path / "runs", 0)
    (run / "prior.pt").write_bytes(b"prior weights")
    key = evaluate.prior_eval_key(run / "prior.pt", "left_turn")
    write_stored(*key.store_files(), key, {r.seed: r for r in fake_episodes(range(6))})
    shared = tmp_path / "checkpoints" / "left_turn" / "prior.pt"
    shared.parent.mkdir(parents=True)
    shared.write_bytes(b"prior weights")
    evaluate.export_evaluated_run(run, shared.parent / "dgmrl" / "seed0")
    assert (shared.parent / "dgmrl" / "seed0" / "prior.pt").is_symlink()
    assert evaluate.prior_memo_files(shared) == (shared.with_name("prior_eval.csv"), shared.with_name("prior_eval.json"))
    assert shared.with_name("prior_eval.csv").is_file()
    monkeypatch.setenv("DGMRL_CACHE", str(tmp_path / "fresh_clone_cache"))
    monkeypatch.setattr(evaluate, "iter_episodes", lambda *a, **kw: pytest.fail("should be served from prior_eval.csv"))
    served = evaluate.evaluate_prior(shared.parent / "dgmrl" / "seed0" / "prior.pt", "left_turn", episodes=6,
                                     progress=False)
    assert [r.success for r in served] == [True, False, True, False, True, False]
    asked = []
    monkeypatch.setattr(evaluate, "iter_episodes",
                        lambda scenario, spec, seeds, workers, env_kwargs: asked.append(list(seeds))
                        or iter(fake_episodes(seeds, success=lambda s: True)))
    shared.write_bytes(b"refitted prior")
    assert all(r.success for r in evaluate.evaluate_prior(shared, "left_turn", episodes=6, progress=False))
    assert asked == [list(range(6))]


def test_evaluations_of_another_scenario_definition_are_not_reused(tmp_path):
    key = EvalKey("abc", "left_turn", "scenario-v1")
    write_stored(tmp_path / "e.csv", tmp_path / "e.json", key, {r.seed: r for r in fake_episodes(range(3))})
    assert len(read_stored(tmp_path / "e.csv", tmp_path / "e.json", key)) == 3
    changed = EvalKey("abc", "left_turn", "scenario-v2")  # e.g. new test seeds in the catalogue
    assert read_stored(tmp_path / "e.csv", tmp_path / "e.json", changed) == {}
