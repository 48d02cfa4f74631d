"""Range checks for user-facing inputs (SI units)."""
from __future__ import annotations

import math

import numpy as np

from .errors import InputRangeError

#: Valid flight-condition ranges accepted by trim and linearization.  The
#: aerodynamic fits of eq. (5) are local to Mach 15 cruise; these ranges only
#: exclude inputs that make the equations themselves meaningless.
SPEED_RANGE = (1.0, 10_000.0)  # m/s
ALTITUDE_RANGE = (0.0, 100_000.0)  # m
FLIGHT_PATH_RANGE = (-math.radians(89.0), math.radians(89.0))  # rad


def check_scalar(name: str, value: float, lo: float, hi: float, unit: str = "") -> float:
    """Return ``float(value)`` or raise :class:`InputRangeError` naming ``name`` and ``[lo, hi]``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputRangeError(f"{name} must be a number, got {value!r}") from None
    u = f" {unit}" if unit else ""
    if not math.isfinite(v):
        raise InputRangeError(f"{name} must be finite, got {v}{u}; valid range [{lo:g}, {hi:g}]{u}")
    if not lo <= v <= hi:
        raise InputRangeError(f"{name} = {v:g}{u} is outside the valid range [{lo:g}, {hi:g}]{u}")
    return v


def check_flight_condition(V: float, h: float, gamma: float) -> tuple[float, float, float]:
    """Check speed (m/s), altitude (m) and flight-path angle (rad)."""
    return (check_scalar("V", V, *SPEED_RANGE, "m/s"),
            check_scalar("h", h, *ALTITUDE_RANGE, "m"),
            check_scalar("gamma", gamma, *FLIGHT_PATH_RANGE, "rad"))


def check_kappa(kappa: float) -> float:
    """Check the nozzle share of the control moment, kappa in [0, 1] (eq. (35))."""
    return check_scalar("kappa", kappa, 0.0, 1.0)


def check_finite_array(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    """Return ``value`` as a float array of ``shape``; raise on wrong shape or non-finite entries."""
    a = np.asarray(value, dtype=float)
    if a.shape != shape:
        raise InputRangeError(f"{name} must have shape {shape}, got {a.shape}")
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise InputRangeError(f"{name} has non-finite entries at index {bad.tolist()}")
    return a
