"""Learn when to override the expert prior: a Q-learned gate over lasting options (recipe screening, round 9)

    .venv/bin/python experiments/scripts/gate_prior.py train left_turn --name gate_k5 --options follow stop
    .venv/bin/python experiments/scripts/gate_prior.py resume runs/screen/gate_k5     # after a kill or a restart
    .venv/bin/python experiments/scripts/gate_prior.py evaluate runs/screen/gate_k5 --split val --seed 50 --episodes 150

Every `--hold` simulation steps of 0.1 s a gate picks one option and keeps it for that long:
`follow` (the scenario's committed prior drives, re-deciding every 0.1 s as it was trained to),
`stop` (target speed 0, lane kept) or `go` (full speed, lane kept). So the decision lasts, which the
rounds before found a one-step critic cannot value, while the prior keeps its 0.1 s reactions.

The gate is a double DQN on frozen features of the prior (each member's encoder output and the
mixture's mean and std): n-step targets over options, gamma per simulation step (gamma^hold per
option), epsilon-greedy exploration. Its last layer starts at zero and ties go to `follow`, so the
untrained gate is the prior itself. With `--heads K` K such gates learn side by side from the same
replay (each on batches of its own) and the prior is overridden only where all K choose the same
override. best.pt is chosen during training by the success of the greedy
gate on validation reset seeds 0..select-episodes-1 (every `--select-every` simulation steps and at
the end; ties to the later), as `select.rule: validation` does; `--select-seeds 0 200` validates on
two such blocks (reset seeds 200+ see the traffic of 0+ with other entry times, so both stay off
the decision episodes 50-199). The untrained gate is the prior, whose score on those episodes is
measured once at the start; `--keep-validated` keeps every validated gate as validated/step_N.pt,
which `evaluate --weights` takes. The run folder holds config.json,
evaluations.csv, progress.jsonl, best.pt and last.pt, written after every validation with all a run
needs to go on (gate, target, optimiser, replay, counters, random state): `resume` continues a
killed run from it exactly as if it had not stopped.

`evaluate` drives a run's best.pt greedily on a split (val or test) and prints one JSON line: success,
collisions, timeouts, and the share of decisions that overrode the prior; with `--against-prior`, also
the run's prior alone on the same episodes (`--against-prior FILE`: that prior instead, e.g. the
committed one for a run with --prior) and the exact McNemar p-value of the pairing. `trace` prints a
run's best.pt decision by decision (option, edge, position, speed) on chosen reset seeds. `q-spread`
prints, per run, the gate's value of each option on the expert's stopped, braking and cruising demo
states (data/<scenario>/demos_expert.npz, `make demos`): a gate that has learnt when to wait values
`stop` above `follow` where the expert stops.
"""
from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import numpy as np
import torch

from dgmrl_sumo.agents.common import atomic_torch_save, load_checkpoint
from dgmrl_sumo.agents.gate import Gate, NStepReplay, PriorFeatures, make_gate_q, update
from dgmrl_sumo.agents.prior import ExpertPrior
from dgmrl_sumo.core.errors import UserInputError, run_script
from dgmrl_sumo.core.files import atomic_write_text
from dgmrl_sumo.core.paths import CHECKPOINTS_DIR, PROJECT_ROOT
from dgmrl_sumo.envs.driving_env import DrivingEnv
from dgmrl_sumo.evaluation.evaluate import evaluate_prior
from dgmrl_sumo.evaluation.stats import mcnemar_exact_p
from dgmrl_sumo.scenarios.catalogue import load_catalogue


