"""The elevator guard of eq. (35)'s closed form at its boundary (mutant ``alloc-cf-guard-ge``, issue 21).

``AllocationGuards.min_elevator_effectiveness`` is documented as "q_bar S c_bar c_e at or below this
-> elevator gives no moment": at equality the elevator is off (delta_e = 0, and the saturation flag
set because a moment was asked of it); just above, eq. (35) gives delta_e = (1 - kappa) Delta M / E.
The guard is set to the effectiveness of the chosen q_bar computed here in plain floats (the same
product, in the same order, as ``elevator_effectiveness``), so the boundary is hit exactly.
"""
import math

import numpy as np

from allocation.closed_form import AllocationGuards, allocate
from hsv_casadi.core.params import VehicleParams

P = VehicleParams()


def _effectiveness(qbar: float) -> float:
    return qbar * P.reference_area * P.mean_chord * P.elevator_coefficient


def test_elevator_gives_no_moment_when_its_effectiveness_equals_the_guard():
    qbar, dM = 1.0e-3, 1.0e-4  # Pa, N m: E = 0.238 N m/rad, so delta_e would be 4.2e-4 rad
    E = _effectiveness(qbar)
    at = allocate(dM, 0.0, qbar, 1e5, P, AllocationGuards(min_elevator_effectiveness=E))
    assert float(at.delta_e) == 0.0 and bool(at.saturated_elevator)
    below = allocate(dM, 0.0, qbar, 1e5, P, AllocationGuards(min_elevator_effectiveness=math.nextafter(E, 0.0)))
    assert not bool(below.saturated_elevator)
    np.testing.assert_allclose(float(below.delta_e), dM / E, rtol=1e-12)
