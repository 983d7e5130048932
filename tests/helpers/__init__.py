"""Code several test files share, imported as `helpers.<module>` (tests/ is on pytest's pythonpath).

- campaign: tiny campaign files, the fault folder on PYTHONPATH, and the `tiny_prior` and
  `reference` fixtures (a pytest plugin of tests/conftest.py, so every test can ask for them);
- training: the tiny training run's settings and the checks that two runs are the same;
- sac_kl: a tiny observation space, encoder, prior and fixed batch for the SAC-KL learner;
- cli: the CLI in a subprocess and its one-line errors;
- runs: run folders made up for a test (a broken checkpoint, a fake one) and their episodes;
- reference_nets: plain reference versions of the fused encoders;
- sumo_probe: SUMO loading files in a child process.

The small things most tests use (TINY, obs_space, random_obs, SHIPPED_SCENARIOS) are in conftest.py.
"""
from pathlib import Path

TESTS_DIR = Path(__file__).resolve().parents[1]
ROOT = TESTS_DIR.parent  # the repository
DATA = TESTS_DIR / "data"  # hand-written input files (data/bad: the corpus of bad files)
FAULTS = TESTS_DIR / "faults"  # sitecustomize.py: fault injection in child processes, put on their PYTHONPATH
