"""Loops of the real controllers linearized by AD (issue 22), checked against independent oracles:
python-control's margin and disk_margins on the same loop, the Jacobian of the generated closed-loop
step, a delay line built with python-control, the continuous pitch law of control/pitch_margins.py."""
import dataclasses

import casadi as ca
import numpy as np
import pytest
from scipy import signal as scipy_signal
from scipy.optimize import brentq

control = pytest.importorskip("control")

from hsv_casadi.control.closed_loop_function import closed_loop_function  # noqa: E402
from hsv_casadi.control.controller import AUX_NAMES, ControllerSettings  # noqa: E402
from hsv_casadi.control.design import pitch_loop  # noqa: E402
from hsv_casadi.control.loop_analysis import (LOOPS, build, cut_signal, loop_spec, loops_at,  # noqa: E402
                                              sampled_loop)
from hsv_casadi.control.loop_margins import frequency_response, loop_margins  # noqa: E402
from hsv_casadi.control.pitch_margins import pitch_loop_margins  # noqa: E402
from hsv_casadi.core.errors import InputRangeError  # noqa: E402


@pytest.fixture(scope="module")
def high_trim():
    from trim import trim
    return trim(5090.28, 49000.0)


def _oracle_grid(dt, m):
    """A log grid to the Nyquist frequency, denser around our crossovers (the FRD oracle interpolates)."""
    w = [np.logspace(-3, np.log10(np.pi / dt), 3000)[:-1]]
    w += [np.logspace(np.log10(v / 2), np.log10(min(2 * v, 0.99 * np.pi / dt)), 2000)
          for v in (m.gain_crossover, m.phase_crossover) if np.isfinite(v)]
    return np.unique(np.concatenate(w))


@pytest.mark.parametrize("name", ["baseline", "l1", "l1-scheduled"])
def test_cut_step_replays_the_step_exactly_and_feeds_the_cut_downstream(nominal_trim, name):
    pt = nominal_trim
    ctrl = build(name, pt)
    cut = cut_signal(ctrl.step, 2, AUX_NAMES.index("theta_c"))
    c0 = ctrl.initial_state(pt.x, pt.u, pt.kappa, pt.V, pt.gamma)
    c = c0 + 1e-4 * np.random.default_rng(1).standard_normal(c0.size) * np.maximum(np.abs(c0), 1e-3)
    x = np.asarray(pt.x) * (1 + 1e-4)
    a = [np.asarray(v).ravel() for v in ctrl.step(c, x, pt.V + 3, 0.001, 0.2)]
    theta_c = float(a[2][AUX_NAMES.index("theta_c")])
    b = [np.asarray(v).ravel() for v in cut(c, x, pt.V + 3, 0.001, 0.2, theta_c)]
    for p, q in zip(a, b):
        np.testing.assert_array_equal(p, q)  # the replayed graph is the step, bit for bit
    moved = [np.asarray(v).ravel() for v in cut(c, x, pt.V + 3, 0.001, 0.2, theta_c + 0.01)]
    assert moved[2][AUX_NAMES.index("theta_c")] == a[2][AUX_NAMES.index("theta_c")]  # upstream value kept
    assert np.abs(np.r_[moved[0] - a[0], moved[1] - a[1]]).max() > 0  # the pitch loop sees the cut


def test_sampled_pitch_loop_of_the_baseline_is_the_continuous_pitch_margins_loop(nominal_trim):
    """GM 0.318, PM 60.0 deg: the AD loop of the generated baseline step against the continuous law."""
    loop = sampled_loop("baseline", nominal_trim, "pitch")
    cont = pitch_loop_margins(nominal_trim)
    m = loop.margins
    assert loop.status == "ok"
    assert m.gain_margin == pytest.approx(0.318, abs=1e-3) and cont.gain_margin == pytest.approx(0.318, abs=1e-3)
    assert m.gain_margin == pytest.approx(cont.gain_margin, rel=2e-3)  # 0.3187 sampled, 0.3183 continuous
    assert round(np.degrees(m.phase_margin), 1) == round(np.degrees(cont.phase_margin), 1) == 60.0
    # the sampled loop loses omega_c * dt / 2 of phase to the zero-order hold (0.0625 deg at 2.18 rad/s)
    assert np.degrees(cont.phase_margin - m.phase_margin) == pytest.approx(
        np.degrees(m.gain_crossover * loop.dt / 2), abs=0.01)
    assert m.gain_crossover == pytest.approx(cont.gain_crossover, rel=1e-3)


