"""A damaged demonstrations cache (issue 28, item 2): set aside as <name>.damaged with one line on
stderr, and recorded again, instead of a traceback."""
import numpy as np
import pytest

import dgmrl_sumo.training.prior_pipeline as pipeline
from dgmrl_sumo.core.config import load_config


def _demo_file(path, episodes=5, seed=0):
    """A small .npz with the meta entries the cache check reads, and a large array that compresses."""
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, meta_episodes=np.array(episodes), meta_seed=np.array(seed),
                        bev=np.tile(np.arange(50_000, dtype=np.int64), 4))
    return path


def _truncated(path):
    _demo_file(path)
    path.write_bytes(path.read_bytes()[:3000])


def _corrupted_arrays(path, episodes):
    """The zip's index and meta entries intact, the big array's bytes damaged."""
    _demo_file(path, episodes)
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 200] = b"\x00" * 200
    path.write_bytes(bytes(data))


@pytest.fixture
def data_dir(tmp_path, monkeypatch):
    monkeypatch.setattr(pipeline, "DATA_DIR", tmp_path / "data")
    return tmp_path / "data"


def _one_damaged_line(capsys, path):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    assert path.name in err[0] and "damaged" in err[0] and "recording it again" in err[0]


def test_a_truncated_expert_demos_file_is_set_aside_and_recorded_again(data_dir, monkeypatch, capsys):
    path = pipeline.demos_path("left_turn")
    _truncated(path)
    damaged = path.read_bytes()
    recorded = []
    monkeypatch.setattr(pipeline, "record_demos", lambda scenario, episodes, out, **kw: recorded.append(
        _demo_file(out, episodes)))
    assert pipeline.ensure_demos("left_turn", 3, progress=False) == path
    assert recorded == [path] and path.with_name(path.name + ".damaged").read_bytes() == damaged
    _one_damaged_line(capsys, path)
    assert pipeline.ensure_demos("left_turn", 3, progress=False) == path and len(recorded) == 1  # now sound


def test_a_truncated_pushed_demos_file_is_set_aside_and_recorded_again(data_dir, monkeypatch, capsys):
    path = data_dir / "left_turn" / "demos_pushed_2.npz"
    _truncated(path)
    monkeypatch.setattr(pipeline, "record_pushed", lambda *a, **kw: ([], []))
    monkeypatch.setattr(pipeline, "save_demos", lambda out, episodes, meta: _demo_file(out, meta["episodes"]))
    assert pipeline.ensure_pushed("left_turn", 2, 2.0, {}, seed=0, progress=False) == path
    assert path.with_name(path.name + ".damaged").is_file()
    _one_damaged_line(capsys, path)


def test_demos_whose_arrays_are_damaged_are_recorded_again_before_the_prior_is_keyed(data_dir, monkeypatch, capsys):
    config = load_config("dgmrl", {"scenario": "left_turn", "prior": {"pushed_episodes": 0}})
    path = pipeline.demos_path("left_turn", pipeline.env_kwargs_of(config))
    _corrupted_arrays(path, config["prior"]["demo_episodes"])
    monkeypatch.setattr(pipeline, "record_demos", lambda scenario, episodes, out, **kw: _demo_file(out, episodes))

    class Fitted:
        fit_metrics = {"chosen_round": 0, "train_traffic_success": 1.0}

        def save(self, out):
            out.write_bytes(b"prior")

    monkeypatch.setattr(pipeline, "train_prior", lambda *a, **kw: Fitted())
    monkeypatch.setattr(pipeline, "COMMITTED_DIR", data_dir / "no_committed")
    _, cached, metrics = pipeline.ensure_prior(config, "cpu", progress=False)
    assert cached.read_bytes() == b"prior" and metrics["key"] == pipeline.prior_key(config, path)
    assert path.with_name(path.name + ".damaged").is_file()
    _one_damaged_line(capsys, path)
