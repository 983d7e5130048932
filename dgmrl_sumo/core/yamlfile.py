"""Reading user yaml files safely, with one-line errors naming the file (and line)."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import display

MAX_YAML_BYTES = 10_000_000


def parse_yaml(text: str, shown: str) -> Any:
    """yaml.safe_load of `text`; a syntax error becomes `shown: line N: reason`."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f"line {mark.line + 1}: " if mark is not None else ""
        raise UserInputError(f"{shown}: {line}{getattr(exc, 'problem', None) or 'invalid YAML'}") from None


def read_yaml(path: Path) -> Any:
    """The parsed content of a yaml file (missing, huge or binary files are user errors)."""
    path = Path(path)
    shown = display(path)
    if not path.is_file():
        raise UserInputError(f"{shown}: no such file")
    if path.stat().st_size > MAX_YAML_BYTES:
        raise UserInputError(f"{shown}: file too large for a config file")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise UserInputError(f"{shown}: not a text file") from None
    return parse_yaml(text, shown)
