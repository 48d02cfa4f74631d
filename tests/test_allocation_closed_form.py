"""Closed-form allocation, eq. (35), and the kappa filter, eqs. (36)-(37)."""
import math

import casadi as ca
import numpy as np
import pytest

from allocation.closed_form import AllocationGuards, allocate, closed_form_allocation_function
from hsv_casadi.control.kappa_filter import (KappaFilterSettings, filter_kappa, kappa_filter_state_space,
                                             kappa_filter_steady_state, kappa_filter_step_function)
from hsv_casadi.core.lti import cascade_filter_state_space, simulate_zoh, zoh_discretize
from hsv_casadi.core.errors import InputRangeError
from hsv_casadi.core.params import VehicleParams

# Round-number geometry: q_bar S c_bar c_e = 0.1 q_bar N m/rad, T l = 4 T N m.
SIMPLE = VehicleParams().replace(reference_area=2.0, mean_chord=0.5, elevator_coefficient=0.1, nozzle_arm=4.0)
P = VehicleParams()
# Mach 15 cruise (h = 33528 m, V = 4590.28 m/s): q_bar from eq. (3); thrust of the order of the trim value.
RHO = 1.2266 * math.exp(-33528.0 / 7315.2)
V = 4590.28
QBAR = 0.5 * RHO * V**2
THRUST = 2.0e5


def elevator_effectiveness(p, qbar):
    return qbar * p.reference_area * p.mean_chord * p.elevator_coefficient


# ---------------------------------------------------------------- eq. (35) values

def test_hand_computed_values_simple_geometry():
    # dM = 10 N m, kappa = 0.25, q_bar = 1000 Pa, T = 50 N:
    # delta_e = 10 * 0.75 / (1000 * 2 * 0.5 * 0.1) = 0.075 rad;  sin(phi) = 2.5 / (50 * 4) = 0.0125.
    r = allocate(10.0, 0.25, 1000.0, 50.0, SIMPLE)
    assert abs(float(r.delta_e) - 0.075) < 1e-12
    assert abs(float(r.phi) - math.asin(0.0125)) < 1e-12
    assert abs(float(r.sin_phi_unclipped) - 0.0125) < 1e-12
    assert not r.saturated_elevator and not r.saturated_nozzle
    # The CasADi Function itself gives the same numbers.
    out = closed_form_allocation_function(SIMPLE)(10.0, 0.25, 1000.0, 50.0)
    assert abs(float(out[0]) - 0.075) < 1e-12 and abs(float(out[1]) - math.asin(0.0125)) < 1e-12
    assert float(out[4]) == 0.0 and float(out[5]) == 0.0


def test_paper_form_with_rho_and_V_matches():
    # Eq. (35) as printed: delta_e = 2 dM (1 - kappa) / (rho V^2 S c_bar c_e).
    dM, kappa = 2.0e6, 0.4
    r = allocate(dM, kappa, QBAR, THRUST, P)
    de_paper = 2 * dM * (1 - kappa) / (RHO * V**2 * P.reference_area * P.mean_chord * P.elevator_coefficient)
    phi_paper = math.asin(dM * kappa / (THRUST * P.nozzle_arm))
    assert abs(float(r.delta_e) - de_paper) < 1e-12
    assert abs(float(r.phi) - phi_paper) < 1e-12


def test_kappa_zero_all_elevator():
    dM = np.array([-3.0e6, -1.0, 0.0, 5.0e5, 3.0e6])
    r = allocate(dM, 0.0, QBAR, THRUST)
    assert np.all(r.phi == 0.0)
    np.testing.assert_allclose(r.delta_e, dM / elevator_effectiveness(P, QBAR), rtol=1e-14, atol=0)
    np.testing.assert_allclose(r.achieved_moment, dM, rtol=1e-12, atol=1e-9)


def test_kappa_one_all_nozzle():
    dM = np.array([-1.0e6, 0.0, 2.0e5, 1.0e6])
    r = allocate(dM, 1.0, QBAR, THRUST)
    assert np.all(r.delta_e == 0.0)
    np.testing.assert_allclose(r.phi, np.arcsin(dM / (THRUST * P.nozzle_arm)), rtol=1e-14, atol=0)
    np.testing.assert_allclose(r.achieved_moment, dM, rtol=1e-12, atol=1e-9)