@pytest.mark.parametrize("name,loop", [("baseline", "pitch"), ("baseline", "elevator"), ("l1", "elevator"),
                                       ("l1", "flight_path")])
def test_margins_equal_python_controls_margin_and_disk_margins_on_the_same_loop(nominal_trim, name, loop):
    L = sampled_loop(name, nominal_trim, loop)
    sys = L.to_statespace()
    m = L.margins
    w = _oracle_grid(L.dt, m)
    gm, pm, _, wgc = control.margin(control.frd(sys, w))
    assert m.gain_margin == pytest.approx(gm, rel=1e-5)
    assert np.degrees(m.phase_margin) == pytest.approx(pm, rel=1e-5)
    assert m.gain_crossover == pytest.approx(wgc, rel=1e-5)
    dm = control.disk_margins(sys, w)[0]
    assert m.disk_margin == pytest.approx(dm, rel=1e-3)
    assert m.disk_margin <= dm + 1e-12  # ours is refined between grid points: never larger
    # our frequency response against python-control's evaluation of the same system
    for v in (0.01, 1.0, 30.0, 1000.0):
        assert frequency_response(L.A, L.B, L.C, 0.0, v, L.dt)[0] == pytest.approx(
            complex(sys(np.exp(1j * v * L.dt))), rel=1e-9)


@pytest.mark.parametrize("name", ["baseline", "l1"])
def test_reconnected_loop_is_the_jacobian_of_the_generated_closed_loop_step(nominal_trim, name):
    """Every loop closed: A - B C equals d(X_next)/dX of closed_loop_function (RK4 plant) at rest."""
    pt = nominal_trim
    ctrl = build(name, pt)
    L = sampled_loop(name, pt, "elevator")
    F = closed_loop_function(ctrl)
    X = ca.SX.sym("X", F.size1_in(0))
    w = np.r_[pt.V, pt.gamma, pt.kappa, pt.p]
    J = np.asarray(ca.Function("J", [X], [ca.jacobian(F(X, w)[0], X)])(
        np.r_[pt.x, ctrl.initial_state(pt.x, pt.u, pt.kappa, pt.V, pt.gamma)]))
    A_cl = L.A - L.B @ L.C
    # The loop leaves out the controller's constant parts (the baseline's design held as state): the step
    # carries them unchanged, so their rows of J are the identity, and the loop is J on the other states.
    dynamic = np.r_[np.arange(7), 7 + ctrl.dynamic_indices()]
    constant = np.setdiff1d(np.arange(J.shape[0]), dynamic)
    assert constant.size == (12 if name == "baseline" else 0)
    np.testing.assert_array_equal(J[constant], np.eye(J.shape[0])[constant])
    J = J[np.ix_(dynamic, dynamic)]
    # RK4 against the exact zero-order hold: O((lambda dt)^5) with the 20 rad/s engine
    assert np.abs(A_cl - J).max() <= 1e-7 * max(1.0, np.abs(J).max())


def test_delay_periods_match_a_python_control_delay_line(nominal_trim):
    L = sampled_loop("l1", nominal_trim, "elevator")
    m = L.margins
    N = m.delay_periods
    assert m.delay_periods_checked and N == int(np.ceil(m.delay_margin / L.dt)) - 1
    sys = L.to_statespace()

    def stable_with(n):
        shift = control.ss(np.eye(n, k=-1), np.eye(n, 1), np.eye(1, n, n - 1), 0, dt=L.dt)  # z^-n
        z = control.feedback(sys * shift, 1).poles()
        return bool(np.all((np.abs(z) < 1) | (np.abs(z - 1) < 1e-9)))  # the neutral height mode stays at 1

    assert stable_with(N) and not stable_with(N + 1)
    assert 0.05 < m.delay_margin < 0.5


