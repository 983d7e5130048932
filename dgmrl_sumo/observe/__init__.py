"""Observation builders (pure numpy): static road raster, ego-centred BEV frames, interaction
graph snapshots, fixed-length histories and a whole-network top-down picture.

Poses are (x, y, heading, length, width) of vehicle CENTRES, heading in radians counter-
clockwise from +x; graph states are (x, y, heading, speed, accel). See each module's docstring
for the pixel conventions.
"""

from dgmrl_sumo.observe.bev import BevRenderer
from dgmrl_sumo.observe.graph import FEATURES, N_FEATURES, GraphBuilder
from dgmrl_sumo.observe.history import History, RollingStack
from dgmrl_sumo.observe.poses import sumo_to_centre
from dgmrl_sumo.observe.road import RoadLayer, cache_dir, clear_memory_cache
from dgmrl_sumo.observe.topdown import render_topdown

__all__ = ["BevRenderer", "FEATURES", "GraphBuilder", "History", "N_FEATURES", "RoadLayer", "RollingStack",
           "cache_dir", "clear_memory_cache", "render_topdown", "sumo_to_centre"]
