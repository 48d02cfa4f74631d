"""Run-size ceilings of the CLI, checked before any work starts, each with an override flag.

The ceilings are generous multiples of the paper's runs, so that a slip (``--dt 1e-6 --duration 1e5``,
``--nV 100000``) is refused at once instead of running for hours or ending in a MemoryError, while
a user who means it passes ``--allow-long`` / ``--allow-large``.
"""
from __future__ import annotations

import math
from typing import Optional

from hsv_casadi.core.errors import UsageError
from hsv_casadi.core.validation import DURATION_RANGE

#: Plant integration steps (duration / dt x substeps) per closed-loop run: 25 times the paper's
#: 800 s at 1 kHz (about 10 s per run compiled on one core).
MAX_INTEGRATION_STEPS = 20_000_000
#: Points of a trim map: 200 x 200 (a few minutes; the default map has 546).
MAX_GRID_POINTS = 40_000
#: Timed runs per configuration of ``hsv bench`` and campaign runs it may time.
MAX_BENCH_REPEATS = 20
MAX_BENCH_CAMPAIGN_RUNS = 1000
#: Seeds accepted by NumPy's generators: non-negative integers; capped at 2^63 - 1 for the JSON records.
SEED_RANGE = (0, 2**63 - 1)


def check_run_size(duration: float, dt: float, substeps: int = 1, allow_long: bool = False) -> int:
    """Integration steps of a run; :class:`UsageError` above :data:`MAX_INTEGRATION_STEPS` unless ``allow_long``."""
    steps = math.ceil(duration / dt) * substeps
    if steps > MAX_INTEGRATION_STEPS and not allow_long:
        raise UsageError(f"--duration {duration:g} s at dt = {dt:g} s x {substeps} substep(s) is {steps:.3g} "
                         f"integration steps per run, above the ceiling of {MAX_INTEGRATION_STEPS:.3g} (25 times the "
                         f"paper's run); pass --allow-long to run it anyway")
    return steps


def check_grid_size(nV: int, nh: int, allow_large: bool = False) -> int:
    """Points of a trim map; :class:`UsageError` for fewer than 2 per axis or above :data:`MAX_GRID_POINTS`."""
    for name, n in (("nV", nV), ("nh", nh)):
        if n < 2:
            raise UsageError(f"--{name} must be >= 2, got {n}")
    if nV * nh > MAX_GRID_POINTS and not allow_large:
        raise UsageError(f"--nV {nV} x --nh {nh} = {nV * nh:.3g} trim points, above the ceiling of "
                         f"{MAX_GRID_POINTS:,} (a 200 x 200 map); pass --allow-large to compute it anyway")
    return nV * nh


def check_duration_flag(value: Optional[float], flag: str = "--duration") -> Optional[float]:
    """``--duration`` in DURATION_RANGE (0, 1e5] s, or None (the study's)."""
    lo, hi = DURATION_RANGE
    if value is not None and not lo < value <= hi:
        raise UsageError(f"{flag} must be in ({lo:g}, {hi:.0e}] s, got {value:g}".replace("e+0", "e"))
    return value


def check_seed(seed: int, flag: str = "--seed") -> int:
    """A seed in :data:`SEED_RANGE`, else :class:`UsageError`."""
    lo, hi = SEED_RANGE
    if not lo <= seed <= hi:
        raise UsageError(f"{flag} = {seed} is outside the valid range [{lo}, 2^63 - 1]")
    return seed


def check_count(name: str, value: int, lo: int, hi: int, hint: str = "") -> int:
    """An integer flag within [lo, hi], else :class:`UsageError` naming it and the range."""
    if not lo <= value <= hi:
        raise UsageError(f"--{name} = {value} is outside the valid range [{lo}, {hi}]{hint}")
    return value
