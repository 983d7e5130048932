"""Fault injection for the campaign tests: kill -9 of one training run in the middle, or a hang.

The tests put this folder on PYTHONPATH, so every child process (campaign workers, Ray workers)
imports it at start-up. With DGMRL_TEST_KILL_METHOD set, the first trainer of that method to reach
DGMRL_TEST_KILL_AT env steps SIGKILLs its own process; the marker file makes it happen once. With
DGMRL_TEST_HANG_MARKER set, every trainer writes its pid there at its first env step and then
sleeps until it is killed.
"""
import os

if os.environ.get("DGMRL_TEST_KILL_METHOD"):
    import signal
    from pathlib import Path

    from dgmrl_sumo.training import base as train

    _original = train.BaseTrainer._maybe_checkpoint

    def _maybe_checkpoint(self):
        _original(self)
        marker = Path(os.environ["DGMRL_TEST_KILL_MARKER"])
        if (self.config["method"] == os.environ["DGMRL_TEST_KILL_METHOD"]
                and self.step >= int(os.environ["DGMRL_TEST_KILL_AT"]) and not marker.exists()):
            marker.write_text(str(self.step))
            os.kill(os.getpid(), signal.SIGKILL)

    train.BaseTrainer._maybe_checkpoint = _maybe_checkpoint

if os.environ.get("DGMRL_TEST_HANG_MARKER"):
    import time
    from pathlib import Path

    from dgmrl_sumo.training import base as train

    _unhung = train.BaseTrainer._maybe_checkpoint

    def _hang_after_checkpoint(self):
        _unhung(self)
        Path(os.environ["DGMRL_TEST_HANG_MARKER"]).write_text(str(os.getpid()))
        while True:
            time.sleep(1)

    train.BaseTrainer._maybe_checkpoint = _hang_after_checkpoint
