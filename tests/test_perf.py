"""The learner roofline of `make perf`: FLOPs, achieved rates and the sgemm beside them."""
import pytest


def test_roofline_reports_flops_rates_and_the_sgemm_beside_them():
    from dgmrl_sumo.perf.roofline import roofline

    out = roofline(("sac_lstm",), calls=1, repeats=1, prior_members=1)
    row = out["methods"]["sac_lstm"]
    assert out["sgemm_gflops"] > 0 and row["update_gflop"] > 0 and row["update_ms"] > 0
    assert row["update_gflops_achieved"] == pytest.approx(row["update_gflop"] / row["update_ms"] * 1e3, rel=0.02)
    assert row["update_fraction_of_sgemm"] == pytest.approx(row["update_gflops_achieved"] / out["sgemm_gflops"], abs=2e-3)
    for part in ("prior_fit_step", "act_policy", "act_prior"):
        assert all(v > 0 for v in out[part].values())


def test_bench_train_times_from_the_end_of_the_first_update(monkeypatch):
    """The first update is left out of both rates (with `compile: true` it compiles for seconds)."""
    import time

    from dgmrl_sumo.agents.sac_kl import SACKL
    from dgmrl_sumo.perf.train import bench_train

    original, calls = SACKL.update, []

    def slow_first(self, batch):
        calls.append(1)
        if len(calls) == 1:
            time.sleep(3.0)
        return original(self, batch)

    monkeypatch.setattr(SACKL, "update", slow_first)
    out = bench_train("roundabout_easy", "sac_lstm", steps=6, warmup=40)  # a batch (32) in the buffer
    assert out["steps"] == 6 and out["compile"] is False and len(calls) >= 6
    assert out["updates_per_s"] > 5.0  # with the 3 s update among them: at most len(calls) / 3 s, ~2
    assert out["timed"] == "from the end of the first update" and out["env_steps_per_s"] > 0