def validate(gate: Gate, scenario: str, seeds: list[int], split: str = "val", rows_out: list | None = None) -> dict:
    """The greedy gate on the split's episodes of these reset seeds: success, collisions, timeouts, override share."""
    env = DrivingEnv(scenario, split=split)
    rows = [gate.episode(env, s) for s in seeds]
    env.close()
    if rows_out is not None:
        rows_out.extend(rows)
    n_dec = sum(r["decisions"] for r in rows)
    return {"episodes": len(rows), "success": round(float(np.mean([r["success"] for r in rows])), 3),
            "collisions": sum(r["collision"] for r in rows), "timeouts": sum(r["timeout"] for r in rows),
            "override_share": round(sum(r["overrides"] for r in rows) / max(n_dec, 1), 3)}


def prior_path(config: dict) -> Path:
    """The prior a run gates: its --prior, else (and in runs from before --prior) the committed one."""
    return Path(config.get("prior") or CHECKPOINTS_DIR / config["scenario"] / "prior.pt")


def load_prior(config: dict) -> ExpertPrior:
    path = prior_path(config)
    if not path.is_file():
        raise UserInputError(f"{path}: no such prior for {config['scenario']}")
    return ExpertPrior.load(path)


def train(a: argparse.Namespace) -> None:
    run = PROJECT_ROOT / "runs" / "screen" / a.name
    if run.exists():
        raise UserInputError(f"{run}: already exists (choose another --name, or continue it: gate_prior.py resume {run})")
    if a.prior is not None and not Path(a.prior).is_file():
        raise UserInputError(f"--prior {a.prior}: no such file")
    run.mkdir(parents=True)
    config = {k: v for k, v in vars(a).items() if k != "func"}
    atomic_write_text(run / "config.json", json.dumps(config, indent=2) + "\n")
    training = GateTraining(run, config)
    training.start_logs()
    training.run()


def resume(a: argparse.Namespace) -> None:
    """Continue a run from its last.pt, with the config it started with; the logs lose what came after."""
    run = Path(a.run)
    last, config_path = run / "last.pt", run / "config.json"
    if not config_path.is_file():
        raise UserInputError(f"{config_path}: no such file (a gate_prior.py run folder holds config.json)")
    try:
        config = json.loads(config_path.read_text())
    except ValueError as exc:
        raise UserInputError(f"{config_path}: not valid JSON ({exc})") from None
    if not isinstance(config, dict):
        raise UserInputError(f"{config_path}: not a JSON object (not written by this gate_prior.py train)")
    needed = vars(build_parser().parse_args(["train", "scenario", "--name", "name"])).keys() - {"func"}
    missing = sorted(needed - config.keys())
    if missing:
        raise UserInputError(f"{config_path}: lacks {', '.join(missing)} (not written by this gate_prior.py train)")
    training = GateTraining(run, config)
    if last.is_file():
        state = load_checkpoint(last)
        if "training" not in state:
            raise UserInputError(f"{last}: holds no training state (written before gate runs could resume)")
        if state["training"]["done"]:
            raise UserInputError(f"{run}: already finished")
        training.load(state)
    else:  # stopped before its first checkpoint: nothing learnt yet, so start again in the folder
        training.start_logs()
    training.run()


def keep_rows_up_to(path: Path, sim_steps: int, read_steps) -> None:
    """Rewrite a log without the rows logged after `sim_steps` (those a resumed run does again)."""
    lines = path.read_text().splitlines(keepends=True) if path.is_file() else []
    atomic_write_text(path, "".join(line for line in lines if read_steps(line) <= sim_steps))


EVALUATION_COLUMNS = ("sim_steps", "updates", "success", "collisions", "timeouts", "override_share")


