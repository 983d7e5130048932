"""`gpu-check` (issue 30): its report without CUDA, and every step of it run here on the CPU (the
same commands the GPU runs, the device aside), quick: tiny networks and few steps."""
import json
import sys

import pytest
import torch

from dgmrl_sumo.cli import main
from dgmrl_sumo.perf import gpu_check

STEPS = ("cuda_tests", "bench_train_dgmrl", "bench_train_eprl", "roofline", "train_and_resume")


def test_without_cuda_it_says_so_and_exits_0(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    out = tmp_path / "results" / "gpu_check.json"
    assert main(["gpu-check", "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    assert (report["status"], report["pass"], report["device"]) == (gpu_check.NO_CUDA, None, "cuda")
    assert "steps" not in report and report["card"]["torch"] == torch.__version__
    assert "no CUDA device" in capsys.readouterr().out


def test_a_step_that_fails_or_finds_no_time_is_reported_as_failed():
    failed = gpu_check._json_step([sys.executable, "-c", "import sys; print('boom'); sys.exit(3)"], gpu_check.Clock(60))
    assert not failed["ok"] and failed["error"].startswith("exit code 3") and "boom" in failed["error"]
    silent = gpu_check._json_step([sys.executable, "-c", "print('no json')"], gpu_check.Clock(60))
    assert not silent["ok"] and "no JSON" in silent["error"]
    late = gpu_check._json_step([sys.executable, "-c", "pass"], gpu_check.Clock(0))
    assert not late["ok"] and "time budget" in late["error"]


def test_bad_out_is_one_line_exit_2(tmp_path, capsys):
    assert main(["gpu-check", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("--out") and "is a folder" in err


@pytest.mark.slow
def test_every_step_runs_on_the_cpu(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("DGMRL_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "gpu_check.json"
    assert main(["gpu-check", "--device", "cpu", "--quick", "--out", str(out)]) == 0, out.read_text()
    report = json.loads(out.read_text())
    assert report["status"] == "pass" and report["pass"] is True and report["device"] == "cpu"
    steps = report["steps"]
    assert set(steps) == set(STEPS) and all(s["ok"] for s in steps.values()), steps
    assert steps["cuda_tests"]["passed"] >= 3 and not steps["cuda_tests"].get("failed")
    assert {steps[f"bench_train_{a}"]["result"]["device"] for a in ("dgmrl", "eprl")} == {"cpu"}
    assert steps["roofline"]["result"]["device"] == "cpu"
    train = steps["train_and_resume"]
    assert train["steps"] == gpu_check.QUICK.train_steps and train["resume_exact"] is True  # exact on the CPU
    figures = report["figures"]
    assert all(figures[k] > 0 for k in ("dgmrl_env_steps_per_s", "eprl_env_steps_per_s", "sgemm_gflops",
                                        "dgmrl_training_env_steps_per_s"))
    projection = report["projection"]
    assert projection["paper_runs"] == 130 and projection["paper_env_steps"] == 130 * 200_000
    assert projection["dgmrl_200k_run_h"] == pytest.approx(200_000 / figures["dgmrl_env_steps_per_s"] / 3600, abs=0.01)
    assert "gpu-check: pass" in capsys.readouterr().out
