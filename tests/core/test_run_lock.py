"""One training per run folder (issue 28, item 1): `train` and the campaign runner share one lock;
a second `train` on a busy folder is one line naming the holder and changes nothing there; a
killed holder blocks nothing; `campaign status` reads the lock without writing, and shows a
running run at its last.json's step (item 4)."""
import json
import os
import signal
import subprocess
import sys

import pytest

import dgmrl_sumo.training.launch as launch
from dgmrl_sumo.campaign import worker
from dgmrl_sumo.campaign.spec import RunSpec
from dgmrl_sumo.campaign.status import run_status
from dgmrl_sumo.cli import main
from dgmrl_sumo.core.config import dump_config, load_config
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import PROJECT_ROOT
from dgmrl_sumo.core.runlock import LOCK_FILE, hold_run_folder, is_held
from dgmrl_sumo.rollout.episodes import EpisodeResult
from dgmrl_sumo.training.resume_point import RESUME_POINT_FILE

pytestmark = pytest.mark.slow  # trains, and holds folders from other processes (make test-fast leaves it out)

HOLDER = """import sys
from dgmrl_sumo.core.runlock import hold_run_folder

with hold_run_folder(sys.argv[1], "train --out the-first-one"):
    print("held", flush=True)
    sys.stdin.read()
"""


@pytest.fixture
def holder_process():
    """Start a process that holds a folder's lock until its stdin closes (or it is killed)."""
    procs = []

    def start(folder):
        proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(folder)], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, text=True, cwd=PROJECT_ROOT)
        procs.append(proc)
        assert proc.stdout.readline().strip() == "held"
        return proc

    yield start
    for proc in procs:
        if proc.poll() is None:
            proc.stdin.close()
            proc.wait(timeout=30)


def _trained_folder(run_dir):
    """A run folder as a training leaves it after its first checkpoint."""
    (run_dir / "checkpoints").mkdir(parents=True)
    (run_dir / "config.yaml").write_text(dump_config(load_config("dgmrl")))
    (run_dir / "training_log.csv").write_text("step,episode,return,success,success_rate_20,length,wall_s,collision\n")
    (run_dir / "checkpoints" / "last.pt").write_bytes(b"a checkpoint")
    (run_dir / "checkpoints" / RESUME_POINT_FILE).write_text(json.dumps({"step": 100, "wall_s": 12.5}))


def _snapshot(folder):
    return {p.relative_to(folder): (p.read_bytes(), p.stat().st_mtime_ns) for p in folder.rglob("*") if p.is_file()}


@pytest.mark.parametrize("resume", [False, True], ids=["fresh", "resume"])
def test_a_second_train_on_a_busy_folder_is_one_line_and_changes_nothing(tmp_path, holder_process, monkeypatch,
                                                                         capsys, resume):
    run_dir = tmp_path / "run"
    if resume:
        _trained_folder(run_dir)
    first = holder_process(run_dir)
    before = _snapshot(run_dir)
    monkeypatch.setattr(launch, "make_trainer", lambda *a, **kw: pytest.fail("trained in a busy folder"))
    code = main(["train", "--algo", "dgmrl", "--scenario", "left_turn", "--steps", "400", "--out", str(run_dir),
                 "--quiet", *(["--resume"] if resume else [])])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert str(run_dir.name) in err[0] and f"pid {first.pid}" in err[0] and "train --out the-first-one" in err[0]
    assert _snapshot(run_dir) == before


def test_a_killed_trainer_does_not_block_the_next_resume(tmp_path, holder_process, monkeypatch):
    run_dir = tmp_path / "run"
    _trained_folder(run_dir)
    first = holder_process(run_dir)
    assert is_held(run_dir)
    os.kill(first.pid, signal.SIGKILL)
    first.wait(timeout=30)
    assert not is_held(run_dir)
    seen = []

    class Trainer:
        def run(self):
            seen.append(is_held(run_dir))
            return {"steps": 400, "episodes": 3, "success_rate_20": 0.5}

    monkeypatch.setattr(launch, "make_trainer", lambda *a, **kw: Trainer())
    assert main(["train", "--out", str(run_dir), "--resume", "--steps", "400", "--quiet"]) == 0
    assert seen == [True] and not is_held(run_dir)
    assert json.loads((run_dir / LOCK_FILE).read_text())["pid"] == os.getpid()


def test_a_campaign_run_trains_under_its_own_lock_and_refuses_a_busy_one(tmp_path, holder_process, monkeypatch):
    """run_one holds the lock and calls the trainer in the same process: no refusal of itself; a
    folder held by a `train` elsewhere is refused before campaign_run.json is written."""
    config = load_config("dgmrl", {"torch_threads": 1})
    config["total_steps"] = 10
    spec = RunSpec("left_turn", "dgmrl", 0, tmp_path / "run", config, eval_episodes=1)
    inside = []

    class Trainer:
        def run(self):
            inside.append(is_held(spec.run_dir))
            with hold_run_folder(spec.run_dir, "nested"):  # re-entrant in one process
                pass
            return {"steps": 10, "wall_s": 1.0}

    monkeypatch.setattr(launch, "make_trainer", lambda *a, **kw: Trainer())
    monkeypatch.setattr(worker, "evaluation", lambda *a: [EpisodeResult(0, 0, True, False, False, 1.0, 5, 0.5)])
    assert worker.run_one(spec, torch_threads=1)["state"] == "done" and inside == [True]

    other = RunSpec("left_turn", "dgmrl", 1, tmp_path / "busy", config, eval_episodes=1)
    holder_process(other.run_dir)
    with pytest.raises(UserInputError, match="train --out the-first-one"):
        worker.run_one(other, torch_threads=1)
    assert not (other.run_dir / worker.STATE_FILE).exists()


def test_status_shows_a_running_run_at_its_last_checkpoint_and_writes_nothing(tmp_path, holder_process):
    run_dir = tmp_path / "run"
    _trained_folder(run_dir)
    first = holder_process(run_dir)
    spec = RunSpec("left_turn", "dgmrl", 0, run_dir, {"total_steps": 300}, eval_episodes=1)
    before = _snapshot(run_dir)
    status = run_status(spec)
    assert status.state == "running" and f"pid {first.pid}" in status.note
    assert status.steps == 100 and status.wall_s == 12.5  # last.json's, the log has no row yet
    assert _snapshot(run_dir) == before
