"""The CLI explains itself: a description per command, a help text per option, defaults and
choices in the help, and --version (issue 14, item 6)."""
import argparse
import subprocess
import sys

import pytest
import torch
from helpers import ROOT
from helpers.cli import run_script

from dgmrl_sumo import __version__
from dgmrl_sumo.cli import build_parser
from dgmrl_sumo.core.config import available_algos
from dgmrl_sumo.core.paths import PROJECT_ROOT
from dgmrl_sumo.drivers.reference import REFERENCE_DRIVERS
from dgmrl_sumo.scenarios.catalogue import scenario_names


def _subcommands(parser: argparse.ArgumentParser) -> argparse._SubParsersAction | None:
    return next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)), None)


def _commands(parser=None, prefix="") -> dict[str, argparse.ArgumentParser]:
    """Every command and nested command ("campaign run") by its name."""
    out = {}
    for name, sub in _subcommands(parser or build_parser()).choices.items():
        out[prefix + name] = sub
        if _subcommands(sub) is not None:
            out.update(_commands(sub, f"{prefix}{name} "))
    return out


def test_every_command_has_a_one_line_description():
    parsers = [build_parser(), *(p for p in _commands().values() if _subcommands(p) is not None)]
    for parser in parsers:
        action = _subcommands(parser)
        described = {c.dest: c.help for c in action._choices_actions}
        assert set(described) == set(action.choices), parser.prog
        for name, text in described.items():
            assert text and "\n" not in text and len(text) <= 120, f"{parser.prog} {name}"


@pytest.mark.parametrize("command", sorted(_commands()))
def test_every_option_has_help_and_shows_its_default(command):
    parser = _commands()[command]
    text = parser.format_help()
    for action in parser._actions:
        if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
            continue  # nested commands: their descriptions are checked above
        assert action.help, f"{command} {action.option_strings or action.dest}: no help text"
        if action.option_strings and action.default not in (None, False):
            shown = " ".join(map(str, action.default)) if isinstance(action.default, list) else str(action.default)
            assert f"(default: {shown})" in " ".join(text.split()), f"{command} {action.option_strings[0]}"


def test_known_names_are_offered_in_the_help():
    commands = _commands()
    train = " ".join(commands["train"].format_help().split())
    assert all(name in train for name in scenario_names()) and all(name in train for name in available_algos())
    render = commands["render"].format_help()
    assert all(name in render for name in REFERENCE_DRIVERS)
    demos = commands["demos"].format_help()
    assert "human" in demos and "expert" in demos


@pytest.mark.slow
def test_version_names_package_torch_and_sumo():
    proc = subprocess.run([sys.executable, "-m", "dgmrl_sumo", "--version"], capture_output=True, text=True,
                          cwd=PROJECT_ROOT, timeout=60)
    assert proc.returncode == 0
    assert proc.stdout.startswith(f"dgmrl-sumo {__version__}, torch {torch.__version__}, SUMO 1.")



@pytest.mark.slow
@pytest.mark.parametrize("script", sorted((ROOT / "experiments" / "scripts").glob("*.py")),
                         ids=lambda p: p.name)
def test_experiment_scripts_start(script):
    """The scripts behind the figures of docs/ still import what they use and show their help."""
    done = run_script(script, "--help", timeout=120)
    assert done.returncode == 0, done.stderr[-800:]
    assert "usage" in done.stdout.lower()
