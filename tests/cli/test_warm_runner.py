"""The CLI tests fork their commands from a warm server (helpers/cli.py): what it reports must be what
a fresh `python` process gives, or those tests could pass where a user's command fails."""
import subprocess
import sys

import pytest
from helpers.cli import run_script

SCRIPTS = {
    "uncaught exception": "import sys\nprint('before')\nraise ValueError('boom')\n",
    "exit code": "import sys\nprint('out')\nsys.exit(3)\n",
    "exit message": "import sys\nsys.exit('went wrong')\n",
    "file descriptors": "import os, sys\nos.write(1, b'fd1 ')\nos.write(2, b'fd2 ')\nprint(sys.argv[1:], os.getcwd())\n",
    "atexit": "import atexit\natexit.register(lambda: print('at exit'))\n",
    "stdin is empty": "import sys\nprint(repr(sys.stdin.read()))\n",
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_a_forked_command_reports_what_a_fresh_process_does(tmp_path, name):
    script = tmp_path / "script.py"
    script.write_text(SCRIPTS[name])
    fresh = subprocess.run([sys.executable, str(script), "a", "b"], capture_output=True, text=True, timeout=60,
                           stdin=subprocess.DEVNULL)
    forked = run_script(script, "a", "b")
    assert (forked.returncode, forked.stdout) == (fresh.returncode, fresh.stdout)
    assert forked.stderr.splitlines()[-1:] == fresh.stderr.splitlines()[-1:]  # the traceback's frames above differ
    assert ("Traceback" in forked.stderr) == ("Traceback" in fresh.stderr)


@pytest.mark.slow
def test_a_hanging_command_times_out_and_the_next_one_runs(tmp_path):
    script = tmp_path / "hang.py"
    script.write_text("import time\ntime.sleep(600)\n")
    with pytest.raises(subprocess.TimeoutExpired):
        run_script(script, timeout=2)
    script.write_text("print('next')\n")
    assert run_script(script).stdout == "next\n"
