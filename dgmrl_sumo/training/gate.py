"""The trainer of the gate family (agents.gate): a gate over the scenario's expert prior, learnt by
double DQN over options, best.pt chosen on validation traffic.

The run folder is the other families' (config.yaml, training_log.csv, evaluations.csv, tb/,
prior.pt, checkpoints/best.pt and last.pt with last.json). Episodes run in this process, one at a
time, on the scenario's training traffic (episode i has reset seed seed * 100003 + i); the
validation env is opened only while it drives (libsumo holds one simulation per process). Steps
count 0.1 s simulation steps, validations come after the episode that crosses `select.every`, and
no episode is started that could run past `total_steps`. last.pt is written after every validation
and at the first episode end past each `log.checkpoint_every` steps, with everything the run needs
to go on (gate, target, optimiser, replay, counters, random state). Every episode reloads SUMO with
its own seed, so a resumed run continues exactly as if it had not stopped; the training log and
the validation history lose what came after last.pt.
"""
from __future__ import annotations

import json
import random
import shutil
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from dgmrl_sumo.agents.common import atomic_torch_save, load_checkpoint
from dgmrl_sumo.agents.factory import episode_steps_of, family_of, obs_keys_of
from dgmrl_sumo.agents.gate import (
    FOLLOW_ACTIONS,
    FOLLOW_AUTO,
    FOLLOW_CHOICE_FILE,
    GateAgent,
    NStepReplay,
    make_gate_q,
    update,
)
from dgmrl_sumo.agents.prior import ExpertPrior
from dgmrl_sumo.core.config import dump_config
from dgmrl_sumo.core.device import resolve_device, seed_everything
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.files import atomic_write_text
from dgmrl_sumo.core.paths import display
from dgmrl_sumo.envs.driving_env import DrivingEnv
from dgmrl_sumo.envs.spec import env_kwargs_of
from dgmrl_sumo.training.base import WINDOW_SUCCESS_RATE, LogConfig, TrainingLog
from dgmrl_sumo.training.prior_pipeline import ensure_prior
from dgmrl_sumo.training.resume_point import RESUME_POINT_FILE
from dgmrl_sumo.training.validation import EVALUATIONS_FILE, SelectConfig, Validator

CHECKPOINT_FORMAT = "dgmrl_sumo.trainer/1"
EPISODE_SEED_STRIDE = 100_003  # episode i of a run of seed s: reset seed s * stride + i


