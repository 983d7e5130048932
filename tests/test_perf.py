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
