"""dgmrl-sumo: DGMRL (dynamic-graph multimodal RL) for driving decisions on SUMO."""
__version__ = "0.1.0"


def _register() -> None:
    from dgmrl_sumo.envs import register_envs  # the package root registers the gymnasium ids

    register_envs()


_register()
