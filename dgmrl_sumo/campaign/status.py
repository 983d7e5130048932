"""`campaign status`: where every run of a campaign stands, and the compute it still needs.

States: done (trained to its steps and evaluated), running (a process holds the run's lock),
failed (the last try's error; the next `campaign run` retries it), pending (anything else: not
started, interrupted, or trained and waiting for its evaluation).

A run the storage does not hold done also counts as done when the campaign's `committed` folder
(checkpoints/ by default) holds its export with the same settings and a full evaluation: so a fresh
clone shows the committed runs done, and `campaign run` does not train them again unless asked
(`--reproduce`). An export kept as a record only (config and test episodes without the weights, as
results/ablations_gate/ keeps them) does not make a run done: it stays pending, with the record's
test success and a note naming it.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

from dgmrl_sumo.campaign.spec import Campaign, RunSpec
from dgmrl_sumo.campaign.worker import evaluation, is_trained, read_state
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.files import atomic_write_text
from dgmrl_sumo.core.paths import display
from dgmrl_sumo.core.runlock import holder, is_held
from dgmrl_sumo.core.yamlfile import read_yaml
from dgmrl_sumo.evaluation.evaluate import recorded_episodes
from dgmrl_sumo.training.resume_point import read_resume_point
from dgmrl_sumo.training.validation import EVALUATIONS_FILE, best_evaluation, read_evaluations

STATUS_FILE = "campaign_status.md"


@dataclass
class RunStatus:
    spec: RunSpec
    state: str
    steps: int  # env steps done (of spec.steps)
    wall_s: float | None  # training wall time so far
    success_20: float | None  # success rate over the last log.window training episodes
    test_success: float | None
    note: str = ""
    committed: Path | None = None  # the export that makes this run done, when the storage's run is not
    best_validation: dict | None = None  # the evaluations.csv row that chose best.pt (select.rule: validation)

    @property
    def speed(self) -> float | None:
        """Measured env steps per second of wall time (prior fitting included)."""
        return self.steps / self.wall_s if self.steps and self.wall_s else None


def _last_log_row(run_dir: Path) -> dict | None:
    try:
        with open(run_dir / "training_log.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
    except OSError:
        return None
    return rows[-1] if rows else None


# top-level settings of an invocation, not of what is learned (compile: the same computation, faster)
MACHINE_KEYS = ("device", "torch_threads", "compile")


def same_settings(ran: dict, wanted: dict) -> bool:
    """Whether a run's config.yaml has the campaign's settings for it, the machine's aside. A key it
    lacks came into the project after it ran, with a default that keeps the behaviour it ran with."""
    return _same_values(ran, {k: v for k, v in wanted.items() if k not in MACHINE_KEYS})


def _same_values(ran: dict, wanted: dict) -> bool:
    for key, value in wanted.items():
        if key not in ran:
            continue
        if isinstance(value, dict) and isinstance(ran[key], dict):
            if not _same_values(ran[key], value):
                return False
        elif ran[key] != value:
            return False
    return True


def _chosen_validation(run_dir: Path) -> dict | None:
    """The validation row that chose the run's best.pt (None without a validation history)."""
    return best_evaluation(read_evaluations(run_dir / EVALUATIONS_FILE))


def _complete_evaluation(run_dir: Path, episodes: int) -> list | None:
    try:
        return evaluation(run_dir, episodes)
    except UserInputError:  # a checkpoint or config.yaml gone missing: not evaluable as it is
        return None


def _matching_export(spec: RunSpec, committed: Path) -> Path | None:
    """The run's folder under `committed`, if its config.yaml has the campaign's settings for the run."""
    folder = committed / spec.scenario / spec.method / spec.run_dir.name
    try:
        ran = read_yaml(folder / "config.yaml")
    except (UserInputError, OSError):  # no export there, or not a readable one: not this run's
        return None
    return folder if isinstance(ran, dict) and same_settings(ran, spec.config) else None


def _recorded_evaluation(spec: RunSpec, folder: Path) -> list | None:
    """The test episodes of a matching export kept as a record (no weights), on the scenario as
    it is; None if they are not all there."""
    seeds = list(range(spec.eval_episodes))
    try:
        return recorded_episodes(folder / "eval.csv", folder / "eval.json", spec.scenario, seeds)
    except (UserInputError, OSError):  # not a record to trust
        return None


def _success(tested: list) -> float:
    return sum(r.success for r in tested) / len(tested)


def _from_export(spec: RunSpec, folder: Path, tested: list) -> RunStatus:
    row = _last_log_row(folder)
    return RunStatus(spec, "done", spec.steps, float(row["wall_s"]) if row else None,
                     float(row["success_rate_20"]) if row else None, _success(tested),
                     f"committed: {display(folder)}", committed=folder,
                     best_validation=_chosen_validation(folder))


