"""`gpu-check`: the CUDA path end to end on a GPU machine, one JSON of the card, the figures and pass/fail.

Each step is one of this package's own commands (or pytest on the CUDA-marked tests) in a child
process with its device set, so the GPU runs exactly the code the CPU runs; `--device cpu` runs the
same steps here (with `--quick`: tiny networks and few steps, how the test suite checks the check).
Nothing is installed or downloaded: a GPU machine may reach no package registry. The steps share
one time budget; a step that would run past it fails, and the report is written all the same.
"""
from __future__ import annotations

import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from dgmrl_sumo.campaign.spec import load_campaign
from dgmrl_sumo.core.files import atomic_write_text, check_writable
from dgmrl_sumo.core.paths import CHECKPOINTS_DIR, PROJECT_ROOT, display
from dgmrl_sumo.training.resume_point import read_resume_point

DEFAULT_OUT = PROJECT_ROOT / "results" / "gpu_check.json"
NO_CUDA = "no CUDA device"
SCENARIO = "left_turn"
RUN_STEPS = 200_000  # one run of the paper's protocol
TAIL = 2000  # characters of a failed step's output kept in the report


@dataclass(frozen=True)
class Plan:
    """How big each step is."""

    bench_steps: int  # bench-train's timed env steps
    train_steps: int  # the short training; it stops at half of them and resumes
    warmup: int  # sac.warmup_steps of the short training
    sets: tuple[str, ...] = ()  # --set overrides of bench-train and the training
    roofline: tuple[str, ...] = ()  # options of roofline


FULL = Plan(bench_steps=300, train_steps=400, warmup=100)
QUICK = Plan(bench_steps=4, train_steps=60, warmup=20,
             sets=("encoder.cnn_channels=[4,8,8,8]", "encoder.image_dim=16", "encoder.graph_hidden=8",
                   "encoder.attention_heads=2", "sac.hidden=[32,32]", "sac.batch_size=8", "sac.buffer_size=1000",
                   "prior.members=1", "prior.encoder.cnn_channels=[4,8,8,8]", "prior.encoder.image_dim=16",
                   "prior.encoder.graph_hidden=8", "prior.encoder.attention_heads=2", "prior.hidden=[16]",
                   "env.max_steps=60", "torch_threads=1"),
             roofline=("--methods", "sac_lstm", "--calls", "1", "--repeats", "1", "--prior-members", "1",
                       "--batch-size", "8"))


def card(device: str) -> dict[str, Any]:
    """What the check ran on."""
    out: dict[str, Any] = {"torch": torch.__version__, "torch_cuda": torch.version.cuda,
                           "python": platform.python_version(), "cpus": len(os.sched_getaffinity(0))}
    if device == "cuda":
        props = torch.cuda.get_device_properties(0)
        out.update(name=props.name, memory_gib=round(props.total_memory / 2**30, 1),
                   capability=f"{props.major}.{props.minor}", multiprocessors=props.multi_processor_count,
                   cudnn=torch.backends.cudnn.version(), devices=torch.cuda.device_count())
    else:
        out["name"] = platform.processor() or platform.machine()
    return out


class Clock:
    """The check's time budget, shared by its steps."""

    def __init__(self, budget_s: float):
        self.deadline = time.monotonic() + budget_s

    def left(self) -> float:
        return self.deadline - time.monotonic()


def _run(argv: list[str], clock: Clock, env: dict | None = None) -> tuple[dict[str, Any], str]:
    """Run a child process within the budget: ({ok, wall_s[, error]}, its stdout)."""
    left = clock.left()
    if left < 5:
        return {"ok": False, "wall_s": 0.0, "error": "not run: the time budget is spent"}, ""
    start = time.monotonic()
    try:
        done = subprocess.run(argv, cwd=PROJECT_ROOT, capture_output=True, text=True, timeout=left,
                              env={**os.environ, **(env or {})})
    except subprocess.TimeoutExpired:
        return {"ok": False, "wall_s": round(time.monotonic() - start, 1),
                "error": f"stopped at the end of the time budget ({' '.join(argv[1:4])} ...)"}, ""
    result: dict[str, Any] = {"ok": done.returncode == 0, "wall_s": round(time.monotonic() - start, 1)}
    if done.returncode != 0:
        result["error"] = f"exit code {done.returncode}: {(done.stdout + done.stderr)[-TAIL:]}"
    return result, done.stdout


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "dgmrl_sumo", *args]


