"""The three L1 loops: equilibrium at trim, isolated tracking on known linear plants, bounds."""
import casadi as ca
import numpy as np
import pytest
import scipy.signal

from hsv_casadi.control import design
from hsv_casadi.core import lti
from hsv_casadi.control.controller import AUX_NAMES, ControllerSettings, build_controller
from hsv_casadi.control.design import flight_path_loop, pitch_loop, velocity_loop
from hsv_casadi.control.loop import loop_step
from trim import trim

DT = 1e-3


def _isolated_run(loop, A_p, B_p, d, r, T, x0=None, omega0=1.0):
    """Loop + exact-ZOH linear plant x_dot = A_p x + B_p u + d, rolled by mapaccum; returns (t, x, u, estimates)."""
    ls = loop_step(loop, DT)
    n = loop.n
    Ad, Bd, _, _ = lti.discretize(A_p, np.column_stack([B_p, d]), np.eye(n), np.zeros((n, 2)), DT)
    s = ca.SX.sym("s", ls.step.size1_in(0))
    x = ca.SX.sym("x", n)
    u = ls.command(s)
    s_next, _ = ls.step(s, x, r, u)
    x_next = ca.mtimes(ca.DM(Ad), x) + ca.mtimes(ca.DM(Bd), ca.vertcat(u, 1.0))
    X = ca.vertcat(x, s)
    F = ca.Function("f", [X], [ca.vertcat(x_next, s_next), ca.vertcat(u, s)]).mapaccum(int(T / DT))
    x0 = np.zeros(n) if x0 is None else np.asarray(x0, float)
    s0 = np.zeros(ls.step.size1_in(0))
    s0[ls.layout["x_hat"]] = x0
    s0[ls.layout["omega"]] = omega0
    X, OUT = (np.asarray(v) for v in F(np.r_[x0, s0]))
    t = np.arange(1, X.shape[1] + 1) * DT
    return t, X[:n], OUT[0], OUT[1:], ls


def _ideal_response(loop, t, r):
    """x_ref = k_g c (sI - A_m)^-1 b C(s) r: the L1 reference system for a plant that equals the model."""
    A, b, c = loop.matrices()
    Hn, Hd = scipy.signal.ss2tf(A, b, c, np.zeros((1, 1)))
    Cn, Cd = design.C_filter(loop.feedback_gain, np.array(loop.D_num), np.array(loop.D_den))
    sys = scipy.signal.lti(np.polymul(Hn[0], Cn) * loop.k_g, np.polymul(Hd, Cd))
    return scipy.signal.step(sys, T=t)[1] * r


# Durations cover the settling of each reference system (slowest poles: pitch -1.3, flight path -0.23,
# velocity -0.09 and C_V = 0.1 / (s + 0.1)).
@pytest.mark.parametrize("make, A_p, B_p, T", [
    (pitch_loop, [[0, 1], [-1.3, -1.8]], [0, 1], 30.0),
    (flight_path_loop, [[-0.24]], [0.03], 80.0),
    (velocity_loop, [[-0.09]], [0.3], 200.0),
])
def test_loop_follows_its_reference_system_on_the_nominal_plant(make, A_p, B_p, T):
    loop = make()
    r = 0.05
    A_p, B_p = np.array(A_p, float), np.array(B_p, float)
    t, x, u, _, _ = _isolated_run(loop, A_p, B_p, np.zeros(loop.n), r, T)
    ideal = _ideal_response(loop, t, r)
    assert np.max(np.abs(x[0] - ideal)) < 0.01 * r  # fast adaptation recovers the reference system
    assert abs(x[0, -1] - r) < 1e-3 * r


