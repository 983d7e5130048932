"""Each setting has one default: experiments/defaults.yaml's. The dataclasses that hold a section
(and DrivingEnv's keyword defaults) must say the same, so that code which builds them without a
config (perf, tests, scripts, old checkpoints lacking a newer key) gets what `make train` uses."""
import dataclasses
import inspect

import pytest
import yaml

from dgmrl_sumo.agents.gail import GAILConfig
from dgmrl_sumo.agents.ppo import PPOConfig
from dgmrl_sumo.agents.prior import PriorConfig, prior_encoder_defaults
from dgmrl_sumo.agents.sac_kl import SACKLConfig
from dgmrl_sumo.core.config import DEFAULTS_FILE
from dgmrl_sumo.envs.driving_env import DrivingEnv
from dgmrl_sumo.envs.spec import OBS_DEFAULTS
from dgmrl_sumo.models import EncoderConfig
from dgmrl_sumo.training.base import LogConfig
from dgmrl_sumo.training.prior_pipeline import PIPELINE_KEYS
from dgmrl_sumo.training.validation import SelectConfig

DEFAULTS = yaml.safe_load(DEFAULTS_FILE.read_text())
# (yaml block, its dataclass, fields the code sets and the yaml does not have, yaml keys the dataclass does not hold)
SECTIONS = [
    ("sac", SACKLConfig, {"seed", "squash"}, set()),
    ("prior", PriorConfig, set(), set(PIPELINE_KEYS)),
    ("encoder", EncoderConfig, set(), set()),
    ("ppo", PPOConfig, {"seed"}, set()),
    ("gail", GAILConfig, {"seed"}, set()),
    ("select", SelectConfig, set(), set()),
    ("log", LogConfig, set(), set()),
]


def block(path: str) -> dict:
    node = DEFAULTS
    for part in path.split("."):
        node = node[part]
    return node


def dataclass_defaults(cls) -> dict:
    """{field: default} in yaml types (tuples as lists)."""
    out = {}
    for f in dataclasses.fields(cls):
        value = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
        out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


@pytest.mark.parametrize("path,cls,code_only,yaml_only", SECTIONS, ids=[s[0] for s in SECTIONS])
def test_a_sections_dataclass_defaults_are_the_yamls(path, cls, code_only, yaml_only):
    in_yaml = {k: v for k, v in block(path).items() if k not in yaml_only}
    in_code = {k: v for k, v in dataclass_defaults(cls).items() if k not in code_only}
    assert sorted(in_yaml) == sorted(in_code), f"{path}: keys differ from {cls.__name__}'s fields"
    differ = {k: (in_yaml[k], in_code[k]) for k in in_yaml if in_yaml[k] != in_code[k]}
    assert not differ, f"{path}: (yaml, {cls.__name__}) defaults differ: {differ}"


def test_the_priors_encoder_defaults_are_the_yamls():
    assert EncoderConfig.from_dict(block("prior.encoder")) == prior_encoder_defaults()


def test_the_envs_defaults_are_the_yamls():
    env = block("env")
    signature = inspect.signature(DrivingEnv).parameters
    shared = {"n_nodes", "radius", "tau", "density", "max_steps", "action_repeat"}
    assert {k: env[k] for k in shared} == {k: signature[k].default for k in shared}
    assert {k: env[k] for k in OBS_DEFAULTS} == OBS_DEFAULTS


def test_a_section_without_a_key_takes_the_yamls_default():
    """What a config.yaml from before a key existed loads as (a resumed or evaluated old run)."""
    assert SACKLConfig.from_dict({}).to_dict() == {**block("sac"), "squash": None, "seed": 0}
