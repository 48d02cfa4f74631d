import math

import numpy as np
import pytest

from hsv_casadi.core.model import NP, NU, NX, vehicle_model
from hsv_casadi.core.params import (FOOT, SLUG, UNCERTAINTY_BOUNDS, UNCERTAINTY_NAMES, AeroCoefficients,
                               VehicleParams, describe)
from tests.reference_model import xdot as reference_xdot

X0 = np.array([4590.28, 33528.0, 0.0312, 0.01, 0.02, 0.4, 0.3])
U0 = np.array([0.5, -0.01, 0.03])


def test_si_constants_match_the_imperial_sources():
    P = VehicleParams()
    assert P.mass == pytest.approx(136_817.8, abs=0.1)
    assert P.pitch_inertia == pytest.approx(9.4907e6, rel=1e-4)
    assert P.reference_area == pytest.approx(334.73, abs=0.01)
    assert P.mean_chord == pytest.approx(24.384, abs=1e-9)
    assert P.gravitational_parameter == pytest.approx(3.9360e14, rel=1e-4)
    assert P.earth_radius == pytest.approx(6_371_386.8, abs=0.1)
    assert SLUG == pytest.approx(0.45359237 * 9.80665 / FOOT, rel=1e-15)


@pytest.mark.parametrize("obj", [VehicleParams(), AeroCoefficients()])
def test_every_constant_has_a_unit_and_a_source(obj):
    for row in describe(obj):
        assert row["source"], f"{row['name']} has no source"
        assert row["unit"], f"{row['name']} has no unit"


def test_params_reject_bad_values_and_unknown_names():
    with pytest.raises(ValueError, match="mass"):
        VehicleParams(mass=-1.0)
    with pytest.raises(ValueError, match="nozzle_arm"):
        VehicleParams(nozzle_arm=float("nan"))
    with pytest.raises(KeyError, match="valid names: mass"):
        VehicleParams().replace(wingspan=3.0)
    assert VehicleParams().replace(nozzle_arm=20.0).nozzle_arm == 20.0


def test_table1_bounds_are_in_eq42_order():
    assert UNCERTAINTY_NAMES == ("eps_CL_alpha", "eps_CD_alpha", "eps_CM_alpha", "eps_CM_q", "eps_CM_delta_e")
    assert UNCERTAINTY_BOUNDS[0] == (0.745, 1.255) and UNCERTAINTY_BOUNDS[3] == (0.475, 1.525)


def test_model_is_built_once_per_constant_set():
    assert vehicle_model() is vehicle_model() is vehicle_model(VehicleParams(), AeroCoefficients())
    assert vehicle_model(VehicleParams(nozzle_arm=20.0)) is not vehicle_model()


@pytest.mark.parametrize("p", [(1, 1, 1, 1, 1), (0.745, 1.12, 0.85, 1.525, 0.925), (1.255, 0.88, 1.15, 0.475, 1.075)])
@pytest.mark.parametrize("beta", [0.4, 1.3])
def test_dynamics_match_an_independent_implementation(p, beta):
    x = X0.copy()
    x[5] = beta
    got = np.asarray(vehicle_model().dynamics(x, U0, p)).ravel()
    want = np.array(reference_xdot(x, U0, p))
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)


def test_uncertainty_scales_each_coefficient():
    f = vehicle_model().forces
    base = [float(v) for v in f(X0, U0, np.ones(NP))]
    lifted = [float(v) for v in f(X0, U0, [1.2, 1, 1, 1, 1])]
    dragged = [float(v) for v in f(X0, U0, [1, 0.9, 1, 1, 1])]
    assert lifted[0] == pytest.approx(1.2 * base[0], rel=1e-14)
    assert dragged[1] == pytest.approx(0.9 * base[1], rel=1e-14)
    assert lifted[2] == base[2]  # thrust has no Table 1 multiplier


def test_thrust_fit_is_continuous_at_unit_throttle():
    f = vehicle_model().forces
    below = float(f(np.r_[X0[:5], 1 - 1e-12, 0], U0, np.ones(NP))[2])
    above = float(f(np.r_[X0[:5], 1 + 1e-12, 0], U0, np.ones(NP))[2])
    assert above == pytest.approx(below, rel=1e-9)


def test_output_is_speed_and_flight_path_angle():
    y = np.asarray(vehicle_model().output(X0)).ravel()
    np.testing.assert_array_equal(y, [X0[0], X0[3]])


def test_decomposition_reassembles_the_dynamics():
    """eqs. (7)-(11), (27)-(28): the split terms add back up to q_dot, gamma_dot and V_e_dot."""
    model = vehicle_model()
    p = [1.1, 0.95, 1.05, 0.8, 1.02]
    xd = np.asarray(model.dynamics(X0, U0, p)).ravel()
    V_r, V_r_dot = 4500.0, 0.7
    M_q, M_star, sigma_gamma, sigma_V, dT_dbeta = (float(v) for v in model.decomposition(X0, U0, p, V_r, V_r_dot))
    _, _, thrust, _, control_moment, _ = (float(v) for v in model.forces(X0, U0, p))
    P = model.params
    V, h, alpha, gamma, q, beta = X0[:6]
    assert M_q * q + M_star + control_moment / P.pitch_inertia == pytest.approx(xd[4], rel=1e-12)  # eq. (7)
    k = thrust / (P.mass * V)
    assert -k * gamma + k * (alpha + gamma) + sigma_gamma == pytest.approx(xd[3], rel=1e-12)  # eq. (9)
    A_mV, b_V = -0.09, 0.3  # eq. (27); the identity holds for any A_m, b
    r = h + P.earth_radius
    V_e = V - V_r
    rhs = A_mV * V_e + b_V * (dT_dbeta * beta / (b_V * P.mass)
                              - (2 * P.gravitational_parameter * math.sin(gamma) / (b_V * r**2) + A_mV / b_V) * V_e
                              + sigma_V / b_V)
    assert rhs == pytest.approx(xd[0] - V_r_dot, rel=1e-12)


def test_function_signatures():
    m = vehicle_model()
    assert m.dynamics.size1_in(0) == NX and m.dynamics.size1_in(1) == NU and m.dynamics.size1_in(2) == NP
    assert m.dynamics.name_out() == ["xdot"]
    assert m.forces.name_out() == ["lift", "drag", "thrust", "pitching_moment", "control_moment", "dynamic_pressure"]
