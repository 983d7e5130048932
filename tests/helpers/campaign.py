"""Tiny campaigns for the campaign tests, and their two session fixtures.

A pytest plugin of tests/conftest.py, so that any test can ask for `tiny_prior` (the tiny
campaign's prior) and `reference` (the tiny campaign run once, uninterrupted)."""
import fcntl
import os
import shutil
import time
from pathlib import Path

import pytest
import yaml

from dgmrl_sumo.campaign.runner import run_campaign
from dgmrl_sumo.campaign.spec import load_campaign
from dgmrl_sumo.core.config import parse_set
from dgmrl_sumo.training import prior_pipeline as pipeline
from helpers.training import TINY

RAY_START_S = 60  # how long a Ray node's GCS may take to start on a busy 2-core machine (Ray's default: ~20 s)
STEPS, KILL_AT = 300, 150  # last.pt every 100 steps: the kill comes 50 steps after one
TINY_PRIOR = ["prior.members=1", "prior.dagger_rounds=0", "prior.pushed_episodes=0"]  # on top of TINY's


def tiny_campaign(root: Path, **extra) -> Path:
    """A campaign file of two tiny runs, left_turn seed 0: dgmrl and ppo."""
    data = {"storage": str(root / "runs"), "steps": STEPS, "eval_episodes": 2, "device": "cpu",
            "resources": {"cpus": 1, "gpus": 0, "memory_gb": 0.5}, "retries": 2,
            "set": {**parse_set(TINY + TINY_PRIOR), "log": {"checkpoint_every": 100, "window": 2}},
            "grid": [{"methods": ["dgmrl", "ppo"], "scenarios": ["left_turn"], "seeds": [0]}], **extra}
    path = root / "tiny.yaml"
    root.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data))
    return path


def once(tmp_path_factory, name: str, build) -> Path:
    """build(folder) once per test session, shared by the pytest-xdist workers (under a file lock)."""
    base = tmp_path_factory.getbasetemp()
    base = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    folder = base / name
    with open(base / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (folder / ".built").is_file():
            shutil.rmtree(folder, ignore_errors=True)
            folder.mkdir()
            with pytest.MonkeyPatch.context() as mp:
                mp.setenv("DGMRL_CACHE", str(folder / "cache"))
                build(folder)
            (folder / ".built").touch()
    return folder


@pytest.fixture(scope="session")
def tiny_prior(tmp_path_factory):
    """A prior fitted on 2 demos, kept in a temporary data dir (run folders get a copy)."""

    def build(root):
        config = load_campaign(tiny_campaign(root)).runs[0].config
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(pipeline, "DATA_DIR", root / "data")
            _, path, _ = pipeline.ensure_prior(config, device="cpu", progress=False)
        shutil.copyfile(path, root / "prior.pt")

    return once(tmp_path_factory, "campaign_prior", build) / "prior.pt"


def prepared(root: Path, tiny_prior: Path):
    """The tiny campaign under root, its DGMRL run folder holding the prior already."""
    campaign = load_campaign(tiny_campaign(root))
    dgmrl = next(r for r in campaign.runs if r.method == "dgmrl")
    dgmrl.run_dir.mkdir(parents=True)
    shutil.copyfile(tiny_prior, dgmrl.run_dir / "prior.pt")
    return campaign


@pytest.fixture(scope="session")
def reference(tmp_path_factory, tiny_prior):
    """The tiny campaign run once, uninterrupted, two at a time."""

    def build(root):
        assert run_campaign(prepared(root, tiny_prior), parallel=2) == 0

    return load_campaign(once(tmp_path_factory, "campaign_reference", build) / "tiny.yaml")


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    return not (stat.is_file() and stat.read_text().split(")")[-1].split()[0] == "Z")  # a zombie is gone


def wait_for(condition, seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.2)
    return condition()