def run_status(spec: RunSpec, committed: Path | None = None) -> RunStatus:
    """Where the run stands in the campaign's storage, or, when it is not done or running there,
    as an export under `committed` (if that has it)."""
    run_dir, state = spec.run_dir, read_state(spec.run_dir)
    row = _last_log_row(run_dir)
    trained, locked = is_trained(run_dir, spec.steps), is_held(run_dir)
    logged_steps = int(row["step"]) if row else 0
    resume_point = None if trained else read_resume_point(run_dir)
    if trained:
        steps, wall = int(state["trained_steps"]), float(state["wall_s"])
    elif resume_point and not (locked and logged_steps > resume_point[0]):
        # stopped: what a resume keeps, not the log rows it will redo; running: the further of the two
        steps, wall = resume_point
    else:
        steps, wall = logged_steps, float(row["wall_s"]) if row else None
    success_20 = float(row["success_rate_20"]) if row else None
    tested = _complete_evaluation(run_dir, spec.eval_episodes) if trained else None
    status = RunStatus(spec, "pending", min(steps, spec.steps), wall, success_20, _success(tested) if tested else None,
                       best_validation=_chosen_validation(run_dir))
    looked_up = committed is not None and not locked and not (trained and tested)  # an export can decide only then
    export = _matching_export(spec, committed) if looked_up else None
    if locked:
        who = holder(run_dir) or state
        status.state, status.note = "running", f"on {who.get('host', '?')} (pid {who.get('pid', '?')})"
    elif trained and tested:
        status.state = "done"
    elif export and (tested_export := _complete_evaluation(export, spec.eval_episodes)):
        return _from_export(spec, export, tested_export)
    elif state.get("state") == "failed":
        status.state, status.note = "failed", str(state.get("error") or "")
    elif trained:
        status.note = "trained; evaluation pending"
    elif (run_dir / "checkpoints" / "last.pt").is_file():
        status.note = "interrupted; resumes from checkpoints/last.pt"
        if resume_point and logged_steps > resume_point[0]:
            status.note += f" (the log's last {logged_steps - resume_point[0]} steps are redone)"
    elif export and (recorded := _recorded_evaluation(spec, export)):
        status.test_success = _success(recorded)
        status.note = f"a record is committed, not the weights: {display(export)}"
    return status


def campaign_status(campaign: Campaign) -> list[RunStatus]:
    return [run_status(spec, campaign.committed) for spec in campaign.runs]


def _hours(seconds: float) -> str:
    if seconds >= 360:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 60:.0f} min" if seconds >= 60 else f"{seconds:.0f} s"


def compute_left(statuses: list[RunStatus]) -> tuple[float, int]:
    """(seconds of training left at the measured speeds, runs left out for want of a speed).

    A run's own speed if it has one, else the mean speed of its method's other runs."""
    by_method: dict[str, list[float]] = {}
    for s in statuses:
        if s.speed:
            by_method.setdefault(s.spec.method, []).append(s.speed)
    seconds, unknown = 0.0, 0
    for s in statuses:
        left = s.spec.steps - s.steps
        if s.state == "done" or left <= 0:
            continue
        speed = s.speed or (sum(by_method[s.spec.method]) / len(by_method[s.spec.method])
                            if s.spec.method in by_method else None)
        if speed:
            seconds += left / speed
        else:
            unknown += 1
    return seconds, unknown


def totals_line(statuses: list[RunStatus]) -> str:
    counts = {state: sum(s.state == state for s in statuses) for state in ("done", "running", "failed", "pending")}
    seconds, unknown = compute_left(statuses)
    line = (f"{counts['done']} of {len(statuses)} runs done ({counts['running']} running, {counts['failed']} failed, "
            f"{counts['pending']} pending); training left: ")
    if unknown and not seconds:
        return line + "unknown until a run of each method has trained a while"
    return line + f"{_hours(seconds)} at the measured speeds" + (
        f", not counting {unknown} runs with no speed measured yet" if unknown else "")


def _fmt(value: float | None, digits: int = 2) -> str:
    return "-" if value is None or math.isnan(value) else f"{value:.{digits}f}"


def format_status(campaign: Campaign, statuses: list[RunStatus]) -> str:
    """The markdown table of every run and the totals line."""
    lines = [f"# Campaign {campaign.name} ({display(campaign.path)})", "",
             f"Runs in {display(campaign.storage)}; test success over {campaign.eval_episodes} held-out episodes.", "",
             "| run | state | env steps | success_rate_20 (training) | best validation (step) | test success "
             "| wall time | note |",
             "|---|---|---|---|---|---|---|---|"]
    for s in statuses:
        wall = "-" if s.wall_s is None else _hours(s.wall_s)
        best = s.best_validation
        chosen = "-" if best is None else f"{best['success_rate']:.2f} ({best['step']})"
        lines.append(f"| {s.spec.name} | {s.state} | {s.steps} / {s.spec.steps} | {_fmt(s.success_20)} | {chosen} | "
                     f"{_fmt(s.test_success, 3)} | {wall} | {s.note.replace('|', '/')} |")
    return "\n".join(lines + ["", totals_line(statuses), ""])


def write_status(campaign: Campaign, statuses: list[RunStatus] | None = None) -> tuple[Path, str]:
    """campaign_status.md beside the runs; (its path, its text)."""
    text = format_status(campaign, statuses if statuses is not None else campaign_status(campaign))
    path = campaign.storage / STATUS_FILE
    atomic_write_text(path, text)
    return path, text