def test_achieved_moment_equals_demand_unless_saturated():
    rng = np.random.default_rng(0)
    n = 2000
    dM = rng.uniform(-2.0e7, 2.0e7, n)
    kappa = rng.uniform(0.0, 1.0, n)
    qbar = rng.uniform(2.0e4, 2.0e5, n)
    T = rng.uniform(1.0e5, 5.0e5, n)
    r = allocate(dM, kappa, qbar, T)
    ok = ~r.saturated
    assert 200 < ok.sum() < n  # both regimes are exercised
    np.testing.assert_allclose(r.achieved_moment[ok], dM[ok], rtol=1e-12, atol=1e-6)
    # Clipping only ever removes moment: same sign, smaller magnitude.
    sat = r.saturated
    assert np.all(np.sign(r.achieved_moment[sat]) == np.sign(dM[sat]))
    assert np.all(np.abs(r.achieved_moment[sat]) < np.abs(dM[sat]))


def test_monotone_in_kappa():
    kappa = np.linspace(0.0, 1.0, 101)
    r = allocate(1.0e6, kappa, QBAR, THRUST)
    assert not r.saturated.any()
    assert np.all(np.diff(r.delta_e) < 0) and np.all(np.diff(r.phi) > 0)
    r = allocate(-1.0e6, kappa, QBAR, THRUST)
    assert np.all(np.diff(r.delta_e) > 0) and np.all(np.diff(r.phi) < 0)


# ---------------------------------------------------------------- saturation and domain

def test_elevator_saturation_flag_and_clip():
    eff = elevator_effectiveness(P, QBAR)
    lim = P.elevator_limit
    dM = np.array([1.5, -1.5, 1 - 1e-9, -(1 - 1e-9)]) * lim * eff
    r = allocate(dM, 0.0, QBAR, THRUST)
    np.testing.assert_array_equal(r.saturated_elevator, [True, True, False, False])
    assert r.delta_e[0] == lim and r.delta_e[1] == -lim
    np.testing.assert_allclose(r.delta_e_unclipped[:2], [1.5 * lim, -1.5 * lim], rtol=1e-14)
    assert np.all(np.abs(r.delta_e[2:]) < lim)
    assert not r.saturated_nozzle.any()


def test_nozzle_saturation_within_arcsin_domain():
    Tl = THRUST * P.nozzle_arm
    s = 0.5 * (math.sin(P.nozzle_limit) + 1.0)  # past the nozzle limit, inside [-1, 1]
    r = allocate(np.array([s, -s]) * Tl, 1.0, QBAR, THRUST)
    np.testing.assert_array_equal(r.saturated_nozzle, [True, True])
    np.testing.assert_array_equal(r.nozzle_authority_exceeded, [False, False])
    np.testing.assert_array_equal(r.phi, [P.nozzle_limit, -P.nozzle_limit])


def test_arcsin_domain_exceeded_returns_clipped_finite_output():
    Tl = THRUST * P.nozzle_arm
    dM = np.array([3.0, -3.0]) * Tl / 0.5
    r = allocate(dM, 0.5, QBAR, THRUST)  # kappa dM / (T l) = +-3
    np.testing.assert_allclose(r.sin_phi_unclipped, [3.0, -3.0], rtol=1e-14)
    assert np.all(np.isfinite(r.phi))
    np.testing.assert_array_equal(r.phi, [P.nozzle_limit, -P.nozzle_limit])
    assert r.saturated_nozzle.all() and r.nozzle_authority_exceeded.all()


def test_zero_thrust_and_zero_dynamic_pressure_guards():
    f = closed_form_allocation_function(P)
    out = [float(o) for o in f(1.0e6, 0.3, QBAR, 0.0)]
    assert out[1] == 0.0 and out[3] == 0.0 and out[5] == 1.0  # phi = 0, flagged: nozzle share lost
    assert out[4] == 0.0 and all(math.isfinite(o) for o in out)
    out = [float(o) for o in f(1.0e6, 0.0, QBAR, 0.0)]
    assert out[5] == 0.0  # nothing asked of the nozzle: no saturation
    out = [float(o) for o in f(0.0, 0.5, 0.0, 0.0)]  # 0/0 in both branches of eq. (35)
    assert all(math.isfinite(o) for o in out) and out[4] == 0.0 and out[5] == 0.0
    r = allocate(1.0e6, 0.3, 0.0, THRUST)
    assert float(r.delta_e) == 0.0 and bool(r.saturated_elevator)
    assert float(r.achieved_moment) == pytest.approx(0.3e6, rel=1e-12)


