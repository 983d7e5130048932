"""The one place that turns a device name into a torch device, and seeds every random generator."""
from __future__ import annotations

import random

import numpy as np
import torch

from dgmrl_sumo.core.errors import UserInputError


def resolve_device(name: str | torch.device | None) -> torch.device:
    """"auto" (or None): CUDA when present, else the CPU; "cpu", "cuda", "cuda:N" as given.
    An unknown name, or CUDA on a machine without it, is a UserInputError naming --device."""
    if isinstance(name, torch.device):
        name = str(name)
    if name is None or name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name not in ("cpu", "cuda") and not name.startswith("cuda:"):
        raise UserInputError(f"--device: unknown value {name!r} (choose from auto, cpu, cuda)")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise UserInputError(f"--device {name}: no CUDA GPU is available (torch.cuda.is_available() is False)")
    return torch.device(name)


def seed_everything(seed: int) -> None:
    """Seed Python's, numpy's global and torch's generators (SUMO is seeded per episode by the env)."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
