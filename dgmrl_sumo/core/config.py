"""Training configs: experiments/defaults.yaml, overlaid by experiments/<algo>.yaml and --set.

The defaults file is the schema: a key that it does not have is an error naming the file and the
key, and a value must have the type of its default (ints are accepted for floats; a null default
accepts anything). ``torch_threads`` takes a positive int or ``auto``, resolved when the config is
loaded so that a run's config.yaml records the number used.
"""
from __future__ import annotations

import copy
import os
from pathlib import Path
from typing import Any

import yaml

from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import EXPERIMENTS_DIR, display
from dgmrl_sumo.core.yamlfile import read_yaml

DEFAULTS_FILE = EXPERIMENTS_DIR / "defaults.yaml"
RESERVED_FILES = {"defaults", "scenarios", "shifts"}


def _load_yaml_mapping(path: Path) -> dict:
    data = read_yaml(path)
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise UserInputError(f"{display(path)}: must be a mapping of config keys")
    return data


def _type_ok(default: Any, value: Any) -> bool:
    if default is None or value is None:
        return True
    if isinstance(default, bool):
        return isinstance(value, bool)
    if isinstance(default, float):
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if isinstance(default, int):
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, type(default))


AUTO_THREADS_MAX = 4


def resolve_torch_threads(value: Any, source: str = "torch_threads") -> int:
    """``auto``: the CPUs this process may use, at most AUTO_THREADS_MAX (small batches gain
    nothing from more); otherwise a positive int."""
    if value == "auto":
        return max(1, min(AUTO_THREADS_MAX, len(os.sched_getaffinity(0))))
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise UserInputError(f"{source}: must be a positive int or 'auto', got {value!r}")
    return value


VALUE_CHECKS = {"torch_threads": resolve_torch_threads}


def merge(base: dict, overlay: dict, source: str, prefix: str = "") -> dict:
    """`overlay` on top of `base`, refusing keys and types that `base` does not have."""
    out = copy.deepcopy(base)
    for key, value in overlay.items():
        name = f"{prefix}{key}"
        if key not in base:
            raise UserInputError(f"{source}: unknown key {name!r} (known: {', '.join(sorted(base))})")
        default = base[key]
        if isinstance(default, dict):
            if not isinstance(value, dict):
                raise UserInputError(f"{source}: {name} must be a mapping")
            out[key] = merge(default, value, source, f"{name}.")
        elif name in VALUE_CHECKS:  # keys whose values the default's type does not describe
            out[key] = VALUE_CHECKS[name](value, f"{source}: {name}")
        elif not _type_ok(default, value):
            raise UserInputError(f"{source}: {name} must be {type(default).__name__}, got {value!r}")
        else:
            out[key] = float(value) if isinstance(default, float) and value is not None else value
    return out


def nest_dotted(overrides: dict, source: str) -> dict:
    """Config overrides whose keys may be dotted as `--set` takes them (`sac.lr: 1.0e-4`) as nested
    mappings (`sac: {lr: 1.0e-4}`); both forms may be mixed, a key given twice is an error."""
    result: dict = {}
    for key, value in overrides.items():
        parts = str(key).strip().split(".")
        if not all(parts):
            raise UserInputError(f"{source}: bad key {key!r}")
        for part in reversed(parts[1:]):
            value = {part: value}
        _add(result, parts[0], nest_dotted(value, source) if isinstance(value, dict) else value, source)
    return result


def _add(node: dict, key: str, value: Any, source: str, prefix: str = "") -> None:
    """node[key] = value, mappings merged key by key."""
    name = f"{prefix}{key}"
    if key not in node:
        node[key] = value
    elif isinstance(node[key], dict) and isinstance(value, dict):
        for inner_key, inner in value.items():
            _add(node[key], inner_key, inner, source, f"{name}.")
    else:
        raise UserInputError(f"{source}: {name} is given twice")


