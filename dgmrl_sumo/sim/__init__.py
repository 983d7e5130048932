"""The libsumo session of this process: start/reload, ego control, collision and goal checks."""
from dgmrl_sumo.sim.session import SumoSession, sumo_binary

__all__ = ["SumoSession", "sumo_binary"]
