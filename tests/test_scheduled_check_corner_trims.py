"""``hsv l1-check --corners`` skips a Table 1 corner only where that vehicle has no level trim: a corner whose
uncertain vehicle does trim within every limit is checked, even where the trim equations also have a second root
beyond the throttle limit."""
import dataclasses
import itertools

import casadi as ca
import numpy as np

import hsv_casadi.control.scheduled_check as sc
from hsv_casadi.control.scheduled_check import UNTRIMMED_CORNER, scheduled_check
from hsv_casadi.core.model import STATE_NAMES, vehicle_model
from hsv_casadi.core.params import AeroCoefficients, VehicleParams
from hsv_casadi.core.uncertain import PAPER_PARAMETERS, parameter_bounds
from trim import trim
from trim.diagnosis import ALPHA_LIMIT

# A study vehicle whose C_T fit drops at beta = 1 (lean 0.02576 beta, rich 0.015 + 0.00336 beta: 0.02576 against
# 0.01836 there), so a thrust coefficient between the two has two throttles: one just below 1 and one on the flat
# rich branch, beyond throttle_max = 2.  At 5000 m/s, 46 km the low-lift, high-drag corners need such a thrust.
AERO = dataclasses.replace(AeroCoefficients(), thrust_rich_offset=0.015)
V, H = 5000.0, 46000.0


def test_a_corner_with_a_level_trim_within_the_limits_is_checked_not_skipped_where_a_second_root_is_beyond_them(
        monkeypatch):
    """Every corner at the point has a level trim within the limits (verified on the vehicle's dynamics), so the
    check evaluates all 32 corners, each at that trim, and reports none as without one.  The corner rows
    themselves (their l1 norms, tested elsewhere) are not computed here: the check's corner evaluation is replaced
    by a recorder of the trim it is given."""
    params = VehicleParams()
    model = vehicle_model(params, AERO)
    box = list(itertools.product(*parameter_bounds(PAPER_PARAMETERS)))
    nominal = trim(V, H, aero=AERO)
    near_kink, oracle = 0, []
    for corner in box:
        # The oracle, independent of the check: a state and input, within every limit, at which the corner
        # vehicle's own dynamics (eq. (1)) are at rest in level flight (found from the nominal trim).
        pc = trim(V, H, aero=AERO, uncertainty=corner, initial_guess=nominal.unknowns)
        xdot = np.asarray(model.dynamics(ca.DM(pc.x), ca.DM(pc.u), ca.DM(np.asarray(corner, float)))).ravel()
        rate = dict(zip(STATE_NAMES, xdot))
        assert pc.gamma == 0.0 and abs(rate["V"]) < 1e-9 and abs(rate["h"]) < 1e-9, corner
        assert max(abs(rate["alpha"]), abs(rate["gamma"]), abs(rate["q"]), abs(rate["beta"])) < 1e-12, corner
        assert abs(rate["beta_dot"]) < 1e-9, corner
        assert abs(pc.alpha) <= ALPHA_LIMIT and abs(pc.delta_e) <= params.elevator_limit, corner
        assert params.throttle_min <= pc.beta <= params.throttle_max and abs(pc.phi) <= params.nozzle_limit, corner
        if pc.beta < 1.0 and AERO.thrust_lean_slope * pc.beta > AERO.thrust_rich_offset + AERO.thrust_rich_slope:
            # the same thrust, hence the same rest, on the rich branch: a second root, beyond throttle_max
            rich = (AERO.thrust_lean_slope * pc.beta - AERO.thrust_rich_offset) / AERO.thrust_rich_slope
            near_kink += rich > params.throttle_max
        oracle.append(pc.unknowns)
    assert near_kink >= 8  # the case in question
    checked = {}
    monkeypatch.setattr(sc._Evaluator, "corner_rows",
                        lambda self, V_, h_, p, corner, index: checked.setdefault(index, (V_, h_, p.unknowns)) and [])
    rows = scheduled_check(aero=AERO, points=[(V, H)], corners=True)
    assert not [r.corner for r in rows if r.name == UNTRIMMED_CORNER]
    assert sorted(checked) == list(range(len(box)))
    for k, (V_, h_, unknowns) in checked.items():
        assert (V_, h_) == (V, H)
        np.testing.assert_allclose(unknowns, oracle[k], rtol=0, atol=1e-9, err_msg=f"corner {k}")
