"""Drivers: the Policy protocol (base), SUMO's expert and simple reference drivers (reference),
trained agents and priors behind the same interface (learned), and a human at the keyboard (human)."""