def test_custom_guard_threshold_applies():
    g = AllocationGuards(min_nozzle_authority=1e9)  # above T l = 8e5 N m: nozzle treated as dead
    r = allocate(1.0e5, 0.5, QBAR, THRUST, P, g)
    assert float(r.phi) == 0.0 and bool(r.saturated_nozzle)


# ---------------------------------------------------------------- input checks

@pytest.mark.parametrize("kappa", [1.2, -0.1, [0.5, 1.0001]])
def test_kappa_out_of_range_raises(kappa):
    with pytest.raises(InputRangeError, match=r"kappa.*\[0, 1\]"):
        allocate(1.0e6, kappa, QBAR, THRUST)


@pytest.mark.parametrize("arg", ["delta_M", "kappa", "dynamic_pressure", "thrust"])
def test_nan_raises_naming_argument(arg):
    kw = dict(delta_M=1.0e6, kappa=0.5, dynamic_pressure=QBAR, thrust=THRUST)
    kw[arg] = [1.0, float("nan")] if arg != "kappa" else [0.5, float("nan")]
    with pytest.raises(InputRangeError, match=rf"^{arg} is NaN"):
        allocate(**kw)


@pytest.mark.parametrize("arg", ["dynamic_pressure", "thrust"])
def test_negative_qbar_or_thrust_raises(arg):
    kw = dict(delta_M=1.0e6, kappa=0.5, dynamic_pressure=QBAR, thrust=THRUST)
    kw[arg] = -1.0
    with pytest.raises(InputRangeError, match=rf"^{arg} = -1"):
        allocate(**kw)


def test_broadcasting_and_saturated_count():
    dM = np.linspace(-5.0e7, 5.0e7, 11)[:, None]
    kappa = np.array([0.0, 0.5, 1.0])[None, :]
    r = allocate(dM, kappa, QBAR, THRUST)
    assert r.delta_e.shape == (11, 3) and r.saturated.shape == (11, 3)
    n_sat = int(r.saturated.sum())
    assert 0 < n_sat < 33
    assert allocate([], 0.5, QBAR, THRUST).delta_e.shape == (0,)
    with pytest.raises(InputRangeError, match="broadcast"):
        allocate([1.0, 2.0], [0.1, 0.2, 0.3], QBAR, THRUST)


# ---------------------------------------------------------------- CasADi Function

def test_function_cached_named_and_embeddable(tmp_path, monkeypatch):
    f = closed_form_allocation_function(P)
    assert f is closed_form_allocation_function(VehicleParams())
    assert f.name_in() == ["delta_M", "kappa", "dynamic_pressure", "thrust"]
    assert f.name_out() == ["delta_e", "phi", "delta_e_unclipped", "sin_phi_unclipped",
                            "saturated_elevator", "saturated_nozzle"]
    x = ca.MX.sym("x", 4)
    g = ca.Function("g", [x], [f(x[0], x[1], x[2], x[3])[0]])  # symbolic embedding
    assert float(g([1.0e6, 0.0, QBAR, THRUST])) == pytest.approx(1.0e6 / elevator_effectiveness(P, QBAR), rel=1e-14)
    monkeypatch.chdir(tmp_path)  # generate() writes into the working directory
    f.generate("closed_form_allocation.c")
    assert "closed_form_allocation" in (tmp_path / "closed_form_allocation.c").read_text()


# ---------------------------------------------------------------- kappa filter

def test_kappa_filter_realization_matches_eq36():
    s = KappaFilterSettings()
    assert (s.omega_first, s.omega_second, s.damping) == (1.0, 0.2, 1.0)
    A, B, C, D = kappa_filter_state_space(s)
    assert A.shape == (3, 3) and B.shape == (3, 1) and C.shape == (1, 3) and D.shape == (1, 1)
    assert (-C @ np.linalg.solve(A, B) + D)[0, 0] == pytest.approx(1.0, abs=1e-14)  # DC gain
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(A).real), [-1.0, -0.2, -0.2], atol=1e-7)
    for w in (0.05, 0.3, 2.0):
        s_ = 1j * w
        G = (C @ np.linalg.solve(s_ * np.eye(3) - A, B) + D)[0, 0]
        F = 1.0 / (s_ + 1.0) * 0.04 / (s_**2 + 0.4 * s_ + 0.04)
        assert abs(G - F) < 1e-13


