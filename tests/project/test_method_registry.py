"""Methods are registered once (agents.factory.FAMILIES, training.launch.TRAINERS): every method
file names a registered family, every family has a trainer, and no other module decides by
comparing family names."""
import ast
from pathlib import Path

import pytest
from helpers import ROOT

from dgmrl_sumo.agents.factory import FAMILIES, build_agent, family_of
from dgmrl_sumo.agents.prior import ExpertPrior, PriorConfig
from dgmrl_sumo.core.config import available_algos, load_config, method_chain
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


@pytest.fixture
def experiments_dir(monkeypatch, tmp_path):
    """An empty experiments folder with the project's defaults, catalogue and shifts, in use."""
    import dgmrl_sumo.core.config as config_module
    for name in ("defaults", "scenarios", "shifts"):
        (tmp_path / f"{name}.yaml").write_text((config_module.EXPERIMENTS_DIR / f"{name}.yaml").read_text())
    monkeypatch.setattr(config_module, "EXPERIMENTS_DIR", tmp_path)
    monkeypatch.setattr(config_module, "DEFAULTS_FILE", tmp_path / "defaults.yaml")
    return tmp_path


def test_a_method_file_extends_another(experiments_dir):
    """`extends:` starts from another method's settings; the extending file's win, and a missing base
    or a cycle is a one-line error naming the file."""
    (experiments_dir / "base.yaml").write_text("family: gate\ntotal_steps: 1234\nprior: {members: 3}\n")
    (experiments_dir / "child.yaml").write_text("extends: base\nprior: {encoder: {modalities: image}}\ntotal_steps: 99\n")
    (experiments_dir / "orphan.yaml").write_text("extends: nowhere\n")
    (experiments_dir / "a.yaml").write_text("extends: b\n")
    (experiments_dir / "b.yaml").write_text("extends: a\n")
    child = load_config("child")
    assert (child["family"], child["total_steps"], child["prior"]["members"]) == ("gate", 99, 3)
    assert child["prior"]["encoder"]["modalities"] == "image" and child["method"] == "child"
    assert "extends" not in child
    with pytest.raises(UserInputError, match=r"orphan.yaml: extends: 'nowhere' is neither a method nor a profile"):
        load_config("orphan")
    with pytest.raises(UserInputError, match=r"b.yaml: extends: a -> b -> a is a cycle"):
        load_config("a")


def test_a_method_file_extends_several_bases_and_profiles(experiments_dir):
    """`extends: [a, b]` applies the bases in order (later ones win, the file itself last); a name
    may be a profile in experiments/profiles/, which is not a method; a base reached twice counts once."""
    (experiments_dir / "profiles").mkdir()
    (experiments_dir / "profiles" / "short.yaml").write_text("total_steps: 10\nselect: {rule: validation}\n")
    (experiments_dir / "base.yaml").write_text("family: gate\ntotal_steps: 1234\nprior: {members: 3}\n")
    (experiments_dir / "mid.yaml").write_text("extends: base\nprior: {members: 4}\n")
    (experiments_dir / "child.yaml").write_text("extends: [mid, base, short]\nprior: {epochs: 2}\n")
    child = load_config("child")
    assert (child["family"], child["total_steps"], child["select"]["rule"]) == ("gate", 10, "validation")
    assert (child["prior"]["members"], child["prior"]["epochs"]) == (4, 2)  # base once, before mid
    assert [p.name for p, _ in method_chain("child")] == ["base.yaml", "mid.yaml", "short.yaml", "child.yaml"]
    assert "short" not in available_algos()
    (experiments_dir / "typo.yaml").write_text("extends: [base, shrot]\n")
    with pytest.raises(UserInputError, match=r"typo.yaml: extends: 'shrot' is neither .*profiles: short\)"):
        load_config("typo")


def test_validation_methods_share_one_select_profile():
    """prior_gate and the *_val baselines take the validation rule from one profile, and resolve to it."""
    profile = load_config("prior_gate")["select"]
    assert profile["rule"] == "validation"
    for method in ("gail_val", "ppo_val", "sac_lstm_val", "dgmrl_gate", "eprl_gate"):
        assert load_config(method)["select"] == profile, method


def test_the_gate_methods_differ_from_prior_gate_in_their_priors_encoder_alone():
    """dgmrl_gate and eprl_gate are prior_gate over a prior of DGMRL's and EPRL's encoder."""
    base = load_config("prior_gate")
    for method, encoder in (("dgmrl_gate", load_config("dgmrl")["encoder"]), ("eprl_gate", load_config("eprl")["encoder"])):
        config = load_config(method)
        unused = {"graph_encoder", "graph_hidden", "graph_layers", "fusion", "attention_heads"} \
            if encoder["modalities"] == "image" else set()  # a CNN alone reads none of these
        assert {k: v for k, v in config["prior"]["encoder"].items() if k not in unused} == \
            {k: v for k, v in encoder.items() if k not in unused}
        assert {k: v for k, v in config.items() if k not in ("prior", "method")} == \
            {k: v for k, v in base.items() if k not in ("prior", "method")}
        assert {k: v for k, v in config["prior"].items() if k != "encoder"} == \
            {k: v for k, v in base["prior"].items() if k != "encoder"}