class GateTraining:
    """One gate run in its folder: a checkpoint (last.pt) after every validation, holding the gate,
    its target, the optimiser, the replay, the counters and the random state, so a resumed run goes
    on exactly as an uninterrupted one (episode i always has reset seed seed * 100003 + i)."""

    def __init__(self, run: Path, config: dict) -> None:
        a = self.a = argparse.Namespace(**config)
        self.run_dir, self.config = run, config
        self.rng = np.random.default_rng(a.seed)
        torch.manual_seed(a.seed)
        self.features = PriorFeatures(load_prior(config))
        self.max_episode = load_catalogue()[a.scenario].max_steps
        max_steps = self.max_episode if a.time_aware else None
        in_dim = self.features.dim + (2 if a.time_aware else 0)
        self.q, self.target = (make_gate_q(in_dim, len(a.options), a.heads) for _ in range(2))
        self.target.load_state_dict(self.q.state_dict())
        self.opt = torch.optim.Adam(self.q.parameters(), lr=a.lr)
        self.gate = Gate(self.features, self.q, a.options, a.hold, a.gamma, max_steps, a.override_cost)
        self.replay = NStepReplay(a.buffer, in_dim, a.gamma, a.n_step)
        self.counters = {"sim_steps": 0, "updates": 0, "episode": 0, "next_eval": a.select_every, "best": -1.0,
                         "wall_s": 0.0, "done": False, "validated": False}
        self.recent: list[dict] = []

    def start_logs(self) -> None:
        atomic_write_text(self.run_dir / "evaluations.csv", ",".join(EVALUATION_COLUMNS) + "\n")
        atomic_write_text(self.run_dir / "progress.jsonl", "")

    def state_dict(self) -> dict:
        return {"q": self.q.state_dict(), "sim_steps": self.counters["sim_steps"], "config": self.config,
                "training": {**self.counters, "target": self.target.state_dict(), "opt": self.opt.state_dict(),
                             "replay": self.replay.state_dict(), "recent": self.recent,
                             "numpy_rng": self.rng.bit_generator.state, "torch_rng": torch.get_rng_state()}}

    def load(self, state: dict) -> None:
        t = state["training"]
        self.q.load_state_dict(state["q"])
        self.target.load_state_dict(t["target"])
        self.opt.load_state_dict(t["opt"])
        self.replay.load_state_dict(t["replay"])
        self.recent = t["recent"]
        self.rng.bit_generator.state = t["numpy_rng"]
        torch.set_rng_state(t["torch_rng"])
        self.counters = {k: t[k] for k in self.counters}
        steps = self.counters["sim_steps"]
        keep_rows_up_to(self.run_dir / "evaluations.csv", steps,
                        lambda line: -1 if line.startswith("sim_steps") else int(line.split(",")[0]))
        keep_rows_up_to(self.run_dir / "progress.jsonl", steps, lambda line: json.loads(line)["sim_steps"])

    def validate_and_checkpoint(self) -> None:
        c = self.counters
        res = validate(self.gate, self.a.scenario, selection_seeds(self.config))
        with (self.run_dir / "evaluations.csv").open("a", newline="") as f:
            csv.writer(f).writerow([c["sim_steps"], c["updates"], res["success"], res["collisions"], res["timeouts"],
                                    res["override_share"]])
        gate_weights = {"q": self.q.state_dict(), "sim_steps": c["sim_steps"], "config": self.config}
        if self.config.get("keep_validated"):
            (self.run_dir / "validated").mkdir(exist_ok=True)
            atomic_torch_save(gate_weights, self.run_dir / "validated" / f"step_{c['sim_steps']}.pt")
        if res["success"] >= c["best"]:  # ties to the later
            c["best"] = res["success"]
            atomic_torch_save(gate_weights, self.run_dir / "best.pt")
        print(json.dumps({"validation": res, "sim_steps": c["sim_steps"]}), flush=True)
        c["validated"] = True
        c["done"] = c["sim_steps"] + self.max_episode > self.a.steps
        c["wall_s"] = round(time.time() - self.t0, 1)
        atomic_torch_save(self.state_dict(), self.run_dir / "last.pt")

    def run(self) -> None:
        a, c = self.a, self.counters
        self.t0 = time.time() - c["wall_s"]
        if not c["validated"]:  # the untrained gate, the prior itself, is a candidate too
            self.validate_and_checkpoint()
        env = DrivingEnv(a.scenario, split="train")
        log = (self.run_dir / "progress.jsonl").open("a")
        while not c["done"]:  # an episode never runs past the budget
            epsilon = a.warmup_epsilon if c["sim_steps"] < a.warmup else a.epsilon
            record: list = []
            res = self.gate.episode(env, a.seed * 100_003 + c["episode"], epsilon, self.rng, record)
            self.replay.add_episode(record)
            c["episode"] += 1
            c["sim_steps"] += res["steps"]
            losses = []
            if c["sim_steps"] >= a.warmup:
                for _ in range(int(round(a.updates_per_decision * len(record)))):
                    batches = [self.replay.sample(a.batch, self.rng) for _ in self.q.members()]
                    losses.append(update(self.q, self.target, self.opt, batches))
                    c["updates"] += 1
            self.recent = (self.recent + [res])[-20:]
            log.write(json.dumps({"episode": c["episode"], "sim_steps": c["sim_steps"], "updates": c["updates"], **res,
                                  "loss": round(float(np.mean(losses)), 5) if losses else None,
                                  "success_last20": round(float(np.mean([r["success"] for r in self.recent])), 3),
                                  "wall_s": round(time.time() - self.t0, 1)}) + "\n")
            log.flush()
            if c["sim_steps"] >= c["next_eval"] or c["sim_steps"] + self.max_episode > a.steps:
                env.close()
                c["next_eval"] += a.select_every  # before the checkpoint, which must hold it
                self.validate_and_checkpoint()
                env = DrivingEnv(a.scenario, split="train")
        env.close()
        log.close()
        print(json.dumps({"done": True, "sim_steps": c["sim_steps"], "updates": c["updates"], "episodes": c["episode"],
                          "wall_s": round(time.time() - self.t0, 1), "best_val": c["best"]}), flush=True)