@pytest.mark.parametrize("gain", [1.5, 0.9, 0.5, 0.3, 0.1])
def test_the_delay_count_steps_to_the_eigenvalue_boundary_from_a_wrong_estimate(gain):
    """An integrator loop L = k / (z - 1): with N periods of delay the closed loop's poles are the roots of
    z^N (z - 1) + k (numpy's roots, the oracle).  Started from a delay estimate up to 3 periods off either way,
    the count steps to the largest stable N (k = 1.5: 0, stable undelayed but not with one period)."""
    from hsv_casadi.control.loop_margins import _delay_periods

    def stable(n):
        poly = np.zeros(n + 2)
        poly[:2] = 1.0, -1.0
        poly[-1] += gain
        return np.abs(np.roots(poly)).max() < 1.0

    exact = next(n for n in range(100) if not stable(n + 1))
    assert stable(exact)
    dt = 0.01
    for shift in range(-3, 4):
        estimate = max(exact + shift, 0) + 0.5  # periods: the formula's N is the estimate rounded down
        assert _delay_periods([[1.0]], [[1.0]], [[gain]], 0.0, estimate * dt, dt) == (exact, True), shift


def test_a_round_off_split_double_pole_at_z_1_is_neutral_and_a_slow_real_instability_is_not():
    """Oracle: the exact eigenvalues.  A double integrator x1+ = x1 + x2, x2+ = x2 (a 2-fold Jordan block at z = 1)
    conjugated by an ill-conditioned similarity: numpy's eigenvalues split it into 1 +- d with d >> 1e-9 while
    their sum stays 2 to round-off; a real pole at 1 + 5e-9 and a pair at 1 + 2e-9, 1 + 3e-9 are unstable."""
    from hsv_casadi.control.loop_margins import NEUTRAL_TOLERANCE, is_stable, neutral_poles
    rng = np.random.default_rng(4)
    T = rng.standard_normal((6, 6)) @ np.diag(np.logspace(0, 4, 6))
    J = np.diag([1.0, 1.0, 0.5, 0.25, -0.3, 0.9]) + np.diag([1.0, 0, 0, 0, 0], 1)
    z = np.linalg.eigvals(T @ J @ np.linalg.inv(T))
    split = np.abs(z - 1.0)[np.abs(z - 1.0) < 1e-3]
    assert split.size == 2 and split.min() > NEUTRAL_TOLERANCE  # the split the per-pole tolerance misreads
    assert is_stable(z, dt=1e-3) and np.count_nonzero(neutral_poles(z, 1e-3)) == 2
    assert not is_stable(np.r_[z, 1.0 + 5e-9], dt=1e-3)  # a lone slow pole is not a ring
    assert not is_stable(np.array([1.0 + 2e-9, 1.0 + 3e-9, 0.5]), dt=1e-3)  # two unstable poles: their sum is off
    assert not is_stable(np.array([1.0 + 2e-7, 1.0 - 2e-7, 0.5]), dt=1e-3)  # a pair outside the ring's radius
    # continuous: the same rule about s = 0
    assert is_stable(np.array([3e-9, -3e-9, -1.0])) and not is_stable(np.array([3e-9, -1.0]))


def test_the_pitch_loop_of_l1_scheduled_is_stable_with_its_double_neutral_pole_split_by_round_off(nominal_trim):
    """With theta_c frozen the shipped design's loop keeps a double pole at z = 1, which round-off splits by
    3.2e-9 (the per-pole tolerance read the loop as unstable, time to double 2e9 s)."""
    loop = sampled_loop("l1-scheduled", nominal_trim, "pitch")
    assert loop.status == "ok" and loop.margins.closed_loop_stable
    assert loop.margins.phase_margin == pytest.approx(np.radians(39.9), abs=np.radians(0.1))  # measured 39.9 deg


