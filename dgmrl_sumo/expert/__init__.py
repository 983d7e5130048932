"""Reference drivers (expert, constant_speed, random) and demonstration recording."""
from dgmrl_sumo.expert.drivers import REFERENCE_DRIVERS, Policy, make_reference_policy

__all__ = ["REFERENCE_DRIVERS", "Policy", "make_reference_policy"]
