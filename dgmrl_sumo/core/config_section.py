"""Base of the dataclasses that hold one yaml section (encoder, agent, ppo, gail, prior)."""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar

from dgmrl_sumo.core.errors import UserInputError


class ConfigSection:
    """``from_dict`` refuses unknown keys, naming them as ``<SECTION>.<key>``; ``to_dict`` gives
    plain yaml types (tuples become lists). Subclasses are dataclasses and set SECTION."""

    SECTION: ClassVar[str]

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None, **fixed: Any):
        """Build from a yaml mapping; ``fixed`` fields (e.g. the run's seed) unless ``data`` sets them."""
        data = dict(data or {})
        known = [f.name for f in dataclasses.fields(cls)]
        for key in data:
            if key not in known:
                raise UserInputError(f"{cls.SECTION}.{key}: unknown key (known: {', '.join(known)})")
        return cls(**{**fixed, **data})

    def to_dict(self) -> dict[str, Any]:
        """Plain types only, so yaml.safe_dump can write it."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}
