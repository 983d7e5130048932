"""The prior pipeline: demos -> prior -> DAgger rounds, chosen on training traffic, cached, shared."""
import numpy as np
import pytest
from helpers.training import TINY

from dgmrl_sumo.buffers.demos import load_demos, save_demos
from dgmrl_sumo.core.config import load_config, parse_set
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.training import prior_pipeline as pipeline


def tiny_config(algo="dgmrl", **extra):
    return load_config(algo, {**parse_set(TINY + [f"{k}={v}" for k, v in extra.items()]), "scenario": "roundabout_easy"})


@pytest.fixture()
def data_dirs(tmp_path, monkeypatch):
    monkeypatch.setattr(pipeline, "DATA_DIR", tmp_path / "data")
    monkeypatch.setattr(pipeline, "COMMITTED_DIR", tmp_path / "checkpoints")
    return tmp_path


@pytest.mark.slow
def test_dagger_rounds_grow_the_data_and_choose_on_training_traffic(data_dirs, monkeypatch):
    config = tiny_config()
    prior, path, metrics = pipeline.ensure_prior(config, progress=False)
    assert path.parent == data_dirs / "data" / "roundabout_easy"
    demos = load_demos(pipeline.demos_path("roundabout_easy"), episodes=2)
    pushed = load_demos(next((data_dirs / "data" / "roundabout_easy").glob("demos_pushed_*.npz")), episodes=1)
    rounds = metrics["rounds"]
    assert [r["round"] for r in rounds] == [0, 1]
    # round 0: the demonstrations and the pushed expert's own (labelled) steps
    assert rounds[0]["samples"] == len(demos["actions"]) + pushed["labelled"].sum()
    assert not pushed["labelled"].all()
    assert rounds[1]["samples"] > rounds[0]["samples"]  # round 1: plus the states the prior drove into
    best = max(r["train_traffic_success"] for r in rounds)
    assert metrics["train_traffic_success"] == best
    assert rounds[metrics["chosen_round"]]["train_traffic_success"] == best
    # a second call (and every other KL method, whatever its policy encoder) uses the cached prior
    monkeypatch.setattr(pipeline, "train_prior", lambda *a, **k: pytest.fail("the prior was fitted again"))
    for algo in ("dgmrl", "eprl", "dgmrl_gcn"):
        _, again, _ = pipeline.ensure_prior(tiny_config(algo), progress=False)
        assert again == path
    # a committed prior of the same settings is used as it is; one of other settings is not
    committed = pipeline.export_prior(path, "roundabout_easy")
    assert committed == data_dirs / "checkpoints" / "roundabout_easy" / "prior.pt"
    path.unlink()  # not the cache: the committed file serves
    assert pipeline.ensure_prior(config, progress=False)[1] == committed
    method_prior = data_dirs / "checkpoints" / "roundabout_easy" / config["method"] / "prior.pt"
    method_prior.parent.mkdir()
    committed.rename(method_prior)  # the copy a method's exports share serves that method too
    assert pipeline.ensure_prior(config, progress=False)[1] == method_prior
    assert pipeline.ensure_prior(tiny_config("eprl"), progress=False)[1] == method_prior  # and one of its settings
    other = tiny_config(**{"prior.label_noise": 0.05})
    with pytest.raises(pytest.fail.Exception):
        pipeline.ensure_prior(other, progress=False)


def test_demo_digest_ignores_the_zip_container(data_dirs, tmp_path):
    episode = {"actions": [np.zeros(2, np.float32)] * 3, "bev": [np.zeros((3, 4, 4), np.uint8)] * 3}
    save_demos(tmp_path / "a.npz", [episode], {"seed": 0})
    save_demos(tmp_path / "b.npz", [episode], {"seed": 0})
    save_demos(tmp_path / "c.npz", [episode], {"seed": 1})
    assert pipeline.demos_digest(tmp_path / "a.npz") == pipeline.demos_digest(tmp_path / "b.npz")
    assert pipeline.demos_digest(tmp_path / "a.npz") != pipeline.demos_digest(tmp_path / "c.npz")


def test_stop_pushed_demos_change_the_priors_key_only_when_asked_for(tmp_path):
    """prior.stopped_episodes: 0 keeps the key of priors fitted before the setting existed (the
    committed ones); any other count is another prior."""
    episode = {"actions": [np.zeros(2, np.float32)] * 3, "bev": [np.zeros((3, 4, 4), np.uint8)] * 3}
    save_demos(tmp_path / "a.npz", [episode], {"seed": 0})
    config = tiny_config()
    without = {**config, "prior": {k: v for k, v in config["prior"].items() if k != "stopped_episodes"}}
    assert config["prior"]["stopped_episodes"] == 0
    assert pipeline.prior_key(config, tmp_path / "a.npz") == pipeline.prior_key(without, tmp_path / "a.npz")
    asked = tiny_config(**{"prior.stopped_episodes": 40})
    assert pipeline.prior_key(asked, tmp_path / "a.npz") != pipeline.prior_key(config, tmp_path / "a.npz")


