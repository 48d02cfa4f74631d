"""Reference generation of Section 4.1: commands, F_V (38), F_gamma (39), eqs. (40)-(41)."""
import dataclasses
import math

import numpy as np
import pytest

from hsv_casadi.core.errors import InputRangeError
from hsv_casadi.control.references import (
    ReferenceFilterSettings,
    ReferenceScenario,
    command_steps,
    discretize_reference_filters,
    flight_path_filter_state_space,
    reference_initial_state,
    reference_step_function,
    reference_trajectory,
    time_grid,
    velocity_filter_state_space,
)

DEG = math.pi / 180.0
SC = ReferenceScenario()


@pytest.fixture(scope="module")
def traj():
    return reference_trajectory(0.1, 1500.0, SC)


def test_default_scenario_in_radians():
    assert SC.V0 == 4590.28 and SC.gamma0 == 0.0
    assert SC.V_step_times == (100.0,) and SC.V_step_sizes == (500.0,)
    assert SC.gamma_step_times == (100.0, 350.0, 600.0)
    np.testing.assert_allclose(SC.gamma_step_sizes, np.radians([0.8, -1.1, 0.3]), rtol=1e-15)
    assert abs(sum(SC.gamma_step_sizes)) < 1e-17


@pytest.mark.parametrize("ss, w1, w2, eps", [
    (velocity_filter_state_space, 0.1, 0.02, 0.8),
    (flight_path_filter_state_space, 0.2, 0.03, 0.9),
])
def test_filters_match_eqs_38_39(ss, w1, w2, eps):
    A, B, C, D = ss(ReferenceFilterSettings())
    assert A.shape == (3, 3)
    assert (-C @ np.linalg.solve(A, B) + D)[0, 0] == pytest.approx(1.0, abs=1e-13)
    for w in (0.005, 0.03, 0.5):
        s = 1j * w
        G = (C @ np.linalg.solve(s * np.eye(3) - A, B) + D)[0, 0]
        F = w1 / (s + w1) * w2**2 / (s**2 + 2 * eps * w2 * s + w2**2)
        assert abs(G - F) < 1e-12 * abs(F) + 1e-15


def test_discrete_dc_gain_one():
    for Ad, Bd, C, _, _ in discretize_reference_filters(0.1).values():
        assert (C @ np.linalg.solve(np.eye(3) - Ad, Bd))[0, 0] == pytest.approx(1.0, abs=1e-10)


def test_command_steps_values():
    t = np.array([0.0, 99.99, 100.0, 349.99, 350.0, 599.99, 600.0, 1e4])
    V_c, g_c = command_steps(t, SC)
    np.testing.assert_array_equal(V_c, [4590.28, 4590.28] + [5090.28] * 6)
    np.testing.assert_allclose(g_c / DEG, [0, 0, 0.8, 0.8, -0.3, -0.3, 0.0, 0.0], atol=1e-12)
    V2, g2 = command_steps(t.reshape(2, 4), SC)  # any shape
    assert V2.shape == (2, 4) and np.array_equal(V2.ravel(), V_c)
    with pytest.raises(InputRangeError, match="^t has NaN"):
        command_steps([0.0, float("nan")], SC)


def test_initial_steady_state_and_step_times(traj):
    z_V0, z_g0 = reference_initial_state(SC)
    np.testing.assert_array_equal(z_V0, [SC.V0, SC.V0, 0.0])
    np.testing.assert_array_equal(z_g0, [0.0, 0.0, 0.0])
    assert traj.V_r[0] == SC.V0 and traj.V_r_dot[0] == 0.0
    t = traj.t
    before = t <= 100.0 + 1e-9  # output at t_k does not yet see the command at t_k (strictly proper)
    assert np.all(np.abs(traj.V_r[before] - SC.V0) < 1e-9) and np.all(np.abs(traj.V_r_dot[before]) < 1e-12)
    assert np.all(traj.gamma_r[before] == 0.0)
    # Against a run without steps: bit-identical up to 100 s, then the 500 m/s step shows
    # (first sample: ~500 w1 w2^2 dt^3 / 6 = 3.3e-6 m/s, far above rounding).
    flat = reference_trajectory(0.1, 1500.0, dataclasses.replace(SC, V_step_times=(), V_step_sizes=()))
    np.testing.assert_array_equal(flat.V_r[before], traj.V_r[before])
    k = np.searchsorted(t, 100.0) + 1
    assert traj.V_r[k] - flat.V_r[k] > 1e-6 and traj.gamma_r[k] > 0.0


def test_gamma_steps_take_effect_at_350_and_600(traj):
    t = traj.t
    for n_steps, t_next in ((1, 350.0), (2, 600.0)):
        partial = dataclasses.replace(SC, gamma_step_times=SC.gamma_step_times[:n_steps],
                                      gamma_step_sizes=SC.gamma_step_sizes[:n_steps])
        p = reference_trajectory(0.1, 1500.0, partial)
        same = t <= t_next + 1e-9
        np.testing.assert_array_equal(p.gamma_r[same], traj.gamma_r[same])
        k = np.searchsorted(t, t_next) + 1
        assert p.gamma_r[k] != traj.gamma_r[k]
        np.testing.assert_array_equal(p.V_r, traj.V_r)  # channels are independent