def _last_json(stdout: str) -> dict | None:
    for line in reversed(stdout.splitlines()):
        try:
            value = json.loads(line)
        except ValueError:
            continue
        if isinstance(value, dict):
            return value
    return None


def _json_step(argv: list[str], clock: Clock) -> dict[str, Any]:
    """A command printing one JSON object: its result with the object under "result"."""
    result, stdout = _run(argv, clock)
    if result["ok"]:
        result["result"] = _last_json(stdout)
        if result["result"] is None:
            result.update(ok=False, error=f"no JSON in the output: {stdout[-TAIL:]}")
    return result


def cuda_tests(device: str, clock: Clock) -> dict[str, Any]:
    """pytest -m cuda on tests/, on `device` (DGMRL_TEST_DEVICE tells the tests which). A test file
    that cannot be imported there (a package the GPU machine lacks) is counted, not fatal."""
    tests = PROJECT_ROOT / "tests"
    if not tests.is_dir():
        return {"ok": False, "wall_s": 0.0, "error": f"no {display(tests)} folder: run the check in a checkout"}
    result, stdout = _run([sys.executable, "-m", "pytest", "-m", "cuda", "-p", "no:cacheprovider", "-o", "addopts=",
                           "-q", "--continue-on-collection-errors", str(tests)],
                          clock, env={"DGMRL_TEST_DEVICE": device})
    counts = {("error" if word == "errors" else word): int(n)
              for n, word in re.findall(r"(\d+) (passed|failed|skipped|errors?)\b", stdout)}
    result.update(counts)
    ran = counts.get("passed", 0) > 0 and not counts.get("failed")
    if not result["ok"] and ran and counts.get("error"):  # other test files did not import here; these ran
        result.update(ok=True, note=result.pop("error"))
    if result["ok"] and not ran:
        result.update(ok=False, error="no CUDA-marked test ran")
    return result


def _log_rows(run_dir: Path) -> list[list[str]]:
    """training_log.csv without its wall-time column."""
    lines = (run_dir / "training_log.csv").read_text().splitlines()
    wall = lines[0].split(",").index("wall_s")
    return [[c for i, c in enumerate(line.split(",")) if i != wall] for line in lines]


