"""Episodes in worker processes: a worker that cannot start fails the call with its reason."""
import subprocess
import sys
import textwrap

import pytest
from helpers.cli import TIMEOUT_S
from helpers.runs import broken_run

from dgmrl_sumo.core.paths import PROJECT_ROOT


@pytest.mark.slow
def test_a_worker_that_cannot_start_fails_the_call(tmp_path):
    """The parent's check is bypassed here: the workers themselves meet the broken file."""
    run = broken_run(tmp_path / "runs")
    script = textwrap.dedent("""
        import sys
        import dgmrl_sumo.rollout.episodes as rollout

        class NoEnv:
            def close(self):
                pass

        rollout._make_env_and_policy = lambda *args: (NoEnv(), None)  # in this process only
        try:
            list(rollout.iter_episodes("left_turn", {"checkpoint": sys.argv[1]}, [0, 1, 2, 3], workers=2))
        except Exception as exc:
            print(type(exc).__name__, exc)
            sys.exit(3)
    """)
    proc = subprocess.run([sys.executable, "-c", script, str(run / "checkpoints" / "last.pt")], capture_output=True,
                          text=True, cwd=PROJECT_ROOT, timeout=TIMEOUT_S)
    assert proc.returncode == 3, proc.stdout + proc.stderr[-2000:]
    assert proc.stdout.startswith("UserInputError") and "cannot be read as a checkpoint" in proc.stdout
    assert "Traceback" not in proc.stderr