def test_final_values_after_settling(traj):
    assert abs(traj.V_r[-1] - (SC.V0 + 500.0)) < 1e-6
    assert abs(traj.gamma_r[-1] - SC.gamma0) < 1e-12
    assert abs(traj.V_r_dot[-1]) < 1e-8 and abs(traj.gamma_r_dot[-1]) < 1e-12
    # Figure 3 shape: gamma_r climbs to about +0.8 deg before the 350 s step (F_gamma, damping 0.9,
    # overshoots slightly: measured 0.8012 deg), then goes negative.
    assert 0.79 * DEG < traj.gamma_r[traj.t <= 350.0].max() < 0.81 * DEG
    assert traj.gamma_r.min() < -0.2 * DEG
    other = dataclasses.replace(SC, V0=4000.0, gamma0=0.01)
    o = reference_trajectory(0.5, 1500.0, other)
    assert o.V_r[0] == 4000.0 and abs(o.V_r[-1] - 4500.0) < 1e-6 and abs(o.gamma_r[-1] - 0.01) < 1e-12


def _max_central_difference_error(dt):
    r = reference_trajectory(dt, 1000.0, SC)
    err_V = np.abs((r.V_r[2:] - r.V_r[:-2]) / (2 * dt) - r.V_r_dot[1:-1]).max()
    err_g = np.abs((r.gamma_r[2:] - r.gamma_r[:-2]) / (2 * dt) - r.gamma_r_dot[1:-1]).max()
    return err_V, err_g, np.abs(r.V_r_dot).max(), np.abs(r.gamma_r_dot).max()


def test_exact_derivative_matches_numerical_derivative():
    eV1, eg1, VdMax, gdMax = _max_central_difference_error(0.1)
    eV2, eg2, _, _ = _max_central_difference_error(0.2)
    # Central differences err by dt^2/6 |y'''|: tiny against the derivative itself ...
    assert eV1 < 1e-4 * VdMax and eg1 < 1e-4 * gdMax
    # ... and second order in dt, which a derivative off by anything but O(dt^2) would not be.
    assert 3.5 < eV2 / eV1 < 4.5 and 3.5 < eg2 / eg1 < 4.5


def test_step_function_matches_vectorized_history(traj):
    dt = 0.1
    f = reference_step_function(dt)
    assert f is reference_step_function(dt, ReferenceFilterSettings())
    assert f.name_out() == ["z_V_next", "z_gamma_next", "V_r", "V_r_dot", "gamma_r", "gamma_r_dot"]
    n = 8000
    F = f.mapaccum("F", n, 2)
    z_V0, z_g0 = reference_initial_state(SC)
    out = F(z_V0, z_g0, traj.V_c[:n].reshape(1, -1), traj.gamma_c[:n].reshape(1, -1))
    for got, want, tol in ((out[2], traj.V_r, 1e-9), (out[3], traj.V_r_dot, 1e-11),
                           (out[4], traj.gamma_r, 1e-15), (out[5], traj.gamma_r_dot, 1e-16)):
        np.testing.assert_allclose(np.asarray(got).ravel(), want[:n], rtol=0, atol=tol)
    np.testing.assert_allclose(np.asarray(out[0])[:, -1], traj.z_V[n], rtol=0, atol=1e-9)


def test_time_grid_and_off_grid_step():
    t = time_grid(1.0, 0.1)
    assert t.size == 11 and t[-1] == pytest.approx(1.0)
    # A step between samples takes effect at the next sample.
    sc = dataclasses.replace(SC, V_step_times=(10.05,))
    r = reference_trajectory(0.1, 20.0, sc)
    assert r.V_c[np.searchsorted(r.t, 10.0)] == SC.V0 and r.V_c[np.searchsorted(r.t, 10.1)] == SC.V0 + 500.0


def test_scenario_and_argument_validation():
    with pytest.raises(InputRangeError, match="same length"):
        ReferenceScenario(gamma_step_times=(100.0, 200.0))
    with pytest.raises(InputRangeError, match="non-decreasing"):
        ReferenceScenario(V_step_times=(200.0, 100.0), V_step_sizes=(1.0, 2.0))
    with pytest.raises(InputRangeError, match="^V0"):
        ReferenceScenario(V0=-1.0)
    with pytest.raises(InputRangeError, match="^dt"):
        reference_trajectory(-0.1, 10.0, SC)
    with pytest.raises(InputRangeError, match="^duration"):
        reference_trajectory(0.1, float("nan"), SC)
    with pytest.raises(InputRangeError, match="omega_c2 = 0 rad/s is outside its valid range"):  # names the field set
        ReferenceFilterSettings(omega_c2=0.0)
    assert ReferenceScenario(V_step_times=[100.0]).V_step_times == (100.0,)  # lists normalized, hashable


@pytest.mark.parametrize("field, value", [("gamma_step_sizes", (0.01, math.nan, 0.0)),
                                          ("V_step_sizes", (math.inf,)), ("V_step_times", (math.nan,)),
                                          ("gamma_step_times", (100.0, 350.0, math.inf))])
def test_a_step_time_or_size_that_is_not_finite_is_refused_by_name(field, value):
    """NaN passes both the >= 0 and the non-decreasing test of the step times; it is refused by name."""
    with pytest.raises(InputRangeError, match=rf"^{field} must be finite, got \("):
        dataclasses.replace(SC, **{field: value})