def selection_seeds(config: dict) -> list[int]:
    """The validation reset seeds that choose best.pt: --select-episodes from each of --select-seeds
    (runs from before --select-seeds: 0 on)."""
    n = config["select_episodes"]
    return [start + i for start in config.get("select_seeds", [0]) for i in range(n)]


def load_gate(run: str, weights: str = "best.pt") -> tuple[Gate, dict]:
    """A run folder's best.pt (or another of its gate files, e.g. validated/step_N.pt) as a greedy
    gate, with the run's training config."""
    path = Path(run) / weights
    if not path.is_file():
        raise UserInputError(f"{path}: no such file (a gate_prior.py run folder holds best.pt)")
    ck = load_checkpoint(path)
    cfg = {**ck["config"], "best_sim_steps": ck["sim_steps"]}
    features = PriorFeatures(load_prior(cfg))
    time_aware = cfg.get("time_aware", False)
    q = make_gate_q(features.dim + (2 if time_aware else 0), len(cfg["options"]), cfg.get("heads", 1))
    q.load_state_dict(ck["q"])
    max_steps = load_catalogue()[cfg["scenario"]].max_steps if time_aware else None
    return Gate(features, q.eval(), cfg["options"], cfg["hold"], cfg["gamma"], max_steps), cfg


def trace(a: argparse.Namespace) -> None:
    """One JSON line per decision: the option held, where the ego is and how fast, then the episode's end."""
    gate, cfg = load_gate(a.run)
    env = DrivingEnv(cfg["scenario"], split=a.split)

    def show(steps: int, option: str, env: DrivingEnv) -> None:
        print(json.dumps({"step": steps, "option": option, **env.ego_summary()}))

    for seed in a.seeds:
        print(json.dumps({"seed": seed, **gate.episode(env, seed, on_decision=show)}))
    env.close()


def option_values(gate: Gate, obs) -> np.ndarray:
    """The gate's Q of every option (columns, in the run's order) on a batch of observations."""
    if gate.max_steps is not None:
        raise UserInputError("q-spread: a time-aware gate's input holds the episode's clock, which demo states lack")
    _, feat = gate.features.batch(obs)
    with torch.no_grad():
        return gate.q.values(torch.from_numpy(feat)).numpy()


