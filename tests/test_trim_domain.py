"""Trim stays on the physical branch (|alpha| <= ALPHA_LIMIT) and explains failures with numbers from it."""
import math
import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hsv_casadi.core.errors import TrimInfeasibleError
from hsv_casadi.core.params import VehicleParams
from tests.reference_model import xdot as reference_xdot
from trim import trim
from trim.diagnosis import ALPHA_LIMIT


def _number(name: str, text: str) -> float:
    return float(re.search(rf"{name} = (-?[0-9.e+-]+)", text).group(1))


def test_issue_case_names_the_throttle_at_a_physical_alpha():
    """hsv trim --V 2000 --h 60000 used to report beta = -335.7 at alpha = 202 deg."""
    with pytest.raises(TrimInfeasibleError) as err:
        trim(2000.0, 60000.0)
    msg = str(err.value)
    assert err.value.reason == "throttle" and "needed > throttle_max = 2" in msg
    alpha, beta = math.radians(_number("alpha", msg)), _number("beta", msg)
    assert abs(alpha) <= ALPHA_LIMIT + math.radians(1e-3) and beta > 2  # alpha printed to 1e-3 deg
    # The reported throttle is the one whose thrust balances the drag there (V_dot = 0, independent model).
    x = [2000.0, 60000.0, alpha, 0.0, 0.0, beta, 0.0]
    assert abs(reference_xdot(x, [beta, 0.0, 0.0], [1] * 5)[0]) < 1e-3  # m/s^2, against g = 9.6


def test_lift_shortfall_is_reported_when_the_throttle_is_not_binding():
    with pytest.raises(TrimInfeasibleError) as err:
        trim(2000.0, 60000.0, params=VehicleParams(throttle_max=100.0))
    assert err.value.reason == "alpha_limit"
    assert re.search(r"carry only 4\.\d+ % of the effective weight", str(err.value))


def test_density_scale_height_in_km_gives_a_clean_failure():
    """--set density_scale_height=7.3152 (km for m): q_bar underflows to 0; used to be a ZeroDivisionError."""
    with pytest.raises(TrimInfeasibleError) as err:
        trim(4590.28, 33528.0, params=VehicleParams(density_scale_height=7.3152))
    assert err.value.reason == "alpha_limit"
    assert "q_bar = 0 Pa" in str(err.value) and "density_scale_height = 7.3152 m" in str(err.value)


@pytest.mark.parametrize("kwargs, reason", [
    (dict(V=2000.0, h=45000.0), "throttle"),
    (dict(V=2000.0, h=48000.0, gamma=math.radians(-3.0)), "alpha_limit"),
    (dict(kappa=1.0, params=VehicleParams(nozzle_arm=0.01)), "nozzle_authority"),
])
def test_failures_report_numbers_from_the_physical_branch(kwargs, reason):
    args = dict(V=4590.28, h=33528.0)
    args.update(kwargs)
    with pytest.raises(TrimInfeasibleError) as err:
        trim(**args)
    assert err.value.reason == reason
    m = re.search(r"alpha = (-?[0-9.]+) deg", str(err.value))
    assert m is None or abs(float(m.group(1))) <= math.degrees(ALPHA_LIMIT) + 1e-3


@settings(max_examples=40)
@given(V=st.floats(1500, 9000), h=st.floats(15000, 70000), gamma_deg=st.floats(-5, 5), kappa=st.floats(0, 1),
       throttle_max=st.sampled_from([2.0, 20.0, 100.0]))
def test_no_trim_outside_the_alpha_domain(V, h, gamma_deg, kappa, throttle_max):
    """With the throttle unbounded Newton would happily return alpha = 40 deg; the domain check refuses it."""
    try:
        t = trim(V, h, math.radians(gamma_deg), kappa, params=VehicleParams(throttle_max=throttle_max))
    except TrimInfeasibleError as err:
        m = re.search(r"alpha = (-?[0-9.]+) deg", str(err))
        assert m is None or abs(float(m.group(1))) <= math.degrees(ALPHA_LIMIT) + 1e-3, str(err)
        return
    assert abs(t.alpha) <= ALPHA_LIMIT
