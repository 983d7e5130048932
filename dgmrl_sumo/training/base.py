"""The run machinery every training family shares (BaseTrainer) and the run folder's training log.

Run folder (docs/training.md, "The run folder"): config.yaml (resolved), training_log.csv, TensorBoard events,
checkpoints/last.pt and checkpoints/best.pt, prior.pt (the frozen expert prior the run used).
best.pt is chosen by `select.rule`: `train_window`, the paper's rule (the best mean return of the
last `log.window` training episodes), or `validation` (training.validation: periodic
deterministic episodes on the scenario's val seeds, kept in evaluations.csv).

Steps count 0.1 s simulation steps whatever the decision interval: with `env.action_repeat` k a
vector step of n envs adds n * k (total_steps, warm-up, checkpoint and evaluation intervals are
all in simulation steps; learner updates are per decision).

Resume restores networks, optimisers, alpha, the replay buffer, counters and every RNG, and puts
each env back into its episode in progress by replaying that episode's seed and actions (the env
is deterministic), so a resumed run continues exactly as if it had never stopped.

BaseTrainer holds what every family shares (run folder, seeding, the vector env, training_log.csv,
TensorBoard, episode bookkeeping, checkpoints of counters + RNGs + env replay state, best.pt);
training.off_policy.SACKLTrainer (sac_kl) and training.on_policy.PPOTrainer (ppo, gail) add their agent
and their training loop; training.launch turns `train` arguments into a run.
"""
from __future__ import annotations

import csv
import io
import json
import random
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from dgmrl_sumo.agents.common import atomic_torch_save, load_checkpoint
from dgmrl_sumo.agents.factory import obs_keys_of
from dgmrl_sumo.core.config import dump_config
from dgmrl_sumo.core.config_section import ConfigSection
from dgmrl_sumo.core.device import resolve_device, seed_everything
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.files import atomic_write_text
from dgmrl_sumo.core.paths import PROJECT_ROOT, display
from dgmrl_sumo.envs.spec import ACTION_DIM, decision_kwargs_of, env_kwargs_of
from dgmrl_sumo.envs.vector import SumoVectorEnv
from dgmrl_sumo.training.resume_point import RESUME_POINT_FILE
from dgmrl_sumo.training.validation import EVALUATIONS_FILE, SelectConfig, Validator

#: training_log.csv's success rate over the last `log.window` episodes; the design document names the
#: column after the default window of 20, and the name stays whatever the window
WINDOW_SUCCESS_RATE = "success_rate_20"
LOG_COLUMNS = ["step", "episode", "return", "success", WINDOW_SUCCESS_RATE, "length", "wall_s", "collision"]


@dataclass
class LogConfig(ConfigSection):
    """The `log:` block (experiments/defaults.yaml documents each key)."""

    SECTION = "log"

    window: int = 20
    checkpoint_every: int = 5000

    def __post_init__(self) -> None:
        for name in ("window", "checkpoint_every"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise UserInputError(f"log.{name}: must be an integer >= 1, got {value!r}")


def default_run_dir(config: dict) -> Path:
    return PROJECT_ROOT / "runs" / config["scenario"] / config["method"] / f"seed{config['seed']}"


class TrainingLog:
    """training_log.csv, rewritten atomically on every row (small: one row per episode)."""

    def __init__(self, path: Path, rows: list[dict] | None = None) -> None:
        self.path = path
        self.rows = list(rows or [])
        self._write()  # the header from the start (on resume: the rows of the checkpoint)

    def add(self, row: dict) -> None:
        self.rows.append(row)
        self._write()

    def _write(self) -> None:
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=LOG_COLUMNS)
        writer.writeheader()
        writer.writerows(self.rows)
        atomic_write_text(self.path, buf.getvalue())