def q_spread(a: argparse.Namespace) -> None:
    """Per run, on the expert's stopped, braking and cruising demo states: the mean Q of each option,
    its mean advantage over `follow`, and how often each option is the greedy one."""
    from imitation_gap import state_kinds  # experiments/scripts, beside this file

    from dgmrl_sumo.buffers.demos import load_demos
    from dgmrl_sumo.training.prior_pipeline import demos_path

    data: dict[str, dict] = {}
    for text in a.runs:
        gate, cfg = load_gate(text)
        scenario = cfg["scenario"]
        if scenario not in data:
            path = demos_path(scenario)
            if not path.is_file():
                raise UserInputError(f"{path}: no demonstrations (make demos SCEN={scenario})")
            data[scenario] = load_demos(path)
        row = {"run": text, "best_sim_steps": cfg["best_sim_steps"], "options": gate.options}
        for kind, idx in state_kinds(data[scenario]).items():
            if len(idx) == 0:
                continue
            q = option_values(gate, {k: data[scenario][k][idx] for k in gate.features.prior.obs_keys})
            q = q.astype(np.float64)
            greedy = q.argmax(1)  # ties to follow, as the gate drives
            row[kind] = {"states": len(idx), "q": q.mean(0).round(4).tolist(),
                         "advantage_over_follow": (q[:, 1:] - q[:, :1]).mean(0).round(4).tolist(),
                         "greedy_share": [round(float((greedy == i).mean()), 3) for i in range(len(gate.options))]}
        print(json.dumps(row))


