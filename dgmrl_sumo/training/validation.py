"""Checkpoint choice on validation traffic: periodic deterministic evaluation during training.

As Stable-Baselines3's EvalCallback: every `select.every` simulation steps (and at the start and
the end of training) the current policy drives `select.episodes` episodes of the scenario's `val`
seed range deterministically from each of `select.starts` (reset seeds start .. start+episodes-1),
and best.pt keeps the policy with the highest validation success (ties go to the later
evaluation: more training at the same score). The test range is never
touched. The episodes run in the trainer's own process: its libsumo session is free, the
training envs live in worker processes.

A gate's starting policy is its prior itself, so `evaluate_start` keeps that evaluation in the
evaluation store, keyed by the prior's contents, the scenario and what the validation env is given:
the seeds of a method with one prior drive its start once.
"""
from __future__ import annotations

import csv
import hashlib
import io
import json
from dataclasses import dataclass
from pathlib import Path

from dgmrl_sumo.core.config_section import ConfigSection
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.files import atomic_write_text
from dgmrl_sumo.drivers.learned import AgentPolicy
from dgmrl_sumo.envs.driving_env import DrivingEnv
from dgmrl_sumo.envs.spec import decision_kwargs_of, env_kwargs_of
from dgmrl_sumo.evaluation.evaluate import eval_store_dir, prior_eval_key
from dgmrl_sumo.evaluation.stats import summarise
from dgmrl_sumo.rollout.episodes import run_episode
from dgmrl_sumo.scenarios.catalogue import get_scenario

SELECTION_RULES = ("train_window", "validation")
VALIDATION_SPLIT = "val"
EVALUATION_COLUMNS = ["step", "episodes", "success_rate", "collision_rate", "timeout_rate", "mean_return"]
EVALUATIONS_FILE = "evaluations.csv"  # in the run folder: the validation history, one row per evaluation


@dataclass
class SelectConfig(ConfigSection):
    """The `select:` block: how best.pt is chosen (experiments/defaults.yaml documents each key)."""

    SECTION = "select"

    rule: str = "train_window"
    every: int = 5000
    episodes: int = 50
    starts: tuple[int, ...] = (0,)

    def __post_init__(self) -> None:
        if self.rule not in SELECTION_RULES:
            raise UserInputError(f"select.rule: unknown value {self.rule!r} (choose from {', '.join(SELECTION_RULES)})")
        for name in ("every", "episodes"):
            if int(getattr(self, name)) < 1:
                raise UserInputError(f"select.{name}: must be >= 1, got {getattr(self, name)!r}")
        starts = self.starts if isinstance(self.starts, (list, tuple)) else [self.starts]
        if not starts or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in starts):
            raise UserInputError(f"select.starts: must be a list of reset seeds >= 0, got {self.starts!r}")
        self.starts = tuple(starts)

    def seeds(self) -> list[int]:
        """The validation reset seeds: `episodes` from each start, in order."""
        return [start + i for start in self.starts for i in range(int(self.episodes))]