class BaseTrainer:
    """What every training loop shares; subclasses fill in the hooks below and `_loop`.

    Hooks: `_build()` creates the agent (and its stores) after the env exists; `_train_state(full)`
    and `_load_train_state(ck)` add the family's entries to a checkpoint (`full`: last.pt, which
    must be resumable; best.pt holds the agent only); `_loop(total, bar)` trains until
    `self.step >= total`, calling `_record_step` after every vector step.
    """

    RESUME_KEY = "agent"  # an entry that only resumable (last.pt) checkpoints hold

    def __init__(self, config: dict, run_dir: Path, resume: bool = False, progress: bool = True) -> None:
        self.config = config
        self.run_dir = Path(run_dir)
        self.ckpt_dir = self.run_dir / "checkpoints"
        self.progress = progress
        self.resume = resume
        self.device = resolve_device(config["device"])
        self.log_cfg = LogConfig.from_dict(config["log"])
        self.sim_steps_per_decision = decision_kwargs_of(config).get("action_repeat", 1)

    # --- hooks ----------------------------------------------------------------------------------
    def _build(self) -> None:
        raise NotImplementedError

    def _train_state(self, full: bool) -> dict[str, Any]:
        raise NotImplementedError

    def _load_train_state(self, ck: dict) -> None:
        raise NotImplementedError

    def _loop(self, total: int, bar) -> None:
        raise NotImplementedError

    # --- set-up -------------------------------------------------------------------------------
    def _make_env(self):
        c = self.config
        env_kwargs = {"scenario": c["scenario"], "split": "train", "obs_keys": obs_keys_of(c), **env_kwargs_of(c),
                      **decision_kwargs_of(c)}
        if c["env"].get("max_steps"):
            env_kwargs["max_steps"] = c["env"]["max_steps"]
        return SumoVectorEnv(env_kwargs, c["n_envs"], speed_bonus=float(c["env"]["speed_bonus"]))

    def _setup(self) -> None:
        c = self.config
        torch.set_num_threads(int(c["torch_threads"]))
        seed_everything(c["seed"])
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.ckpt_dir.mkdir(exist_ok=True)
        self.venv = self._make_env()
        try:
            self._setup_run()
        except BaseException:
            self.venv.close()  # a bad setting or checkpoint: leave no env workers behind
            raise

    def _setup_run(self) -> None:
        c = self.config
        self._build()
        self.rng = np.random.default_rng(c["seed"])
        self.step = 0
        self.episodes = 0
        self.best_score = -float("inf")
        self.recent = deque(maxlen=self.log_cfg.window)  # (return, success) of the last episodes
        self.wall_offset = 0.0
        selection = SelectConfig.from_dict(c.get("select"))  # absent in the config.yaml of runs from before it
        self.validator = Validator(c, obs_keys_of(c), selection) if selection.rule == "validation" else None
        self.next_eval = 0  # validation: the step of the next evaluation (0: the starting policy)
        n = c["n_envs"]
        self.ep_return = np.zeros(n)
        self.ep_length = np.zeros(n, dtype=np.int64)
        self.ep_seed = [0] * n
        self.ep_actions: list[list[np.ndarray]] = [[] for _ in range(n)]
        # written on resume too: a resumed run may have been given a new total_steps
        atomic_write_text(self.run_dir / "config.yaml", dump_config(c))
        if self.resume:
            self._load_checkpoint()  # the log too
        else:
            self.log = TrainingLog(self.run_dir / "training_log.csv")
            obs, info = self.venv.reset(seed=c["seed"])
            self.ep_seed = [ri["episode_seed"] for ri in info["reset_info"]]
            self.obs = obs
        every = self.log_cfg.checkpoint_every
        self.next_ckpt = (self.step // every + 1) * every
        from torch.utils.tensorboard import SummaryWriter  # deferred: tensorboard is slow to import

        self.writer = SummaryWriter(log_dir=str(self.run_dir / "tb"), purge_step=self.step if self.resume else None)

    # --- checkpoints --------------------------------------------------------------------------
    def _state(self, full: bool = True) -> dict[str, Any]:
        state = {
            "format": "dgmrl_sumo.trainer/1",
            "config": self.config,
            **self._train_state(full),
            "step": self.step,
            "episodes": self.episodes,
            "best_score": self.best_score,
            "recent": list(self.recent),
            "wall_s": self.wall_offset + time.perf_counter() - self.t0,
            "rng": self.rng.bit_generator.state,
            "torch_rng": torch.get_rng_state(),
            "python_rng": random.getstate(),
            "numpy_global_rng": np.random.get_state(),
            "ep_return": self.ep_return.copy(),
            "ep_length": self.ep_length.copy(),
            "ep_seed": list(self.ep_seed),
            # tensors, not numpy: an empty numpy array pickles a `bytes` global that weights_only
            # loading refuses (a run that stops right after an episode ended has one)
            "ep_actions": [torch.from_numpy(np.array(a, dtype=np.float32).reshape(-1, ACTION_DIM)) for a in self.ep_actions],
            "log_rows": self.log.rows,
            "evaluations": list(self.validator.history) if self.validator else [],
            "next_eval": self.next_eval,
        }
        return state

    def save_checkpoint(self, name: str = "last.pt", include_buffer: bool = True) -> Path:
        """checkpoints/<name>, atomically; include_buffer=False leaves out what only resuming needs.
        last.pt gets a small last.json beside it (its step and wall time) for `campaign status`,
        which should not read a replay buffer of hundreds of MB to say where a run resumes."""
        path = self.ckpt_dir / name
        state = self._state(full=include_buffer)
        atomic_torch_save(state, path)
        if name == "last.pt":
            atomic_write_text(self.ckpt_dir / RESUME_POINT_FILE,
                              json.dumps({"step": state["step"], "wall_s": state["wall_s"]}))
        return path

    def _maybe_checkpoint(self) -> None:
        """last.pt every log.checkpoint_every env steps."""
        if self.step >= self.next_ckpt:
            self.save_checkpoint()
            self.next_ckpt += self.log_cfg.checkpoint_every

    def _load_checkpoint(self) -> None:
        path = self.ckpt_dir / "last.pt"
        if not path.is_file():
            raise UserInputError(f"{display(path)}: no checkpoint to resume from")
        ck = load_checkpoint(path)
        if ck.get("format") != "dgmrl_sumo.trainer/1" or self.RESUME_KEY not in ck:
            raise UserInputError(f"{display(path)}: not a resumable training checkpoint")
        if ck["config"].get("family") != self.config.get("family"):
            raise UserInputError(f"{display(path)}: a checkpoint of family {ck['config'].get('family')!r}, "
                                 f"this run is {self.config.get('family')!r}")
        self._load_train_state(ck)
        self.step, self.episodes, self.best_score = ck["step"], ck["episodes"], ck["best_score"]
        self.recent.extend(tuple(r) for r in ck["recent"])
        self.wall_offset = ck["wall_s"]
        self.rng.bit_generator.state = ck["rng"]
        torch.set_rng_state(ck["torch_rng"])
        random.setstate(ck["python_rng"])
        np.random.set_state(ck["numpy_global_rng"])
        self.ep_return, self.ep_length = ck["ep_return"], ck["ep_length"]
        self.ep_seed = list(ck["ep_seed"])
        self.ep_actions = [list(np.asarray(a, dtype=np.float32)) for a in ck["ep_actions"]]
        self.log = TrainingLog(self.run_dir / "training_log.csv", ck["log_rows"])
        if self.validator is not None:
            self.validator.history = [dict(r) for r in ck.get("evaluations", [])]
            self.next_eval = int(ck.get("next_eval", 0))
            self.validator.write(self.run_dir / EVALUATIONS_FILE)
        self.obs, _ = self.venv.replay(self.ep_seed, self.ep_actions)

    # --- per-step bookkeeping -------------------------------------------------------------------
    @staticmethod
    def final_observations(next_obs: dict, done: np.ndarray, infos: dict) -> dict:
        """next_obs with the rows of finished episodes replaced by their last observation."""
        real_next = {k: v.copy() for k, v in next_obs.items()}
        for i in np.flatnonzero(done):
            for k in real_next:
                real_next[k][i] = infos["final_obs"][i][k]
        return real_next

    def _record_step(self, actions: np.ndarray, rewards: np.ndarray, done: np.ndarray, infos: dict,
                     next_obs: dict, bar) -> None:
        """Counters, episode returns/lengths/actions, finished episodes, then obs <- next_obs."""
        n = self.config["n_envs"]
        self.step += n * self.sim_steps_per_decision
        self.ep_return += rewards
        self.ep_length += 1
        for i in range(n):
            self.ep_actions[i].append(actions[i])
        for i in np.flatnonzero(done):
            self._end_episode(i, infos["infos"][i], bar)
            self.ep_seed[i] = infos["infos"][i]["reset_info"]["episode_seed"]
        self.obs = next_obs
        if bar is not None:
            bar.update(n * self.sim_steps_per_decision)

    def learner_acts_from(self) -> int:
        """The env step from which actions come from the learner (not random warm-up)."""
        return 0

    def _window_is_the_learners(self) -> bool:
        """best.pt is judged only on a full window of episodes driven by the learner from their start
        (lengths and steps are simulation steps)."""
        window = self.recent.maxlen
        rows = self.log.rows[-window:]
        start, n = self.learner_acts_from(), self.config["n_envs"]
        # an episode of `length` steps ended at global step `step`; env steps count all n envs
        return len(rows) == window and all(r["step"] - r["length"] * n >= start for r in rows)

    def _end_episode(self, i: int, info: dict, bar) -> None:
        row = self._episode_row(i, info)
        self._log_episode(row, bar)
        self._maybe_save_best()
        self.ep_return[i] = 0.0
        self.ep_length[i] = 0
        self.ep_actions[i] = []

    def _episode_row(self, i: int, info: dict) -> dict:
        """Count the episode env i just ended into the window; its training_log.csv row."""
        self.episodes += 1
        success = bool(info.get("is_success", False))
        self.recent.append((float(self.ep_return[i]), success))
        return {
            "step": self.step, "episode": self.episodes, "return": round(float(self.ep_return[i]), 4),
            "success": int(success), WINDOW_SUCCESS_RATE: round(float(np.mean([s for _, s in self.recent])), 4),
            "length": int(info.get("episode_steps", self.ep_length[i])), "wall_s": round(self.wall_offset + time.perf_counter() - self.t0, 2),
            "collision": int(bool(info.get("collision", False))),
        }

    def _log_episode(self, row: dict, bar) -> None:
        """The row to training_log.csv, TensorBoard and the progress bar."""
        self.log.add(row)
        self.writer.add_scalar("episode/return", row["return"], self.step)
        self.writer.add_scalar(f"episode/{WINDOW_SUCCESS_RATE}", row[WINDOW_SUCCESS_RATE], self.step)
        self.writer.add_scalar("episode/length", row["length"], self.step)
        if bar is not None:
            bar.set_postfix({"ep": self.episodes, f"success{self.log_cfg.window}": f"{row[WINDOW_SUCCESS_RATE]:.2f}"})

    def _maybe_validate(self) -> None:
        """select.rule validation: evaluate the policy when an evaluation is due; best.pt follows the best."""
        if self.validator is None or self.step < self.next_eval:
            return
        row, is_best = self.validator.evaluate(self.agent, self.step)
        self.validator.write(self.run_dir / EVALUATIONS_FILE)
        self.writer.add_scalar("validation/success_rate", row["success_rate"], self.step)
        if is_best:
            self.best_score = row["success_rate"]
            self.save_checkpoint("best.pt", include_buffer=False)
        self.next_eval = self.validator.next_step(self.step + 1)

    def _maybe_save_best(self) -> None:
        """best.pt: the paper's rule, the best mean return over a full window of the learner's
        episodes; of equal windows the latest. The sparse return saturates (20 successes in 20
        episodes is the most a window can hold): keeping the first such window would pick a policy
        just after the warm-up and ignore everything learnt after it."""
        if self.validator is not None:
            return
        score = float(np.mean([r for r, _ in self.recent]))
        if self._window_is_the_learners() and score >= self.best_score:
            self.best_score = score
            self.save_checkpoint("best.pt", include_buffer=False)

    # --- the run ------------------------------------------------------------------------------
    def run(self, total_steps: int | None = None) -> dict[str, Any]:
        """Train to total_steps (default config total_steps), save last.pt, close; a summary dict."""
        self.t0 = time.perf_counter()
        self._setup()
        c = self.config
        total = int(total_steps if total_steps is not None else c["total_steps"])
        bar = tqdm(total=total, initial=min(self.step, total), desc=f"{c['method']} {c['scenario']}",
                   unit="step", disable=not self.progress, dynamic_ncols=True)
        try:
            self._maybe_validate()  # the starting policy is a candidate too
            self._loop(total, bar)
            if self.validator is not None and self.validator.history[-1]["step"] != self.step:
                self.next_eval = self.step  # and the final one
                self._maybe_validate()
            self.save_checkpoint()
        finally:
            bar.close()
            self.writer.close()
            self.venv.close()
        rate = float(np.mean([s for _, s in self.recent])) if self.recent else float("nan")
        return {"run_dir": str(self.run_dir), "steps": self.step, "episodes": self.episodes,
                WINDOW_SUCCESS_RATE: rate, "wall_s": self.wall_offset + time.perf_counter() - self.t0}