def parse_set(items: list[str]) -> dict:
    """`--set a.b=value` items as a nested mapping (values parsed as YAML scalars)."""
    result: dict = {}
    for item in items:
        if "=" not in item:
            raise UserInputError(f"--set {item}: expected key=value")
        key, raw = item.split("=", 1)
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError:
            value = raw
        if isinstance(value, str):
            try:  # YAML 1.1 reads "3e-4" as a string; users mean the number
                value = float(value)
            except ValueError:
                pass
        node = result
        parts = key.strip().split(".")
        if not all(parts):
            raise UserInputError(f"--set {item}: bad key {key!r}")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return result


def available_algos() -> list[str]:
    return sorted(p.stem for p in EXPERIMENTS_DIR.glob("*.yaml") if p.stem not in RESERVED_FILES)


def method_file(algo: str, unknown: str = "--algo: unknown value {!r}") -> Path:
    """experiments/<algo>.yaml; a name that is no method file is a UserInputError, `unknown` formatted
    with the name, then the methods there are."""
    path = EXPERIMENTS_DIR / f"{algo}.yaml"
    if not isinstance(algo, str) or algo in RESERVED_FILES or not path.is_file():
        raise UserInputError(f"{unknown.format(algo)} (choose from {', '.join(available_algos())})")
    return path


def _base_file(name, path: Path) -> Path:
    """The file an `extends:` entry of `path` names: a method file experiments/<name>.yaml, or a
    profile experiments/profiles/<name>.yaml (settings shared by methods, not a method itself)."""
    profile = EXPERIMENTS_DIR / "profiles" / f"{name}.yaml"
    if isinstance(name, str) and profile.is_file() and not (EXPERIMENTS_DIR / f"{name}.yaml").is_file():
        return profile
    if isinstance(name, str) and name not in RESERVED_FILES and (EXPERIMENTS_DIR / f"{name}.yaml").is_file():
        return EXPERIMENTS_DIR / f"{name}.yaml"
    profiles = sorted(p.stem for p in (EXPERIMENTS_DIR / "profiles").glob("*.yaml"))
    raise UserInputError(f"{display(path)}: extends: {name!r} is neither a method nor a profile (methods: "
                         f"{', '.join(available_algos())}; profiles: {', '.join(profiles) or 'none'})")


def method_chain(algo: str) -> list[tuple[Path, dict]]:
    """(file, settings) of a method and of every file it `extends:`, each base before the files that
    build on it: a method may start from another's settings and a profile's (`extends: [gail,
    select_validation]`; later bases win) and change a few. A file reached twice counts once."""
    chain: list[tuple[Path, dict]] = []

    def visit(path: Path, trail: list[str]) -> None:
        if any(path == done for done, _ in chain):
            return
        settings = _load_yaml_mapping(path)
        bases = settings.pop("extends", None)
        for base in [] if bases is None else bases if isinstance(bases, list) else [bases]:
            if base in trail:
                raise UserInputError(f"{display(path)}: extends: {' -> '.join([*trail, base])} is a cycle")
            visit(_base_file(base, path), [*trail, base])
        chain.append((path, settings))

    visit(method_file(algo), [algo])
    return chain


def load_config(algo: str, overrides: dict | None = None, config_file: str | Path | None = None) -> dict:
    """The fully resolved config of a method: defaults < the files it extends < method file < config_file
    < overrides."""
    config = _load_yaml_mapping(DEFAULTS_FILE)
    for path, settings in method_chain(algo):
        config = merge(config, settings, display(path))
    if config_file is not None:
        extra = Path(config_file)
        config = merge(config, _load_yaml_mapping(extra), display(extra))
    if overrides:
        config = merge(config, overrides, "--set")
    config["method"] = algo
    config["torch_threads"] = resolve_torch_threads(config["torch_threads"])
    return config


def dump_config(config: dict) -> str:
    return yaml.safe_dump(config, sort_keys=False)