@pytest.mark.parametrize("make, A_p, B_p, d, omega0, T", [
    (pitch_loop, [[0, 1], [0.5, -0.3]], [0, 1.4], [0, 0.03], 1.0, 30.0),  # unstable pitch, 40 % more control power
    (flight_path_loop, [[0.02]], [0.045], [0.001], 1.0, 80.0),  # unstable, lift-like gain, bias
    (velocity_loop, [[0.01]], [8.0], [-1.5], 27.0, 200.0),  # thrust-like gain, drag bias
])
def test_loop_tracks_on_an_uncertain_linear_plant(make, A_p, B_p, d, omega0, T):
    loop = make()
    r = 0.05
    t, x, u, est, ls = _isolated_run(loop, np.array(A_p, float), np.array(B_p, float), np.array(d, float), r, T,
                                     omega0=omega0)
    assert abs(x[0, -1] - r) < 1e-3 * r  # converges to the reference despite instability and bias
    assert np.max(x[0]) < 1.3 * r  # bounded overshoot
    for name in ("omega", "chi", "sigma"):  # estimates stayed in their projection sets
        lo, hi = getattr(loop.bounds, name)
        v = est[ls.layout[name]]
        assert v.min() >= lo and v.max() <= hi


def test_design_numbers_are_the_papers():
    p, g, v = pitch_loop(), flight_path_loop(), velocity_loop()
    assert (p.adaptation_gain, p.feedback_gain, g.adaptation_gain, g.feedback_gain, v.adaptation_gain,
            v.feedback_gain) == (150000.0, 3.0, 120000.0, 12.0, 30000.0, 0.1)
    assert p.A_m == ((0.0, 1.0), (-1.3, -1.8)) and g.A_m == ((-0.24,),) and v.A_m == ((-0.09,),)
    assert g.b == (0.03,) and v.b == (0.3,)
    assert p.k_g == pytest.approx(1.3) and g.k_g == pytest.approx(8.0) and v.k_g == pytest.approx(0.3)
    np.testing.assert_allclose(p.P @ np.array(p.A_m) + np.array(p.A_m).T @ p.P, -np.eye(2), atol=1e-12)


@pytest.mark.parametrize("kappa", [0.0, 0.5, 1.0])
def test_controller_rests_at_trim(kappa):
    point = trim(4590.28, 33528.0, 0.0, kappa)
    ctrl = build_controller()
    c0 = ctrl.initial_state(point.x, point.u, kappa, point.V, 0.0)
    c1, u, aux = (np.asarray(v).ravel() for v in ctrl.step(c0, point.x, point.V, 0.0, kappa))
    np.testing.assert_allclose(u, point.u, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(c1, c0, rtol=1e-10, atol=1e-14)
    aux = dict(zip(AUX_NAMES, aux))
    assert aux["sat_elevator"] == aux["sat_nozzle"] == aux["sat_throttle"] == 0.0


def test_controller_is_built_once():
    assert build_controller() is build_controller(ControllerSettings())
    assert build_controller(ControllerSettings(dt=5e-4)) is not build_controller()


def test_settings_validation():
    with pytest.raises(ValueError, match="norm"):
        ControllerSettings(norm="peak")
    with pytest.raises(ValueError, match="dt"):
        ControllerSettings(dt=0.1)


def test_an_initial_estimate_on_its_projection_bound_is_inside_the_closed_set(nominal_trim):
    """The projection sets are closed intervals: an initial omega_hat exactly on either bound is accepted, one ulp
    beyond it is refused (naming the bound)."""
    import dataclasses

    from hsv_casadi.core.errors import InputRangeError

    pt = nominal_trim
    base = build_controller()
    omega0 = float(base.initial_state(pt.x, pt.u, pt.kappa, pt.V, pt.gamma)[base.layout["pitch.omega"]][0])
    lo, hi = base.settings.pitch.bounds.omega
    assert lo < omega0 < hi
    for bounds, ok in (((omega0, hi), True), ((lo, omega0), True),
                       ((np.nextafter(omega0, np.inf), hi), False), ((lo, np.nextafter(omega0, -np.inf)), False)):
        pitch = dataclasses.replace(base.settings.pitch,
                                    bounds=dataclasses.replace(base.settings.pitch.bounds, omega=bounds))
        ctrl = build_controller(dataclasses.replace(base.settings, pitch=pitch))
        if ok:
            c0 = ctrl.initial_state(pt.x, pt.u, pt.kappa, pt.V, pt.gamma)
            assert c0[ctrl.layout["pitch.omega"]][0] == omega0
        else:
            with pytest.raises(InputRangeError, match="initial pitch omega_hat"):
                ctrl.initial_state(pt.x, pt.u, pt.kappa, pt.V, pt.gamma)
