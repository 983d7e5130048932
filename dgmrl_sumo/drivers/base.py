"""The Policy protocol every driver follows."""
from __future__ import annotations

from typing import Any, Protocol

import numpy as np


class Policy(Protocol):
    """Anything that drives: `env_kwargs` it needs, and an action per observation."""

    env_kwargs: dict[str, Any]

    def reset(self, seed: int) -> None: ...

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray: ...