def test_loop_margins_of_a_known_loop():
    """L = k / (s (s + 1)): PM from |L| = 1 in closed form, no phase crossover, TDM = PM / w_c."""
    k = 2.0
    m = loop_margins([[0, 1], [0, -1]], [[0], [1]], [[k, 0]], 0.0)
    wc = np.sqrt((-1 + np.sqrt(1 + 4 * k**2)) / 2)
    assert m.gain_crossover == pytest.approx(wc, rel=1e-10)
    assert m.phase_margin == pytest.approx(np.pi / 2 - np.arctan(wc), rel=1e-10)
    assert m.gain_margin == np.inf and m.delay_margin == pytest.approx(m.phase_margin / wc, rel=1e-10)
    assert m.delay_periods is None and m.closed_loop_stable
    # balanced disk margin: 1 / max |S - 1/2| by brute force on a fine grid
    w = np.logspace(-3, 3, 200001)
    L = k / (1j * w * (1j * w + 1))
    assert m.disk_margin == pytest.approx(1 / np.abs(1 / (1 + L) - 0.5).max(), rel=1e-6)
    unstable = loop_margins([[1.0]], [[1.0]], [[0.5]], 0.0)  # 0.5 / (s - 1): closed pole at +0.5
    assert not unstable.closed_loop_stable and np.isnan(unstable.phase_margin)


def test_an_estimate_in_the_projection_boundary_layer_is_reported(nominal_trim):
    p = pitch_loop()
    narrow = dataclasses.replace(p, bounds=dataclasses.replace(p.bounds, omega=(0.5, 1.01)))  # omega_0 = 1
    L = sampled_loop("l1", nominal_trim, "elevator", settings=ControllerSettings(pitch=narrow))
    assert L.status == "not representable: projection active at the trim (pitch.omega_hat)" and L.margins is None
    held = sampled_loop("l1", nominal_trim, "elevator", settings=ControllerSettings(pitch=narrow), estimates="projected")
    assert held.status == "ok" and held.notes[0].startswith("pitch.omega_hat held at 0.9981")


def test_at_49_km_the_velocity_estimate_is_outside_its_bounds_unless_held_on_the_projection(high_trim):
    L = sampled_loop("l1", high_trim, "elevator")
    assert L.status.startswith("not representable: projection active at the trim (initial velocity omega_hat = 4.051")
    held = sampled_loop("l1", high_trim, "elevator", estimates="projected")
    assert held.status == "ok" and "velocity.omega_hat held at 7.211" in held.notes[0]
    # held on the edge the rest state is exact: the reconnected loop's rest is a fixed point
    assert held.margins.closed_loop_stable and 0.05 < held.margins.delay_margin < 0.3


def test_an_unstable_closed_loop_is_reported_not_given_margins(nominal_trim):
    """The L1 pitch loop with the outer loops open: a slow speed-height divergence at fixed attitude and throttle."""
    L = sampled_loop("l1", nominal_trim, "pitch")
    assert L.status == "unstable" and L.margins is None
    assert np.abs(np.linalg.eigvals(L.A - L.B @ L.C)).max() > 1 + 1e-8
    assert "closed loop unstable" in L.notes[-1]


def test_unknown_loop_and_break_point_are_one_line():
    with pytest.raises(InputRangeError, match=r"loop 'pich' is not valid \(did you mean 'pitch'\?\); valid: elevator"):
        loop_spec("pich")
    with pytest.raises(InputRangeError, match=r"break point 'delta' is not valid \(did you mean 'delta_e'\?\)"):
        loops_at("delta")
    assert [s.name for s in loops_at("delta_e")] == ["elevator", "pitch"] and set(LOOPS) >= {"nozzle", "throttle"}


