"""The learner roofline of `make perf`: FLOPs, achieved rates and the sgemm beside them."""
import types

import pytest

from dgmrl_sumo.agents.sac_kl import SACKL
from dgmrl_sumo.perf import train as train_module
from dgmrl_sumo.perf.roofline import roofline


def test_roofline_reports_flops_rates_and_the_sgemm_beside_them():
    out = roofline(("sac_lstm",), calls=1, repeats=1, prior_members=1)
    row = out["methods"]["sac_lstm"]
    assert out["sgemm_gflops"] > 0 and row["update_gflop"] > 0 and row["update_ms"] > 0
    assert row["update_gflops_achieved"] == pytest.approx(row["update_gflop"] / row["update_ms"] * 1e3, rel=0.02)
    assert row["update_fraction_of_sgemm"] == pytest.approx(row["update_gflops_achieved"] / out["sgemm_gflops"], abs=2e-3)
    for part in ("prior_fit_step", "act_policy", "act_prior"):
        assert all(v > 0 for v in out[part].values())


@pytest.mark.slow
def test_bench_train_times_from_the_end_of_the_first_update(monkeypatch):
    """The first update is left out of both rates (with `compile: true` it compiles for seconds).
    bench-train reads a fake clock here: the first update takes 3 s of it, every reading 1 ms."""
    clock = {"now": 0.0}

    def perf_counter():
        clock["now"] += 1e-3
        return clock["now"]

    monkeypatch.setattr(train_module, "time", types.SimpleNamespace(perf_counter=perf_counter))
    original, calls = SACKL.update, []

    def slow_first(self, batch, **kwargs):
        calls.append(1)
        if len(calls) == 1:
            clock["now"] += 3.0
        return original(self, batch, **kwargs)

    monkeypatch.setattr(SACKL, "update", slow_first)
    out = train_module.bench_train("roundabout_easy", "sac_lstm", steps=6, warmup=40)  # a batch (32) in the buffer
    assert out["steps"] == 6 and out["compile"] is False and len(calls) >= 6
    assert out["updates_per_s"] == pytest.approx(1 / 1e-3)  # one reading apart; the 3 s update would give < 3/s
    assert out["timed"] == "from the end of the first update" and out["env_steps_per_s"] > 100  # with it: ~2
