"""The V-h grid over which the envelope analyses run (``hsv l1-check``, ``hsv margins --grid``): one definition.

The default corners cover the envelope paper-case2 flies (4590 -> 5090 m/s, 33.5 -> ~50 km) with a
margin; the spacing is fixed, the corners are flags.  Each axis runs from its minimum to its maximum
in whole steps (the maximum included when it lies on a step).
"""
from __future__ import annotations

import numpy as np

from hsv_casadi.core.errors import InputRangeError
from hsv_casadi.core.validation import ALTITUDE_RANGE, SPEED_RANGE, check_scalar

#: Default grid corners: speed, m/s, and altitude, m (the throttle limit ends each speed's column).
ENVELOPE_V_MIN, ENVELOPE_V_MAX = 4500.0, 5250.0
ENVELOPE_H_MIN, ENVELOPE_H_MAX = 28000.0, 60000.0
#: Grid spacing, m/s and m.
ENVELOPE_SPEED_STEP, ENVELOPE_ALTITUDE_STEP = 250.0, 2000.0
#: The largest grid an envelope analysis accepts (points): ``hsv margins --grid`` costs ~0.5-3 s a
#: trimmable point on one core, so this bounds a run to ~10 min; the default grid has 68.
MAX_ENVELOPE_POINTS = 400


def grid_axes(V_min: float = ENVELOPE_V_MIN, V_max: float = ENVELOPE_V_MAX, h_min: float = ENVELOPE_H_MIN,
              h_max: float = ENVELOPE_H_MAX, max_points: int | None = None) -> tuple:
    """``(speeds, altitudes)`` of the grid with these corners (m/s, m), checked.

    Raises :class:`InputRangeError` (one line naming the flag, the value and the valid range) for a
    corner outside the model's flight domain, a minimum above its maximum, or (``max_points`` given)
    a grid of more than ``max_points`` points.
    """
    for lo, hi, name, valid, unit in ((V_min, V_max, "V", SPEED_RANGE, "m/s"), (h_min, h_max, "h", ALTITUDE_RANGE, "m")):
        check_scalar(f"--{name}-min", lo, *valid, unit)
        check_scalar(f"--{name}-max", hi, *valid, unit)
        if not (0 < lo <= hi):
            raise InputRangeError(f"--{name}-min/--{name}-max: need 0 < min <= max, got [{lo:g}, {hi:g}]")
    speeds = np.arange(float(V_min), float(V_max) + 1e-6, ENVELOPE_SPEED_STEP)
    altitudes = np.arange(float(h_min), float(h_max) + 1e-6, ENVELOPE_ALTITUDE_STEP)
    if max_points is not None and speeds.size * altitudes.size > max_points:
        raise InputRangeError(f"--V-min/--V-max/--h-min/--h-max: a grid of {speeds.size} x {altitudes.size} = "
                              f"{speeds.size * altitudes.size} points (steps {ENVELOPE_SPEED_STEP:g} m/s, "
                              f"{ENVELOPE_ALTITUDE_STEP:g} m) is above the limit of {max_points}")
    return speeds, altitudes


__all__ = ["ENVELOPE_ALTITUDE_STEP", "ENVELOPE_H_MAX", "ENVELOPE_H_MIN", "ENVELOPE_SPEED_STEP", "ENVELOPE_V_MAX",
           "ENVELOPE_V_MIN", "MAX_ENVELOPE_POINTS", "grid_axes"]