def test_zoh_discretize_refuses_a_non_square_a_by_name():
    """A 2 x 3 A has no state count: refused as an input (one line naming A and the shape it needs), not a NumPy
    reshape error."""
    with pytest.raises(InputRangeError, match=r"A must have shape \(2, 2\) consistent with the other matrices, "
                                              r"got \(2, 3\)"):
        zoh_discretize(np.zeros((2, 3)), np.zeros(2), 0.1)


def test_kappa_filter_discrete_dc_gain_and_zoh_exact():
    A, B, C, _ = kappa_filter_state_space()
    dt = 0.05
    Ad, Bd = zoh_discretize(A, B, dt)
    assert (C @ np.linalg.solve(np.eye(3) - Ad, Bd))[0, 0] == pytest.approx(1.0, abs=1e-12)
    # Sampled step response equals the continuous one, z(t) = A^-1 (e^{At} - I) B.
    from scipy.linalg import expm
    z = simulate_zoh(Ad, Bd, np.ones(401), np.zeros(3))
    for k in (1, 17, 200, 400):
        exact = np.linalg.solve(A, (expm(A * k * dt) - np.eye(3)) @ B)[:, 0]
        np.testing.assert_allclose(z[k], exact, rtol=0, atol=1e-13)


def test_simulate_zoh_matches_explicit_loop():
    rng = np.random.default_rng(3)
    Ad = 0.5 * rng.standard_normal((3, 3))
    Ad *= 0.95 / max(abs(np.linalg.eigvals(Ad)))
    Bd = rng.standard_normal((3, 2))
    u = rng.standard_normal((1000, 2))
    z0 = rng.standard_normal(3)
    ref = np.empty((1000, 3))
    ref[0] = z0
    for k in range(999):
        ref[k + 1] = Ad @ ref[k] + Bd @ u[k]
    np.testing.assert_allclose(simulate_zoh(Ad, Bd, u, z0), ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize("u", [0.7, [0.7], [[0.7]]])
def test_simulate_zoh_of_one_held_sample_is_the_initial_state(u):
    """One input sample, as a scalar, a length-1 history or a 1 x 1 one: the history holds n = 1 state, z0 itself (the
    last input never affects z), whatever the sample's value."""
    Ad, Bd, z0 = np.array([[0.9, 0.1], [0.0, 0.8]]), np.array([[1.0], [2.0]]), np.array([0.3, -0.4])
    z = simulate_zoh(Ad, Bd, u, z0)
    assert z.shape == (1, 2) and z.tolist() == [z0.tolist()]


def _unclipped_step(settings, dt=0.01, duration=150.0):
    A, B, C, _ = cascade_filter_state_space(settings.omega_first, settings.omega_second, settings.damping)
    Ad, Bd = zoh_discretize(A, B, dt)
    n = int(round(duration / dt)) + 1
    return simulate_zoh(Ad, Bd, np.ones(n), np.zeros(3)) @ C[0]


def test_kappa_step_response_monotone_no_overshoot():
    y = _unclipped_step(KappaFilterSettings())
    assert np.all(np.diff(y) >= -1e-15)
    assert y.max() <= 1.0 + 1e-12 and y[-1] > 1.0 - 1e-6
    # The check has teeth: an underdamped second-order factor overshoots.
    y_under = _unclipped_step(KappaFilterSettings(damping=0.3))
    assert y_under.max() > 1.1


def test_kappa_filter_mode_transition_stays_in_unit_interval():
    # Section 4.3: kappa = 0.2, +0.6 at 280 s, -0.3 at 550 s.
    dt = 0.02
    t = np.arange(0.0, 900.0 + dt / 2, dt)
    cmd = 0.2 + 0.6 * (t >= 280.0) - 0.3 * (t >= 550.0)
    y = filter_kappa(cmd, dt)
    assert y[0] == pytest.approx(0.2, abs=1e-15)
    assert np.all((y >= 0.0) & (y <= 1.0))
    assert y[np.searchsorted(t, 549.0)] == pytest.approx(0.8, abs=1e-6)
    assert y[-1] == pytest.approx(0.5, abs=1e-6)
    assert np.all(np.diff(y[(t > 280) & (t < 550)]) >= -1e-15)  # rising without overshoot


def test_kappa_step_function_matches_vectorized_and_clips():
    dt = 0.05
    f = kappa_filter_step_function(dt)
    assert f is kappa_filter_step_function(dt, KappaFilterSettings())
    assert f.name_in() == ["z", "kappa_cmd"] and f.name_out() == ["z_next", "kappa_filtered"]
    cmd = np.r_[np.zeros(20), np.ones(300), 0.4 * np.ones(300)]
    F = f.mapaccum("F", cmd.size, 1)
    _, y = F(kappa_filter_steady_state(0.0), cmd.reshape(1, -1))
    np.testing.assert_allclose(np.asarray(y).ravel(), filter_kappa(cmd, dt, 0.0), rtol=0, atol=1e-12)
    # Output is clipped to [0, 1] even from a state outside it.
    _, y_hi = f([1.5, 1.5, 0.0], 1.0)
    _, y_lo = f([-0.5, -0.5, 0.0], 0.0)
    assert float(y_hi) == 1.0 and float(y_lo) == 0.0
    np.testing.assert_array_equal(kappa_filter_steady_state(0.3), [0.3, 0.3, 0.0])


@pytest.mark.parametrize("changed", [{"omega_first": 0.5}, {"omega_second": 0.35}, {"damping": 0.6}])
def test_every_kappa_filter_setting_reaches_the_realization_the_step_function_and_the_history(changed):
    """A non-default KappaFilterSettings field changes F_p everywhere it is used: the realization's frequency
    response, the step function and filter_kappa all follow eq. (36) written with the new constants (a setting
    that one of them ignores gives the default filter there and fails)."""
    from scipy.linalg import expm

    s = KappaFilterSettings(**changed)
    w1, w2, eps = s.omega_first, s.omega_second, s.damping
    A, B, C, D = kappa_filter_state_space(s)
    for w in (0.05, 0.3, 2.0):
        s_ = 1j * w
        G = (C @ np.linalg.solve(s_ * np.eye(3) - A, B) + D)[0, 0]
        assert abs(G - w1 / (s_ + w1) * w2**2 / (s_**2 + 2 * eps * w2 * s_ + w2**2)) < 1e-13
    # Step of 0.5 from rest at 0: sampled at k dt the ZOH output is the continuous step response exactly.
    dt, n = 0.05, 600
    # Controllable canonical form of 0.5 w1 w2^2 / ((s + w1)(s^2 + 2 eps w2 s + w2^2)) (not the project's cascade
    # form), stepped exactly: z_{k+1} = e^{A_c dt} z_k + A_c^-1 (e^{A_c dt} - I) B_c for the held unit input.
    den = np.polymul([1, w1], [1, 2 * eps * w2, w2**2])
    A_c = np.vstack([np.eye(3)[1:], -den[:0:-1]])
    B_c, C_c = np.array([0.0, 0.0, 1.0]), np.array([0.5 * w1 * w2**2, 0.0, 0.0])
    Ad_c = expm(A_c * dt)
    Bd_c = np.linalg.solve(A_c, (Ad_c - np.eye(3)) @ B_c)
    z, y_exact = np.zeros(3), np.empty(n)
    for k in range(n):
        y_exact[k] = C_c @ z
        z = Ad_c @ z + Bd_c
    cmd = np.full(n, 0.5)
    history = filter_kappa(np.r_[0.0, cmd], dt, 0.0, s)[1:]  # the first sample is the rest state
    np.testing.assert_allclose(history, y_exact, rtol=0, atol=1e-9)
    f = kappa_filter_step_function(dt, s)
    _, y = f.mapaccum("F", n + 1, 1)(kappa_filter_steady_state(0.0), np.r_[0.0, cmd].reshape(1, -1))
    np.testing.assert_allclose(np.asarray(y).ravel()[1:], y_exact, rtol=0, atol=1e-9)
    default = filter_kappa(np.r_[0.0, cmd], dt, 0.0)[1:]
    assert np.max(np.abs(default - y_exact)) > 1e-3  # the changed setting matters at this resolution


def test_kappa_filter_input_errors():
    with pytest.raises(InputRangeError, match=r"kappa_cmd.*\[0, 1\]"):
        filter_kappa([0.0, 1.5], 0.01)
    with pytest.raises(InputRangeError, match=r"^dt"):
        kappa_filter_step_function(0.0)
    with pytest.raises(InputRangeError, match="damping"):
        KappaFilterSettings(damping=-1.0)
