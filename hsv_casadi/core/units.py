"""Units: SI inside; the one degree/radian pair for the CLI, plots and constants quoted in degrees."""
from __future__ import annotations

import math

import numpy as np

DEG = math.pi / 180.0  # rad in one degree: ``20.0 * DEG`` is 20 deg in rad


def to_deg(value):
    """Radians -> degrees (float or array), for printing and plotting only."""
    return np.degrees(value)


def to_rad(value):
    """Degrees -> radians (float or array), for CLI flags ending in ``-deg``."""
    return np.radians(value)
