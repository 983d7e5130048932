"""Methods are registered once (agents.factory.FAMILIES, training.launch.TRAINERS): every method
file names a registered family, every family has a trainer, and no other module decides by
comparing family names."""
import ast
from pathlib import Path

import pytest
from helpers import ROOT

from dgmrl_sumo.agents.factory import FAMILIES, build_agent, family_of
from dgmrl_sumo.agents.prior import ExpertPrior, PriorConfig
from dgmrl_sumo.core.config import available_algos, load_config
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.models import EncoderConfig
from dgmrl_sumo.perf.update import DEFAULT_SPACE
from dgmrl_sumo.training.launch import TRAINERS

PACKAGE = ROOT / "dgmrl_sumo"
REGISTRIES = {PACKAGE / "agents" / "factory.py", PACKAGE / "training" / "launch.py"}


def test_every_family_has_a_trainer():
    assert set(TRAINERS) == set(FAMILIES)


@pytest.mark.parametrize("method", available_algos())
def test_every_method_builds_its_familys_agent(method):
    config = load_config(method, {"encoder": {"cnn_channels": [4], "image_dim": 8, "graph_hidden": 8,
                                              "attention_heads": 2, "lstm_hidden": 8}})
    family = family_of(config)
    prior = None
    if family.acts_on_prior(config):  # it cannot be built without one (a gate)
        prior = ExpertPrior(DEFAULT_SPACE, 2, EncoderConfig(modalities="graph", graph_encoder="gcn", graph_hidden=8),
                            PriorConfig(members=2, hidden=(8,)))
    agent = build_agent(config, DEFAULT_SPACE, prior, "cpu")
    assert isinstance(agent, family.agent_class) and isinstance(family.settings_of(config), family.settings)


def test_an_unknown_family_is_one_line():
    with pytest.raises(UserInputError, match="family: unknown value 'nope'"):
        family_of({"family": "nope"})


def family_comparisons(path: Path) -> list[str]:
    """Lines of `path` that compare something with a registered family's name."""
    tree = ast.parse(path.read_text())
    return [f"{path.relative_to(PACKAGE)}:{node.lineno}" for node in ast.walk(tree) if isinstance(node, ast.Compare)
            and any(isinstance(c, ast.Constant) and c.value in FAMILIES for c in [node.left, *node.comparators])]


def test_no_module_compares_family_names():
    found = [line for path in sorted(PACKAGE.rglob("*.py")) if path not in REGISTRIES for line in family_comparisons(path)]
    assert not found, f"ask agents.factory.family_of(config) instead: {found}"