@pytest.mark.parametrize("key,value", [("demo_episodes", 0), ("members", 0), ("dagger_rounds", -1),
                                       ("dagger_episodes", 0), ("epochs", -2),
                                       ("pushed_episodes", -1), ("stopped_episodes", -1)])
def test_bad_prior_settings_fail_before_any_work(data_dirs, key, value):
    with pytest.raises(UserInputError, match=f"prior.{key}: must be"):
        pipeline.ensure_prior(tiny_config(**{f"prior.{key}": value}), progress=False)
    assert not (data_dirs / "data").exists()


def test_bad_ensemble_settings_fail_before_any_work(data_dirs):
    with pytest.raises(UserInputError, match="prior.mean_head: unknown value 'sigmoid'"):
        pipeline.ensure_prior(tiny_config(**{"prior.mean_head": "sigmoid"}), progress=False)
    with pytest.raises(UserInputError, match="encoder.modalities: unknown value 'sound'"):
        pipeline.ensure_prior(tiny_config(**{"prior.encoder.modalities": "sound"}), progress=False)
    assert not (data_dirs / "data").exists()


@pytest.mark.slow
def test_other_observation_settings_record_their_own_demonstrations(data_dirs):
    """A prior of other observation settings learns from demonstrations observed with them, kept
    apart from the default ones (which stay where a fresh clone's committed prior expects them)."""
    config = tiny_config(**{"env.n_nodes": 6, "prior.dagger_rounds": 0})
    prior, _, _ = pipeline.ensure_prior(config, progress=False)
    demos = pipeline.demos_path("roundabout_easy", {"n_nodes": 6, "radius": 40.0})
    assert demos.name == "demos_expert_n_nodes6.npz"
    assert load_demos(demos)["node_features"].shape[2] == 6
    pushed = list((data_dirs / "data" / "roundabout_easy").glob("demos_pushed_*.npz"))
    assert [p.name for p in pushed] == ["demos_pushed_2_n_nodes6.npz"]
    assert load_demos(pushed[0])["adjacency"].shape[2:] == (6, 6)
    assert not pipeline.demos_path("roundabout_easy").exists()
    assert prior.spec["node_features"][0][1] == 6


def test_priors_of_one_scenario_fit_side_by_side_and_one_prior_is_fitted_once(data_dirs, monkeypatch):
    """A fit holds its own prior's lock, not the scenario's: a prior of other settings is found or
    fitted while the first is still fitting, and a second run of the first waits for it and then
    finds it cached instead of fitting it again."""
    import threading

    def record(scenario, episodes, out, **kw):
        save_demos(out, [{"actions": [np.zeros(2, np.float32)] * 3}] * episodes, {"seed": 0, "episodes": episodes})

    class Fitted:
        def __init__(self):
            self.fit_metrics = {"chosen_round": 0, "train_traffic_success": 1.0}

        def save(self, out):
            out.write_bytes(b"prior")

    class Loaded:
        @staticmethod
        def load(path, device="cpu"):
            return Fitted()

    first_started, release, fits = threading.Event(), threading.Event(), []

    def train_prior(config, device, progress):
        fits.append(config["prior"]["label_noise"])
        if config["prior"]["label_noise"] == 0.05:  # the first prior: a long fit
            first_started.set()
            assert release.wait(30)
        return Fitted()

    monkeypatch.setattr(pipeline, "record_demos", record)
    monkeypatch.setattr(pipeline, "train_prior", train_prior)
    monkeypatch.setattr(pipeline, "ExpertPrior", Loaded)
    first, other = (tiny_config(**{"prior.pushed_episodes": 0, "prior.label_noise": noise}) for noise in (0.05, 0.01))
    results = {}
    threads = [threading.Thread(target=lambda: results.setdefault("first", pipeline.ensure_prior(first, progress=False)))]
    threads[0].start()
    assert first_started.wait(30)
    other_path = pipeline.ensure_prior(other, progress=False)[1]  # would wait for the first's fit under one lock
    assert threads[0].is_alive() and fits == [0.05, 0.01]
    threads.append(threading.Thread(target=lambda: results.setdefault("again", pipeline.ensure_prior(first, progress=False))))
    threads[1].start()
    release.set()
    for thread in threads:
        thread.join(30)
    assert results["first"][1] == results["again"][1] != other_path
    assert fits == [0.05, 0.01]  # the second run of the first prior found it cached