def training(device: str, plan: Plan, clock: Clock) -> dict[str, Any]:
    """A short DGMRL training on `device` (the committed prior), and the same stopped half-way and
    resumed: both must reach the last step; `resume_exact` says whether their logs agree row for row."""
    n = plan.train_steps
    sets = [*plan.sets, f"log.checkpoint_every={n // 2}", f"sac.warmup_steps={plan.warmup}"]
    prior = CHECKPOINTS_DIR / SCENARIO / "prior.pt"
    if not prior.is_file():
        return {"ok": False, "wall_s": 0.0, "error": f"{display(prior)} is missing (the committed prior)"}
    with tempfile.TemporaryDirectory(prefix="dgmrl_gpu_check_") as tmp:
        whole, resumed = Path(tmp) / "whole", Path(tmp) / "resumed"

        def train(out: Path, steps: int, resume: bool = False) -> tuple[dict, str]:
            if not resume:
                out.mkdir()
                shutil.copyfile(prior, out / "prior.pt")  # no demonstrations to record, no prior to fit
            argv = _cli("train", "--algo", "dgmrl", "--scenario", SCENARIO, "--seed", "0", "--device", device,
                        "--steps", str(steps), "--out", str(out), "--quiet",
                        *(["--resume"] if resume else [a for s in sets for a in ("--set", s)]))
            return _run(argv, clock)

        steps: dict[str, dict] = {}
        for name, out, count, resume in (("whole", whole, n, False), ("first_half", resumed, n // 2, False),
                                         ("resume", resumed, n, True)):
            steps[name], _ = train(out, count, resume)
            if not steps[name]["ok"]:
                return {"ok": False, "wall_s": round(sum(s["wall_s"] for s in steps.values()), 1),
                        "error": f"{name}: {steps[name]['error']}", "runs": steps}
        ends = [read_resume_point(d) for d in (whole, resumed)]
        result: dict[str, Any] = {"ok": all(e is not None and e[0] == n for e in ends),
                                  "wall_s": round(sum(s["wall_s"] for s in steps.values()), 1), "steps": n,
                                  "resume_exact": _log_rows(whole) == _log_rows(resumed), "runs": steps}
        if ends[0] is not None:
            result["env_steps_per_s"] = round(n / ends[0][1], 2)  # the whole run, start-up of the trainer included
        if not result["ok"]:
            result["error"] = f"last.pt of the runs at steps {[e and e[0] for e in ends]}, not {n}"
    return result


def projection(speeds: dict[str, float]) -> dict[str, Any]:
    """Wall time of one 200k-step DGMRL run and of all of paper.yaml, one run at a time on this device,
    at the measured env steps/s (a method not measured at DGMRL's, the slowest)."""
    paper = load_campaign("paper")
    seconds = sum(run.steps / speeds.get(run.method, speeds["dgmrl"]) for run in paper.runs)
    return {"dgmrl_200k_run_h": round(RUN_STEPS / speeds["dgmrl"] / 3600, 2),
            "paper_runs": len(paper.runs), "paper_env_steps": sum(r.steps for r in paper.runs),
            "paper_one_at_a_time_h": round(seconds / 3600, 1),
            "basis": f"bench-train env steps/s of {', '.join(sorted(speeds))}; other methods at DGMRL's"}


def gpu_check(device: str = "cuda", quick: bool = False, budget_s: float = 450) -> dict[str, Any]:
    """The whole check; "status" is "pass", "fail" or NO_CUDA (then nothing ran)."""
    started = time.monotonic()
    report: dict[str, Any] = {"check": "gpu-check", "device": device, "quick": quick,
                              "when": time.strftime("%Y-%m-%d %H:%M:%S %Z")}
    if device == "cuda" and not torch.cuda.is_available():
        build = f"CUDA {torch.version.cuda}" if torch.version.cuda else "a CPU-only build"
        return {**report, "status": NO_CUDA, "pass": None, "card": card("cpu"),
                "note": f"torch {torch.__version__} ({build}) sees no GPU: nothing was run"}
    plan, clock = (QUICK if quick else FULL), Clock(budget_s)
    report["card"] = card(device)
    steps: dict[str, dict] = {}

    def step(name: str, run) -> None:
        print(f"gpu-check: {name} ...", flush=True)
        steps[name] = run()
        print(f"gpu-check: {name}: {'ok' if steps[name]['ok'] else 'FAILED'} ({steps[name]['wall_s']} s)", flush=True)

    sets = [a for s in plan.sets for a in ("--set", s)]
    step("cuda_tests", lambda: cuda_tests(device, clock))
    for algo in ("dgmrl", "eprl"):
        step(f"bench_train_{algo}", lambda algo=algo: _json_step(
            _cli("bench-train", "--algo", algo, "--device", device, "--steps", str(plan.bench_steps), *sets), clock))
    step("roofline", lambda: _json_step(_cli("roofline", "--device", device, *plan.roofline), clock))
    step("train_and_resume", lambda: training(device, plan, clock))
    report["steps"] = steps
    speeds = {algo: steps[f"bench_train_{algo}"]["result"]["env_steps_per_s"] for algo in ("dgmrl", "eprl")
              if steps[f"bench_train_{algo}"]["ok"]}
    report["figures"] = {f"{algo}_env_steps_per_s": speed for algo, speed in speeds.items()}
    if steps["roofline"]["ok"]:
        roof = steps["roofline"]["result"]
        report["figures"]["sgemm_gflops"] = roof["sgemm_gflops"]
        report["figures"]["update_ms"] = {m: row["update_ms"] for m, row in roof["methods"].items()}
    if "env_steps_per_s" in steps["train_and_resume"]:
        report["figures"]["dgmrl_training_env_steps_per_s"] = steps["train_and_resume"]["env_steps_per_s"]
    if "dgmrl" in speeds:
        report["projection"] = projection(speeds)
    report["pass"] = all(s["ok"] for s in steps.values())
    report["status"] = "pass" if report["pass"] else "fail"
    report["wall_s"] = round(time.monotonic() - started, 1)
    return report


def main_gpu_check(args) -> int:
    out = check_writable(args.out or DEFAULT_OUT, "--out")
    report = gpu_check(args.device, quick=args.quick, budget_s=args.budget)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, json.dumps(report, indent=1) + "\n")
    failed = [name for name, s in report.get("steps", {}).items() if not s["ok"]]
    verdict = report["status"] + (f" ({', '.join(failed)} failed)" if failed else "")
    print(f"gpu-check: {verdict}; wrote {display(out)}")
    return 1 if report["status"] == "fail" else 0
