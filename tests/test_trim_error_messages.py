"""A refused trim names the flight condition it was asked for (issue 21, drawn mutant on trim/solver.py).

A level trim at 4590.28 m/s and 49 km needs throttle beta = 6.4 (README), outside the C_T fit's
[0, 2]: the error must carry reason ``throttle`` and the asked V, h and gamma in that order, since a
user reads the message to see which point of a sweep failed.
"""
import dataclasses
import math

import pytest

from trim import trim
from hsv_casadi.core.errors import TrimInfeasibleError
from hsv_casadi.core.params import AeroCoefficients


@pytest.mark.parametrize("gamma_deg", [0.0, 1.0])
def test_throttle_failure_names_the_asked_speed_altitude_and_flight_path_angle(gamma_deg):
    with pytest.raises(TrimInfeasibleError) as err:
        trim(4590.28, 49000.0, math.radians(gamma_deg))
    assert err.value.reason == "throttle"
    assert f"at V = 4590.28 m/s, h = 49000 m, gamma = {gamma_deg:g} deg" in str(err.value)


@pytest.mark.parametrize("offset", [0.0224, 0.2])
def test_a_flat_rich_thrust_branch_is_a_throttle_limit_at_any_beta(offset):
    """thrust_rich_slope = 0 is in its band (either sign): above the lean branch no beta reaches the thrust (the
    needed C_T is 0.0351, above or below the flat branch's offset), so the needed beta is inf, never -inf, and the
    trim is refused as the throttle limit above throttle_max, with the point and alpha."""
    flat = dataclasses.replace(AeroCoefficients(), thrust_rich_slope=0.0, thrust_rich_offset=offset)
    with pytest.raises(TrimInfeasibleError) as err:
        trim(4590.28, 48000.0, aero=flat)  # beta 3.77 with the paper's fit
    assert err.value.reason == "throttle"
    assert str(err.value).startswith("trim throttle beta = inf is outside the range of the C_T fit [0, 2] (needed > "
                                     "throttle_max = 2) at V = 4590.28 m/s, h = 48000 m, gamma = 0 deg, alpha = ")
