"""Fault injection for the campaign tests: kill -9 of one training run in the middle, or a hang.

The tests put this folder on PYTHONPATH, so every child process (campaign workers, Ray workers)
imports it at start-up. With DGMRL_TEST_KILL_METHOD set, the first trainer of that method to reach
DGMRL_TEST_KILL_AT env steps SIGKILLs its own process; the marker file makes it happen once. With
DGMRL_TEST_HANG_MARKER set, every trainer writes its pid there at its first env step and then
sleeps until it is killed.

For the Ray cluster tests: with DGMRL_TEST_TRACE set, every trainer appends a JSON line to that
file when it starts (run folder, pid, Ray node id, the step it starts or resumes from) and when it
stops at the gate. The gate: a trainer whose run folder contains DGMRL_TEST_GATE_MATCH waits, at
its first step from DGMRL_TEST_GATE_AT on, while the file DGMRL_TEST_GATE exists. A trainer whose
run folder contains DGMRL_TEST_DIE_MATCH SIGKILLs its own process at its first step, every try.

With DGMRL_TEST_INIT_MARKER set (a folder), every episode worker (rollout.episodes) touches a file
named by its pid there when its initializer starts, and takes 3 s longer to start.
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

if os.environ.get("DGMRL_TEST_TRACE") or os.environ.get("DGMRL_TEST_DIE_MATCH"):
    import json
    import signal
    import sys
    import time
    from pathlib import Path

    from dgmrl_sumo.training import base as train

    def _trace(trainer, event: str) -> None:
        if not os.environ.get("DGMRL_TEST_TRACE"):
            return
        ray = sys.modules.get("ray")
        node = ray.get_runtime_context().get_node_id() if ray is not None and ray.is_initialized() else None
        line = {"event": event, "run": str(trainer.run_dir), "pid": os.getpid(), "node": node, "step": trainer.step}
        with open(os.environ["DGMRL_TEST_TRACE"], "a") as fh:
            fh.write(json.dumps(line) + "\n")

    _plain_setup, _plain_checkpoint = train.BaseTrainer._setup, train.BaseTrainer._maybe_checkpoint

    def _traced_setup(self):
        _plain_setup(self)
        _trace(self, "start")

    def _gated_checkpoint(self):
        _plain_checkpoint(self)
        run = str(self.run_dir)
        if os.environ.get("DGMRL_TEST_DIE_MATCH", "\0") in run:
            os.kill(os.getpid(), signal.SIGKILL)
        gate = os.environ.get("DGMRL_TEST_GATE")
        if (gate and os.environ.get("DGMRL_TEST_GATE_MATCH", "\0") in run and not getattr(self, "_gate_passed", False)
                and self.step >= int(os.environ["DGMRL_TEST_GATE_AT"])):
            self._gate_passed = True
            _trace(self, "gate")
            while Path(gate).exists():
                time.sleep(0.2)

    train.BaseTrainer._setup = _traced_setup
    train.BaseTrainer._maybe_checkpoint = _gated_checkpoint

if os.environ.get("DGMRL_TEST_INIT_MARKER"):
    import time
    from pathlib import Path

    from dgmrl_sumo.rollout import episodes

    _plain_init = episodes._init_worker

    def _slow_init(*args):
        (Path(os.environ["DGMRL_TEST_INIT_MARKER"]) / str(os.getpid())).touch()
        time.sleep(3)
        _plain_init(*args)

    episodes._init_worker = _slow_init
