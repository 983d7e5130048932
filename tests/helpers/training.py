"""A tiny training run's settings, and the checks that two runs (or checkpoints) are the same."""
import numpy as np
import torch
from conftest import TINY as TINY_BASE

# the tiny networks of conftest.TINY with short episodes and warm-up: what training tests train with
TINY = TINY_BASE + ["env.max_steps=90", "sac.warmup_steps=60"]


def log_without_wall_time(path):
    lines = path.read_text().splitlines()
    wall = lines[0].split(",").index("wall_s")
    return [[c for j, c in enumerate(line.split(",")) if j != wall] for line in lines]


def assert_same_tensors(a, b, where=""):
    if isinstance(a, torch.Tensor):
        assert torch.equal(a, b), where
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            assert_same_tensors(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same_tensors(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=where)
    else:
        assert a == b, where