def evaluate(a: argparse.Namespace) -> None:
    gate, cfg = load_gate(a.run, a.weights)
    baseline = None
    if a.against_prior is not None:
        baseline = Path(a.against_prior) if a.against_prior else prior_path(cfg)
        if not baseline.is_file():
            raise UserInputError(f"--against-prior {baseline}: no such file")
    rows: list[dict] = []
    res = validate(gate, cfg["scenario"], list(range(a.seed, a.seed + a.episodes)), a.split, rows)
    if a.out:
        with open(a.out, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    out = {"run": a.run, "weights": a.weights, "best_sim_steps": cfg["best_sim_steps"], "split": a.split,
           "seed": a.seed, **res}
    if baseline is not None:  # a prior alone on the same episodes, from (or into) the evaluation store
        prior = evaluate_prior(baseline, cfg["scenario"], a.episodes,
                               workers=1, progress=False, split=a.split, seed=a.seed)
        base = {r.seed: bool(r.success) for r in prior}
        wins = sum(r["success"] and not base[r["seed"]] for r in rows)
        losses = sum(base[r["seed"]] and not r["success"] for r in rows)
        out.update(prior=str(baseline), prior_success=round(float(np.mean(list(base.values()))), 3),
                   gate_only=wins, prior_only=losses, mcnemar_p=round(mcnemar_exact_p(wins, losses), 4))
    print(json.dumps(out))


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="train a gate (runs/screen/NAME)")
    t.add_argument("scenario")
    t.add_argument("--name", required=True)
    t.add_argument("--options", nargs="+", default=["follow", "stop"], choices=("follow", "stop", "go"))
    t.add_argument("--hold", type=int, default=5, help="simulation steps of 0.1 s per decision")
    t.add_argument("--steps", type=int, default=50_000, help="training simulation steps at most (no episode is started that could overrun them)")
    t.add_argument("--warmup", type=int, default=5_000, help="simulation steps before the first update")
    t.add_argument("--warmup-epsilon", type=float, default=0.3)
    t.add_argument("--epsilon", type=float, default=0.1)
    t.add_argument("--gamma", type=float, default=0.99, help="per simulation step")
    t.add_argument("--n-step", type=int, default=4, help="options per target")
    t.add_argument("--lr", type=float, default=3e-4)
    t.add_argument("--batch", type=int, default=64)
    t.add_argument("--buffer", type=int, default=20_000, help="decisions kept")
    t.add_argument("--updates-per-decision", type=float, default=2.0)
    t.add_argument("--select-every", type=int, default=10_000, help="simulation steps between validations")
    t.add_argument("--select-episodes", type=int, default=50, help="validation episodes per --select-seeds start")
    t.add_argument("--select-seeds", type=int, nargs="+", default=[0], metavar="START",
                   help="first reset seeds of the validation blocks that choose best.pt (e.g. 0 200: two blocks)")
    t.add_argument("--keep-validated", action="store_true",
                   help="also keep every validated gate as validated/step_N.pt (as best.pt; for the record)")
    t.add_argument("--time-aware", action="store_true",
                   help="the gate also sees the share of the episode left and its run of overrides; a timeout is terminal")
    t.add_argument("--override-cost", type=float, default=0.0,
                   help="subtracted from the learned reward of every decision that overrides the prior")
    t.add_argument("--heads", type=int, default=1,
                   help="gates learnt side by side; with more than one the prior is overridden only where all agree")
    t.add_argument("--prior", default=None, metavar="FILE",
                   help="the prior.pt to gate (default: the scenario's committed checkpoints/<scenario>/prior.pt)")
    t.add_argument("--seed", type=int, default=0)
    t.set_defaults(func=train)
    c = sub.add_parser("resume", help="continue a killed run from its last.pt, with the config it started with")
    c.add_argument("run")
    c.set_defaults(func=resume)
    e = sub.add_parser("evaluate", help="drive a run's best.pt greedily")
    e.add_argument("run")
    e.add_argument("--split", choices=("val", "test"), default="val")
    e.add_argument("--seed", type=int, default=50, help="first reset seed")
    e.add_argument("--episodes", type=int, default=150)
    e.add_argument("--out", default=None, help="also write one CSV row per episode here")
    e.add_argument("--weights", default="best.pt", help="the gate file in the run folder (e.g. validated/step_N.pt)")
    e.add_argument("--against-prior", nargs="?", const="", default=None, metavar="FILE",
                   help="pair every episode with a prior alone on it (exact McNemar): the run's own, or FILE")
    e.set_defaults(func=evaluate)
    r = sub.add_parser("trace", help="print a run's best.pt decision by decision on chosen episodes")
    r.add_argument("run")
    r.add_argument("--split", choices=("val", "test"), default="val")
    r.add_argument("--seeds", type=int, nargs="+", default=[0], help="reset seeds")
    r.set_defaults(func=trace)
    s = sub.add_parser("q-spread", help="the gates' option values on the expert's stopped and cruising demo states")
    s.add_argument("runs", nargs="+")
    s.set_defaults(func=q_spread)
    return p


def main() -> None:
    a = build_parser().parse_args()
    torch.set_num_threads(1)
    if a.command == "train":
        if a.options[0] != "follow" or len(set(a.options)) != len(a.options):
            raise UserInputError("--options: must start with follow and name each option once")
        if a.scenario not in load_catalogue():
            raise UserInputError(f"scenario: unknown value {a.scenario!r}")
        if a.hold < 1 or a.n_step < 1 or a.steps < 1 or a.heads < 1 or a.select_episodes < 1:
            raise UserInputError("--hold, --n-step, --steps, --heads and --select-episodes: must be >= 1")
        if min(a.select_seeds) < 0:
            raise UserInputError("--select-seeds: reset seeds must be >= 0")
        if not 0 <= a.override_cost < float("inf"):  # NaN fails this too
            raise UserInputError(f"--override-cost: must be a finite number >= 0, not {a.override_cost}")
    a.func(a)


if __name__ == "__main__":
    run_script(main, __file__)
