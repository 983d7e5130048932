"""`plot`: a broken training log is skipped in one line and the other runs are drawn."""
from helpers.runs import fake_checkpoint_run

from dgmrl_sumo.report.plot import plot_curves


def test_plot_skips_a_broken_training_log_and_draws_the_rest(tmp_path, capsys):
    good, bad = fake_checkpoint_run(tmp_path / "runs", 0), fake_checkpoint_run(tmp_path / "runs", 1)
    (good / "training_log.csv").write_text("step,success_rate_20\n100,0.2\n200,0.5\n")
    (bad / "training_log.csv").write_text("\x00\x01garbage\n")
    written = plot_curves([tmp_path / "runs"], tmp_path / "results")
    assert [p.name for p in written] == ["curves_left_turn.png"]
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "seed1/training_log.csv: not a training log" in err[0]