class Validator:
    """Deterministic episodes of the training policy on the validation seeds, and their history."""

    def __init__(self, config: dict, obs_keys: tuple[str, ...], settings: SelectConfig) -> None:
        self.config = config
        self.settings = settings
        self.obs_keys = obs_keys
        self.history: list[dict] = []
        self._env: DrivingEnv | None = None

    @property
    def best(self) -> dict | None:
        """The evaluation best.pt holds."""
        return best_evaluation(self.history)

    def next_step(self, step: int) -> int:
        """The first step >= `step` due an evaluation (multiples of `every`; 0 is the start)."""
        every = int(self.settings.every)
        return -(-step // every) * every

    def env(self) -> DrivingEnv:
        """The validation env, opened on first use and kept until close()."""
        if self._env is None:
            self._env = DrivingEnv(self.config["scenario"], split=VALIDATION_SPLIT, obs_keys=self.obs_keys,
                                   **self._env_options())
        return self._env

    def evaluate(self, agent, step: int) -> tuple[dict, bool]:
        """Evaluate `agent` now; (its history row, whether it is the new best)."""
        row = self._drive(agent, step)
        self.history.append(row)
        return row, self.best is row

    def _drive(self, agent, step: int) -> dict:
        """`agent` on every validation seed: the evaluation row of `step`."""
        policy, env = AgentPolicy(agent, self.config, source=None), self.env()
        results = [run_episode(env, policy, seed) for seed in self.settings.seeds()]
        summary = summarise(results)
        return {"step": int(step), "episodes": len(results),
                **{k: round(float(summary[k]), 4) for k in EVALUATION_COLUMNS[2:]}}

    def evaluate_start(self, agent, prior_file: Path, follow_action: str) -> tuple[dict, bool]:
        """Evaluate an untrained gate, which drives exactly as its prior (`prior_file`) acting by
        `follow_action`, at step 0; (its history row, whether it is the new best)."""
        row = self.start_row(agent, prior_file, follow_action)
        self.history.append(row)
        return row, self.best is row

    def start_row(self, agent, prior_file: Path, follow_action: str) -> dict:
        """The step-0 evaluation row of an untrained gate (see evaluate_start), not added to the
        history: from the evaluation store where these episodes were driven before, else driven and stored."""
        stored = self._start_file(prior_file, follow_action)
        row = _read_start_row(stored)
        if row is None:
            row = self._drive(agent, 0)
            try:
                stored.parent.mkdir(parents=True, exist_ok=True)
                atomic_write_text(stored, json.dumps(row))
            except OSError:  # the store is a cache: a run goes on without it
                pass
        return row

    def _start_file(self, prior_file: Path, follow_action: str) -> Path:
        """Where the store keeps a prior's step-0 validation under this run's validation settings."""
        c = self.config
        key = prior_eval_key(Path(prior_file), c["scenario"], VALIDATION_SPLIT)  # the prior's and the scenario's digests
        what = {**key.meta(), "val": list(get_scenario(c["scenario"]).seed_range(VALIDATION_SPLIT)),
                "seeds": self.settings.seeds(),
                "obs_keys": list(self.obs_keys), "env": self._env_options()}
        if follow_action != "mixture_mean":  # absent for the mixture mean: starts stored before the setting keep their key
            what["follow_action"] = follow_action
        digest = hashlib.sha256(json.dumps(what, sort_keys=True, default=str).encode()).hexdigest()[:16]
        return eval_store_dir() / f"start_{digest}.json"

    def _env_options(self) -> dict:
        """What the validation env is given besides scenario, split and observation keys (the store's
        key for a start holds exactly this)."""
        return {**env_kwargs_of(self.config), **decision_kwargs_of(self.config)}

    def close(self) -> None:
        """Close the validation env (a trainer that steps SUMO in this process opens its own next)."""
        if self._env is not None:
            self._env.close()
            self._env = None

    def write(self, path) -> None:
        """evaluations.csv: one row per evaluation, rewritten atomically."""
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=EVALUATION_COLUMNS)
        writer.writeheader()
        writer.writerows(self.history)
        atomic_write_text(path, buf.getvalue())


def best_evaluation(history: list[dict]) -> dict | None:
    """The row that chose best.pt: highest success rate, the later of equal ones (None if no rows)."""
    best = None
    for row in history:
        if best is None or row["success_rate"] >= best["success_rate"]:
            best = row
    return best


def read_evaluations(path: Path) -> list[dict]:
    """A run's evaluations.csv as history rows ([] when the run has none, e.g. `select.rule:
    train_window`, or it is not one)."""
    try:
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh))
        return [{"step": int(r["step"]), "episodes": int(r["episodes"]),
                 **{k: float(r[k]) for k in EVALUATION_COLUMNS[2:]}} for r in rows]
    except (OSError, KeyError, TypeError, ValueError):
        return []


def _read_start_row(path: Path) -> dict | None:
    """A stored step-0 evaluation row (None when absent or not one)."""
    try:
        row = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(row, dict) or list(row) != EVALUATION_COLUMNS or row["step"] != 0:
        return None
    return row