def test_the_delay_margin_is_the_smallest_over_several_gain_crossovers():
    """A lightly damped resonance gives L = 0.4/s (1 + 100/(s^2 + 0.4 s + 100)) three gain crossovers
    (closed loop stable); the delay margin is the smallest (phase margin mod 2 pi) / w over them, here from
    a dense grid and brentq written out here (1.9551, 0.02097, 0.003055 s; loop_margins agrees to 1e-13 rel)."""
    num = np.polymul([0.4], np.polyadd([1.0, 0.4, 100.0], [100.0]))
    den = np.polymul([1.0, 0.0], [1.0, 0.4, 100.0])
    A, B, C, D = scipy_signal.tf2ss(num, den)
    w = np.logspace(-2, 2.5, 400_001)
    Lw = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
    crossings = np.nonzero(np.diff(np.sign(np.abs(Lw) - 1.0)))[0]
    L = lambda v: np.polyval(num, 1j * v) / np.polyval(den, 1j * v)  # noqa: E731
    wc = [brentq(lambda v: abs(L(v)) - 1.0, w[i], w[i + 1], xtol=1e-14) for i in crossings]
    taus = [np.remainder(np.angle(L(v)) + np.pi, 2 * np.pi) / v for v in wc]  # PM mod 2 pi, over w
    assert len(crossings) == 3 and max(taus) > 100 * min(taus)
    m = loop_margins(A, B, C, D)
    assert m.delay_margin == pytest.approx(min(taus), rel=1e-9)


def test_a_loop_the_command_does_not_drive_gets_the_scans_margins_without_the_scan(nominal_trim, monkeypatch):
    """The nozzle at kappa = 0: every C A^k B is an exact 0, and the shortcut equals the full frequency scan."""
    from hsv_casadi.control import loop_margins as lm  # noqa: PLC0415

    r = sampled_loop("l1", nominal_trim, "nozzle")
    assert lm.is_zero_loop(r.A, r.B, r.C, 0.0)
    short = loop_margins(r.A, r.B, r.C, 0.0, r.dt)
    monkeypatch.setattr(lm, "is_zero_loop", lambda *a: False)
    assert repr(loop_margins(r.A, r.B, r.C, 0.0, r.dt)) == repr(short)  # measured: identical, 0.2 s -> 2 ms
    assert short.gain_margin == short.phase_margin == short.delay_margin == np.inf and short.disk_margin == 2.0
    # one Markov parameter off zero (or a feedthrough) is a loop to scan
    assert not lm.is_zero_loop(r.A, r.B, r.C, 1e-300)
    C = np.array(r.C, float).reshape(-1).copy()
    C[int(np.flatnonzero(np.reshape(r.B, -1))[0])] = 1e-30
    assert not lm.is_zero_loop(r.A, r.B, C, 0.0)


def test_an_estimate_exactly_on_its_inner_sets_edge_is_inside_and_one_ulp_beyond_is_held(nominal_trim):
    """estimates='projected' holds only an estimate outside the projection's inner set (a closed set): with the
    pitch omega_hat bounds chosen so that the trim value 1.0 lies exactly on the inner set's upper edge (found by
    search over the bounds' last bits: |1.0 - centre| == half in double precision), it is left alone; with the
    upper bound one ulp lower it lies outside and is held on the edge, with a note."""
    import dataclasses

    from hsv_casadi.control.controller import ControllerSettings, build_controller
    from hsv_casadi.control.loop_analysis import rest_linearization

    lo, hi = 0.5068359375, 1.0117486657556896
    for upper, held in ((hi, False), (float(np.nextafter(hi, -np.inf)), True)):
        base = ControllerSettings()
        bounds = dataclasses.replace(base.pitch.bounds, omega=(lo, upper))
        centre = 0.5 * upper + 0.5 * lo
        half = (0.5 * upper - 0.5 * lo) / np.sqrt(1.0 + bounds.epsilon) * (1 - 1e-9)
        assert bool(abs(1.0 - centre) > half) is held and bool(abs(1.0 - centre) == half) is (not held)  # the set-up
        ctrl = build_controller(dataclasses.replace(base, pitch=dataclasses.replace(base.pitch, bounds=bounds)))
        assert ctrl.init(nominal_trim.x, nominal_trim.u, nominal_trim.kappa, nominal_trim.V,
                         nominal_trim.gamma)[ctrl.layout["pitch.omega"].start] == 1.0
        rest = rest_linearization(ctrl, nominal_trim, (), "projected")
        assert any(n.startswith("pitch.omega_hat held at") for n in rest.notes) is held, rest.notes
