"""Trim stays on the physical branch (|alpha| <= ALPHA_LIMIT) and explains failures with numbers from it."""
import math
import re

import numpy as np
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


def test_a_trim_whose_newton_start_lands_on_a_far_root_is_found_by_the_retry_from_the_physical_estimate(monkeypatch):
    """Elevator held at 0.225 rad at 9600 m/s, 42 km, on a vehicle whose nozzle may swing 70 deg: Newton from the
    closed-form start leaves the physical branch, and the retry from the physical estimate (docs/FIDELITY.md, domain
    of the trim) finds the trim, the nozzle at -61 deg carrying the moment the elevator overshoots.  The result is at
    rest in the independent model of eqs. (1)-(5), within every limit."""
    import trim.solver as solver

    retried = []
    estimate = solver.physical_estimate
    monkeypatch.setattr(solver, "physical_estimate", lambda *a: retried.append(a) or estimate(*a))
    params = VehicleParams().replace(nozzle_limit=math.radians(70.0))
    t = trim(9600.0, 42000.0, 0.0, fix_elevator=0.225, params=params)
    assert len(retried) == 1  # the usual starts gave no physical root: this is the retry's trim
    assert t.mode == "fixed_elevator" and t.delta_e == 0.225
    assert abs(t.alpha) <= ALPHA_LIMIT and 0.0 <= t.beta <= 2.0 and math.radians(-62.0) < t.phi < math.radians(-60.0)
    rate = reference_xdot(list(t.x), list(t.u), [1] * 5)
    assert abs(rate[0]) < 1e-9 and abs(rate[3]) < 1e-12 and abs(rate[4]) < 1e-12  # V_dot m/s^2, gamma_dot, q_dot


@pytest.mark.parametrize("nozzle_arm, kappa", [(0.5, 1.0), (0.8, 0.8)])
def test_the_nozzle_authority_ratio_is_the_elevator_only_trims_moment_over_the_nozzles_reach(nozzle_arm, kappa):
    """A nozzle too short to carry kappa of the trim moment: the message's |kappa Delta M / (T l)| is evaluated at the
    elevator-only trim, where phi = 0, so Delta M = q_bar S c_bar c_e delta_e and T = q_bar S C_T(beta), both from the
    independent model at that trim (itself at rest there)."""
    from tests.reference_model import S, cbar, ce, thrust

    with pytest.raises(TrimInfeasibleError) as err:
        trim(4590.28, 33528.0, 0.0, kappa, params=VehicleParams(nozzle_arm=nozzle_arm))
    assert err.value.reason == "nozzle_authority"
    elevator_only = trim(4590.28, 33528.0, 0.0, 0.0)
    x, u = list(elevator_only.x), list(elevator_only.u)
    assert u[2] == 0.0 and max(abs(r) for r in reference_xdot(x, u, [1] * 5)[2:5]) < 1e-12
    qbar = 0.5 * 1.2266 * math.exp(-x[1] / 7315.2) * x[0] ** 2
    ratio = kappa * abs(qbar * S * cbar * ce * u[1]) / (thrust(x) * nozzle_arm)
    assert ratio > 1.0
    assert _number(r"\|kappa Delta M / \(T l\)\|", str(err.value)) == pytest.approx(ratio, rel=5e-3)  # 3 digits


@pytest.mark.parametrize("gamma", [0.0, 0.02])
@pytest.mark.parametrize("kappa", [0.0, 0.3, 1.0])
def test_the_newton_start_is_the_closed_form_trim_near_the_solved_one(gamma, kappa):
    """The solver's start (lift balances effective gravity, thrust balances drag, the moment split by kappa) is
    within a few times its measured distance of the trim at the paper's condition, level and climbing: alpha
    2.6e-4, beta 3.5e-4, delta_e 4.6e-5, phi 8.0e-5 rad at most (an approximation: the thrust's lift and moment
    are left out)."""
    from hsv_casadi.core.model import vehicle_model
    from hsv_casadi.core.params import AeroCoefficients
    from trim.solver import _initial_guess

    model = vehicle_model(VehicleParams(), AeroCoefficients())
    start = _initial_guess(model, 4590.28, 33528.0, gamma, kappa, np.ones(model.n_parameters))
    point = trim(4590.28, 33528.0, gamma, kappa)
    off = np.abs(start - np.array([point.alpha, point.beta, point.delta_e, point.phi]))
    assert np.all(off <= [1e-3, 1e-3, 2e-4, 3e-4]), off
    assert start[3] == 0.0 if kappa == 0.0 else start[3] * point.phi > 0
