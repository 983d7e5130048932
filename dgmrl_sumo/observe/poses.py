"""SUMO pose conventions -> the project's (centre, heading in radians CCW from +x)."""

from __future__ import annotations

import numpy as np


def sumo_to_centre(x, y, angle_deg, length):
    """Centre (x, y) and heading [rad, CCW from east] from SUMO's getPosition (front bumper
    centre) and getAngle (degrees clockwise from north). Works on scalars and arrays."""
    theta = np.radians(90.0 - np.asarray(angle_deg, dtype=float))
    half = 0.5 * np.asarray(length, dtype=float)
    return (np.asarray(x, dtype=float) - half * np.cos(theta),
            np.asarray(y, dtype=float) - half * np.sin(theta), theta)
