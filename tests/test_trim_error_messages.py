"""A refused trim names the flight condition it was asked for (issue 21, drawn mutant on trim/solver.py).

A level trim at 4590.28 m/s and 49 km needs throttle beta = 6.4 (README), outside the C_T fit's
[0, 2]: the error must carry reason ``throttle`` and the asked V, h and gamma in that order, since a
user reads the message to see which point of a sweep failed.
"""
import math

import pytest

from trim import trim
from hsv_casadi.core.errors import TrimInfeasibleError


@pytest.mark.parametrize("gamma_deg", [0.0, 1.0])
def test_throttle_failure_names_the_asked_speed_altitude_and_flight_path_angle(gamma_deg):
    with pytest.raises(TrimInfeasibleError) as err:
        trim(4590.28, 49000.0, math.radians(gamma_deg))
    assert err.value.reason == "throttle"
    assert f"at V = 4590.28 m/s, h = 49000 m, gamma = {gamma_deg:g} deg" in str(err.value)
