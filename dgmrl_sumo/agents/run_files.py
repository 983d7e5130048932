"""What a training run folder holds for its users: the checkpoint to act with, and the small
exported form of a run (what acting and evaluation read: no replay buffer, optimisers or critics)."""
from __future__ import annotations

import filecmp
import shutil
from pathlib import Path

from dgmrl_sumo.agents.common import atomic_torch_save, load_checkpoint
from dgmrl_sumo.agents.factory import family_of
from dgmrl_sumo.agents.gate import FOLLOW_CHOICE_FILE
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import display


def checkpoint_of_run(run: str | Path) -> Path:
    """A run folder's best.pt (last.pt if no best yet)."""
    run = Path(run)
    for name in ("best.pt", "last.pt"):
        path = run / "checkpoints" / name
        if path.is_file():
            return path
    raise UserInputError(f"{display(run)}: no checkpoints/best.pt or last.pt (is it a training run folder?)")


def export_run(run: str | Path, out: str | Path, checkpoint: str = "best.pt") -> Path:
    """Copy a run's config, training log, validation history (evaluations.csv, what chose best.pt),
    a gate's choice of acting rule (where `auto` made one), prior and a checkpoint to `out`, the checkpoint's agent cut to what
    it acts with (the agent class's ``acting_state``: e.g. SAC-KL's encoder and actor, not its
    target encoder, Q1, Q2, V, target V or optimisers).

    The result is a small run folder that `evaluate`, `bench` and `render --run` accept and that
    acts exactly as the run did; it cannot be resumed or trained on.
    """
    run, out = Path(run), Path(out)
    source = run / "checkpoints" / checkpoint
    if not source.is_file():
        raise UserInputError(f"{display(source)}: no such checkpoint")
    ck = load_checkpoint(source)
    slim = {k: v for k, v in ck.items() if k in ("format", "config", "step", "episodes", "best_score")}
    slim["agent"] = family_of(ck["config"]).agent_class.acting_state(ck["agent"])
    (out / "checkpoints").mkdir(parents=True, exist_ok=True)
    for name in ("config.yaml", "training_log.csv", "evaluations.csv", FOLLOW_CHOICE_FILE, "prior.pt"):
        src, dst = run / name, out / name
        if src.is_file() and not (dst.exists() and dst.samefile(src)):  # out may be run itself
            if dst.is_symlink():  # a shared prior from an earlier export: never write through it
                dst.unlink()
            shutil.copyfile(src, dst)
    _link_shared_prior(out)
    atomic_torch_save(slim, out / "checkpoints" / checkpoint)
    return out


def _link_shared_prior(out: Path) -> None:
    """Make out/prior.pt a relative link to an identical prior.pt one or two folders up: the committed
    runs of a scenario (checkpoints/<scenario>/<method>/seed<k>) share checkpoints/<scenario>/prior.pt,
    or, for a method with a prior of its own (e.g. dgmrl_gate's), checkpoints/<scenario>/<method>/prior.pt,
    instead of holding a copy of 5-15 MB each. The first run of such a method exported into the
    committed layout (a scenario folder holding prior.pt) moves its prior up to the method folder."""
    prior = out / "prior.pt"
    if not prior.is_file() or prior.is_symlink():
        return
    scenario_prior, method_prior = out.parent.parent / "prior.pt", out.parent / "prior.pt"
    for shared, link in ((scenario_prior, Path("..") / ".." / "prior.pt"), (method_prior, Path("..") / "prior.pt")):
        if shared.is_file() and not shared.samefile(prior) and filecmp.cmp(prior, shared, shallow=False):
            prior.unlink()
            prior.symlink_to(link)
            return
    if scenario_prior.is_file() and not method_prior.exists():
        prior.rename(method_prior)
        prior.symlink_to(Path("..") / "prior.pt")