class GateTrainer:
    """One gate run in its folder; `run()` trains to total_steps (or resumes) and returns a summary."""

    RESUME_KEY = "training"

    def __init__(self, config: dict, run_dir: Path, resume: bool = False, progress: bool = True) -> None:
        self.config, self.run_dir, self.resume, self.progress = config, Path(run_dir), resume, progress
        self.ckpt_dir = self.run_dir / "checkpoints"
        self.cfg = family_of(config).settings_of(config)  # the gate: block, and the run settings it cannot honour
        self.log_cfg = LogConfig.from_dict(config["log"])
        self.device = resolve_device(config["device"])
        self.max_episode = episode_steps_of(config)

    # --- set-up -------------------------------------------------------------------------------
    def _prior_file(self) -> Path:
        """The run's prior.pt: on a fresh start the scenario's prior (committed, cached or fitted) copied in."""
        run_prior = self.run_dir / "prior.pt"
        if not run_prior.is_file():
            _, path, _ = ensure_prior(self.config, device=self.device, progress=self.progress)
            shutil.copyfile(path, run_prior)
        return run_prior

    def _setup(self) -> None:
        c, g = self.config, self.cfg
        torch.set_num_threads(int(c["torch_threads"]))
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.ckpt_dir.mkdir(exist_ok=True)
        run_prior = self._prior_file()
        self.select = SelectConfig.from_dict(c.get("select"))
        self.validator = Validator(c, obs_keys_of(c), self.select)
        if g.follow_action == FOLLOW_AUTO:  # before the seeding: the choice's networks must not shift the run's
            self.cfg = g = replace(g, follow_action=self._choose_follow_action(run_prior))
        seed_everything(c["seed"])  # then the prior's and the gate's networks, in that order, as every run of this seed
        prior = ExpertPrior.load(run_prior, device=self.device)
        self.agent = GateAgent.over(prior, g, self.max_episode)
        self.gate, self.q = self.agent.gate, self.agent.gate.q
        self.target = make_gate_q(self.gate.in_dim, len(g.options), g.heads, g.hidden)
        self.target.load_state_dict(self.q.state_dict())
        self.opt = torch.optim.Adam(self.q.parameters(), lr=g.lr)
        self.replay = NStepReplay(g.buffer_size, self.gate.in_dim, g.gamma, g.n_step)
        self.rng = np.random.default_rng(c["seed"])
        self.counters = {"step": 0, "updates": 0, "episodes": 0, "next_eval": int(self.select.every),
                         "wall_s": 0.0, "validated": False}
        self.recent: list[tuple[float, bool]] = []
        atomic_write_text(self.run_dir / "config.yaml", dump_config(c))
        if self.resume:
            self._load_checkpoint()
        else:
            self.log = TrainingLog(self.run_dir / "training_log.csv")
        from torch.utils.tensorboard import SummaryWriter  # deferred: tensorboard is slow to import

        self.writer = SummaryWriter(log_dir=str(self.run_dir / "tb"),
                                    purge_step=self.counters["step"] if self.resume else None)

    def _choose_follow_action(self, run_prior: Path) -> str:
        """`gate.follow_action: auto`: the acting rule whose prior alone succeeds more often on the
        validation episodes (ties to the first of FOLLOW_ACTIONS), kept in follow_action.json; a
        resumed run reads it there. Each rule's episodes come from the evaluation store when driven before."""
        chosen_file = self.run_dir / FOLLOW_CHOICE_FILE
        if self.resume:
            try:
                chosen = json.loads(chosen_file.read_text())["chosen"]
            except (OSError, ValueError, KeyError, TypeError):  # absent or damaged: chosen again, from the store
                chosen = None
            if chosen in FOLLOW_ACTIONS:
                return chosen
        prior = ExpertPrior.load(run_prior, device=self.device)
        rows = {}
        for rule in FOLLOW_ACTIONS:
            agent = GateAgent.over(prior, replace(self.cfg, follow_action=rule), self.max_episode)
            with agent.gate.features.remembering():
                rows[rule] = self.validator.start_row(agent, run_prior, rule)
        self.validator.close()
        chosen = max(FOLLOW_ACTIONS, key=lambda rule: rows[rule]["success_rate"])  # max keeps the first of equals
        atomic_write_text(chosen_file, json.dumps({"chosen": chosen, "validation": rows}, indent=1) + "\n")
        return chosen

    # --- checkpoints --------------------------------------------------------------------------
    def _agent_state(self) -> dict[str, Any]:
        return GateAgent.state(self.cfg, self.q, self.counters["step"],
                               self.max_episode if self.cfg.time_aware else None)

    def _checkpoint(self, full: bool) -> dict[str, Any]:
        c = self.counters
        state = {"format": CHECKPOINT_FORMAT, "config": self.config, "agent": self._agent_state(),
                 "step": c["step"], "episodes": c["episodes"], "best_score": self._best_score()}
        if full:
            state["training"] = {**c, "wall_s": self._wall_s(), "target": self.target.state_dict(),
                                 "opt": self.opt.state_dict(), "replay": self.replay.state_dict(),
                                 "recent": [list(r) for r in self.recent], "log_rows": self.log.rows,
                                 "evaluations": list(self.validator.history),
                                 "numpy_rng": self.rng.bit_generator.state, "torch_rng": torch.get_rng_state(),
                                 "python_rng": random.getstate(), "numpy_global_rng": np.random.get_state()}
        return state

    def _best_score(self) -> float:
        best = self.validator.best
        return float(best["success_rate"]) if best else -float("inf")

    def _wall_s(self) -> float:
        return round(time.perf_counter() - self.t0, 1)

    def _load_checkpoint(self) -> None:
        path = self.ckpt_dir / "last.pt"
        if not path.is_file():
            raise UserInputError(f"{display(path)}: no checkpoint to resume from")
        ck = load_checkpoint(path)
        if ck.get("format") != CHECKPOINT_FORMAT or self.RESUME_KEY not in ck:
            raise UserInputError(f"{display(path)}: not a resumable gate checkpoint")
        t = ck["training"]
        self.q.load_state_dict(ck["agent"]["q"])
        self.target.load_state_dict(t["target"])
        self.opt.load_state_dict(t["opt"])
        self.replay.load_state_dict(t["replay"])
        self.recent = [(float(r), bool(s)) for r, s in t["recent"]]
        self.rng.bit_generator.state = t["numpy_rng"]
        torch.set_rng_state(t["torch_rng"])
        random.setstate(t["python_rng"])
        np.random.set_state(t["numpy_global_rng"])
        self.counters = {k: t[k] for k in self.counters}
        self.log = TrainingLog(self.run_dir / "training_log.csv", t["log_rows"])
        self.validator.history = [dict(r) for r in t["evaluations"]]
        self.validator.write(self.run_dir / EVALUATIONS_FILE)

    # --- the run ------------------------------------------------------------------------------
    def _validate_and_checkpoint(self) -> None:
        c = self.counters
        with self.gate.features.remembering() as memo:  # the same episodes each time: the prior's states recur
            if c["updates"] == 0 and c["step"] == 0:  # the untrained gate drives as its prior: kept in the store
                row, is_best = self.validator.evaluate_start(self.agent, self.run_dir / "prior.pt",
                                                             self.cfg.follow_action)
            else:
                row, is_best = self.validator.evaluate(self.agent, c["step"])
        self.validator.close()  # libsumo: the training env opens next
        self.validator.write(self.run_dir / EVALUATIONS_FILE)
        self.writer.add_scalar("validation/success_rate", row["success_rate"], c["step"])
        if memo.memo_hits + memo.memo_misses:
            self.writer.add_scalar("validation/prior_memo_hits", memo.memo_hits / (memo.memo_hits + memo.memo_misses),
                                   c["step"])
        c["validated"] = True
        if is_best:
            atomic_torch_save(self._checkpoint(full=False), self.ckpt_dir / "best.pt")
        self._save_last()

    def _save_last(self) -> None:
        self.counters["wall_s"] = self._wall_s()
        self.checkpointed_at = self.counters["step"]
        atomic_torch_save(self._checkpoint(full=True), self.ckpt_dir / "last.pt")
        atomic_write_text(self.ckpt_dir / RESUME_POINT_FILE,
                          json.dumps({"step": self.counters["step"], "wall_s": self.counters["wall_s"]}))

    def _episode(self, env: DrivingEnv, bar) -> None:
        """One training episode, its learner updates and its training_log.csv row."""
        c, g = self.counters, self.cfg
        epsilon = g.warmup_epsilon if c["step"] < g.warmup_steps else g.epsilon
        record: list = []
        res = self.gate.episode(env, int(self.config["seed"]) * EPISODE_SEED_STRIDE + c["episodes"], epsilon,
                                self.rng, record)
        self.replay.add_episode(record)
        c["episodes"] += 1
        c["step"] += res["steps"]
        losses = []
        if c["step"] >= g.warmup_steps:
            for _ in range(int(round(g.updates_per_decision * len(record)))):
                batches = [self.replay.sample(g.batch_size, self.rng) for _ in self.q.members()]
                losses.append(update(self.q, self.target, self.opt, batches, g.tau))
                c["updates"] += 1
        self.recent = (self.recent + [(res["return"], res["success"])])[-self.log_cfg.window:]
        rate = float(np.mean([s for _, s in self.recent]))
        self.log.add({"step": c["step"], "episode": c["episodes"], "return": round(res["return"], 4),
                      "success": int(res["success"]), WINDOW_SUCCESS_RATE: round(rate, 4), "length": res["steps"],
                      "wall_s": self._wall_s(), "collision": int(res["collision"])})
        self.writer.add_scalar("episode/return", res["return"], c["step"])
        self.writer.add_scalar(f"episode/{WINDOW_SUCCESS_RATE}", rate, c["step"])
        self.writer.add_scalar("episode/override_share", res["overrides"] / max(res["decisions"], 1), c["step"])
        if losses:
            self.writer.add_scalar("train/td_loss", float(np.mean(losses)), c["step"])
        if bar is not None:
            bar.update(res["steps"])
            bar.set_postfix({"ep": c["episodes"], f"success{self.log_cfg.window}": f"{rate:.2f}"})

    def _make_env(self) -> DrivingEnv:
        return DrivingEnv(self.config["scenario"], split="train", obs_keys=obs_keys_of(self.config),
                          max_steps=self.max_episode, **env_kwargs_of(self.config))

    def run(self, total_steps: int | None = None) -> dict[str, Any]:
        """Train to total_steps (default: the config's), then close; a summary dict (`finished`: no
        further episode fits in the budget, which the last one may leave a few hundred steps short of)."""
        self.t0 = time.perf_counter()
        self._setup()
        self.t0 -= self.counters["wall_s"]
        self.checkpointed_at = self.counters["step"]  # the step of last.pt, or 0 before it exists
        total = int(total_steps if total_steps is not None else self.config["total_steps"])
        c = self.counters
        bar = tqdm(total=total, initial=min(c["step"], total), unit="step", dynamic_ncols=True,
                   desc=f"{self.config['method']} {self.config['scenario']}", disable=not self.progress)
        env = None
        try:
            if not c["validated"]:  # the untrained gate, the prior itself, is a candidate too
                self._validate_and_checkpoint()
            while c["step"] + self.max_episode <= total:  # an episode never runs past the budget
                env = env or self._make_env()
                self._episode(env, bar)
                if c["step"] >= c["next_eval"] or c["step"] + self.max_episode > total:
                    env.close()
                    env = None
                    c["next_eval"] += int(self.select.every)  # before the checkpoint, which must hold it
                    self._validate_and_checkpoint()
                elif c["step"] // self.log_cfg.checkpoint_every > self.checkpointed_at // self.log_cfg.checkpoint_every:
                    self._save_last()
        finally:
            if env is not None:
                env.close()
            self.validator.close()
            bar.close()
            self.writer.close()
        rate = float(np.mean([s for _, s in self.recent])) if self.recent else float("nan")
        return {"run_dir": str(self.run_dir), "steps": c["step"], "episodes": c["episodes"],
                WINDOW_SUCCESS_RATE: rate, "updates": c["updates"], "wall_s": self._wall_s(),
                "finished": c["step"] + self.max_episode > total}  # no episode fits in what is left
