"""Tests of the L1 adaptive control building blocks (hsv_casadi.control.l1, paper eqs. (12)-(33))."""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
import scipy.integrate
import scipy.optimize
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

from hsv_casadi.control import design, l1, l1_check
from hsv_casadi.core import lti
from hsv_casadi.core.l1_norm import l1_norm

# Derandomized: the same examples every run, no deadline flakiness.
PROPERTY = settings(derandomize=True, max_examples=300, deadline=None, database=None)

finite = st.floats(allow_nan=False, allow_infinity=False)
positive = st.floats(min_value=0.0, exclude_min=True, allow_nan=False, allow_infinity=False)
epsilons = st.floats(min_value=1e-6, max_value=10.0)


@st.composite
def intervals(draw):
    lo = draw(st.floats(min_value=-1e6, max_value=1e6))
    width = draw(st.floats(min_value=1e-6, max_value=1e6))
    hi = lo + width
    return lo, hi


def _inside(draw, lo, hi):
    u = draw(st.floats(min_value=0.0, max_value=1.0))
    return min(max(lo + u * (hi - lo), lo), hi)


def _centre_half(lo, hi):
    return 0.5 * hi + 0.5 * lo, 0.5 * hi - 0.5 * lo


# ---------------------------------------------------------------------------
# Projection and the projected update
# ---------------------------------------------------------------------------

@PROPERTY
@given(data=st.data(), bounds=intervals(), y=finite, gain=positive, dt=positive, eps=epsilons)
def test_projected_update_stays_in_bounds_from_inside(data, bounds, y, gain, dt, eps):
    lo, hi = bounds
    theta = _inside(data.draw, lo, hi)
    out = l1.projected_update(theta, y, gain, dt, bounds, eps)
    assert math.isfinite(out) and lo <= out <= hi


@PROPERTY
@given(bounds=intervals(), theta=finite, y=finite, gain=positive, dt=positive, eps=epsilons)
def test_projected_update_stays_in_bounds_from_anywhere(bounds, theta, y, gain, dt, eps):
    lo, hi = bounds
    out = l1.projected_update(theta, y, gain, dt, bounds, eps)
    assert math.isfinite(out) and lo <= out <= hi


@PROPERTY
@given(data=st.data(), bounds=intervals(), y=finite, eps=epsilons)
def test_projection_is_identity_strictly_inside_inner_set(data, bounds, y, eps):
    lo, hi = bounds
    centre, half = _centre_half(lo, hi)
    s = data.draw(st.floats(min_value=-0.999, max_value=0.999))
    theta = centre + s * half / math.sqrt(1.0 + eps)  # inside Omega_0 = {f <= 0}
    assert l1.projection(theta, y, lo, hi, eps) == y


@PROPERTY
@given(data=st.data(), bounds=intervals(), y=st.floats(min_value=-1e6, max_value=1e6), eps=epsilons)
def test_projection_property(data, bounds, y, eps):
    """(theta - theta*)(Proj(theta, y) - y) <= 0 for theta* in Omega_0, and Proj (theta - theta_c) <= y (theta - theta_c)."""
    lo, hi = bounds
    centre, half = _centre_half(lo, hi)
    theta = centre + data.draw(st.floats(min_value=-1.5, max_value=1.5)) * half  # also outside Omega_1
    theta_star = centre + data.draw(st.floats(min_value=-1.0, max_value=1.0)) * half / math.sqrt(1.0 + eps)
    p = l1.projection(theta, y, lo, hi, eps)
    assert p * (theta - centre) <= y * (theta - centre)
    assert (theta - theta_star) * (p - y) <= 1e-9 * half * (abs(y) + abs(p - y))  # rounding slack only


def test_projection_scales_outward_update_in_boundary_layer():
    lo, hi, eps = -1.0, 3.0, 0.5  # centre 1, half-width 2
    inner = 1.0 + 2.0 / math.sqrt(1.5)
    # On the outer boundary f = 1: outward motion stops, inward motion is untouched.
    assert l1.projection(hi, 5.0, lo, hi, eps) == pytest.approx(0.0, abs=1e-14)
    assert l1.projection(hi, -5.0, lo, hi, eps) == -5.0
    # Halfway (in f) through the layer, f = 1/2 halves an outward update.
    theta_half = 1.0 + 2.0 * math.sqrt((1.0 + 0.5 * eps) / (1.0 + eps))
    assert inner < theta_half < hi
    assert l1.projection(theta_half, 4.0, lo, hi, eps) == pytest.approx(2.0, rel=1e-13)
    # Beyond the bound (f > 1) an outward update is reversed.
    assert l1.projection(3.5, 1.0, lo, hi, eps) < 0


@st.composite
def layer_points(draw):
    """(lo, hi, eps, theta, f): theta in the boundary layer (or on its edges), f = f(theta) computed exactly.

    Intervals well conditioned (width >= 1e-2 of scale 1e3) so that the rounding of theta, not the
    law, is negligible; f is evaluated in rational arithmetic from the float inputs.
    """
    from fractions import Fraction
    lo = draw(st.floats(min_value=-1e3, max_value=1e3))
    hi = lo + draw(st.floats(min_value=1e-2, max_value=1e3))
    eps = draw(st.floats(min_value=1e-3, max_value=10.0))
    side = draw(st.sampled_from([-1.0, 1.0]))
    level = draw(st.one_of(st.floats(min_value=0.0, max_value=1.0), st.just(1.0)))  # target f in [0, 1]
    centre, half = _centre_half(lo, hi)
    theta = centre + side * half * math.sqrt((1.0 + level * eps) / (1.0 + eps))
    theta = min(max(theta, lo), hi)
    c, d = (Fraction(hi) + Fraction(lo)) / 2, (Fraction(hi) - Fraction(lo)) / 2
    f = ((1 + Fraction(eps)) * (Fraction(theta) - c) ** 2 - d * d) / (Fraction(eps) * d * d)
    return lo, hi, eps, theta, float(f)


@PROPERTY
@given(point=layer_points(), magnitude=st.floats(min_value=1e-6, max_value=1e6))
def test_projection_scales_the_outward_update_linearly_across_the_layer(point, magnitude):
    """In the layer 0 < f <= 1: Proj = (1 - f) y for an outward y, Proj = y for an inward y."""
    lo, hi, eps, theta, f = point
    centre, half = _centre_half(lo, hi)
    outward = math.copysign(magnitude, theta - centre)
    # Rounding of centre, z and f: ~1e-16 relative, amplified by (1 + eps) / eps and by |theta| / half.
    tol = magnitude * 1e-11 * (1.0 + 1.0 / eps) * (1.0 + max(abs(lo), abs(hi)) / half)
    # f <= 0 only where theta rounded onto the inner set's edge: the plain gradient law, scale 1.
    assert l1.projection(theta, outward, lo, hi, eps) == pytest.approx((1.0 - max(f, 0.0)) * outward, abs=tol)
    assert -tol / magnitude <= l1.projection(theta, outward, lo, hi, eps) / outward <= 1.0 + tol / magnitude
    assert l1.projection(theta, -outward, lo, hi, eps) == -outward  # inward: unchanged
    # At the outer edge (theta on a bound, f = 1) outward motion stops.
    edge = hi if theta > centre else lo
    assert abs(l1.projection(edge, outward, lo, hi, eps)) <= tol
    assert l1.projection(edge, -outward, lo, hi, eps) == -outward


def test_saturation_is_the_discrete_time_safeguard():
    lo, hi, eps = 0.0, 1.0, 0.1
    theta, y, gain, dt = 0.95, 1.0, 1.5e5, 1e-3  # Gamma_theta of eq. (20)
    euler = theta + dt * gain * l1.projection(theta, y, lo, hi, eps)
    assert euler > hi  # plain forward Euler of the projection law overshoots
    assert l1.projected_update(theta, y, gain, dt, (lo, hi), eps) == hi
    # A step that lands inside is exactly forward Euler (saturation inactive).
    small = l1.projected_update(theta, y, gain, 1e-9, (lo, hi), eps)
    assert small == theta + 1e-9 * (gain * l1.projection(theta, y, lo, hi, eps))


@PROPERTY
@given(data=st.data(), bounds=intervals(), y=st.floats(min_value=-1e9, max_value=1e9),
       gain=st.floats(min_value=1e-3, max_value=1e6), dt=st.floats(min_value=1e-6, max_value=1.0), eps=epsilons)
def test_symbolic_and_float_evaluations_agree(data, bounds, y, gain, dt, eps):
    lo, hi = bounds
    centre, half = _centre_half(lo, hi)
    theta = centre + data.draw(st.floats(min_value=-1.2, max_value=1.2)) * half
    fun = l1.projected_update_function(bounds, eps)
    sym = float(fun(theta, y, gain, dt))
    assert sym == pytest.approx(l1.projected_update(theta, y, gain, dt, bounds, eps), rel=1e-14, abs=1e-300)
    t, v = ca.MX.sym("t"), ca.MX.sym("v")
    proj_mx = ca.Function("p", [t, v], [l1.projection(t, v, lo, hi, eps)])
    assert float(proj_mx(theta, y)) == pytest.approx(l1.projection(theta, y, lo, hi, eps), rel=1e-14, abs=1e-300)


def test_projected_update_function_generates_c(tmp_path):
    fun = l1.projected_update_function((-2.0, 2.0), 0.1, name="adapt_sigma_theta")
    cg = ca.CodeGenerator("l1_blocks.c")
    cg.add(fun)
    cg.generate(str(tmp_path) + "/")
    source = (tmp_path / "l1_blocks.c").read_text()
    assert "adapt_sigma_theta" in source and "fmax" in source


def test_projection_rejects_bad_design_constants():
    with pytest.raises(ValueError, match="theta_min"):
        l1.projection(0.0, 1.0, 1.0, 1.0, 0.1)
    with pytest.raises(ValueError, match="epsilon"):
        l1.projection(0.0, 1.0, -1.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="dt"):
        l1.projected_update(0.0, 1.0, 1.0, -1e-3, (-1.0, 1.0), 0.1)
    with pytest.raises(ValueError, match="y"):
        l1.projected_update(0.0, math.nan, 1.0, 1e-3, (-1.0, 1.0), 0.1)


# ---------------------------------------------------------------------------
# Lyapunov matrix and feedforward gain
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("Q", [np.eye(2), np.array([[4.0, 1.0], [1.0, 0.5]])])
def test_lyapunov_P_residual_and_definiteness(Q):
    A_m, _, _ = design.pitch_reference_model()
    P = lti.lyapunov_P(A_m, Q)
    assert np.max(np.abs(A_m.T @ P + P @ A_m + Q)) < 1e-12
    assert np.array_equal(P, P.T)
    assert np.linalg.eigvalsh(P).min() > 0


def test_lyapunov_P_scalar_outer_loop():
    # A_m,gamma = -0.24 (eq. (21)): 2 A P = -Q  ->  P = Q / 0.48.
    assert lti.lyapunov_P(-0.24, 1.0)[0, 0] == pytest.approx(1.0 / 0.48, rel=1e-14)


def test_lyapunov_P_errors():
    with pytest.raises(ValueError, match="Hurwitz"):
        lti.lyapunov_P([[0.0, 1.0], [1.3, -1.8]], np.eye(2))  # det < 0: a pole in the right half plane
    with pytest.raises(ValueError, match="Hurwitz"):
        lti.lyapunov_P([[0.0, 1.0], [-1.3, 0.0]], np.eye(2))  # poles on the imaginary axis
    with pytest.raises(ValueError, match="symmetric"):
        lti.lyapunov_P(design.pitch_reference_model()[0], [[1.0, 0.5], [0.0, 1.0]])
    with pytest.raises(ValueError, match="positive definite"):
        lti.lyapunov_P(design.pitch_reference_model()[0], [[1.0, 0.0], [0.0, -1.0]])


def test_feedforward_gain_pitch_loop():
    # A^-1 = [[e2, -1], [-e1, 0]] / (-e1), so A^-1 b = [1/e1, 0], c^T A^-1 b = 1/e1 and k_g = -e1.
    e1 = -1.3
    A_m, b, c = design.pitch_reference_model(e1, -1.8)
    assert lti.feedforward_gain(A_m, b, c) == pytest.approx(-e1, rel=1e-15)  # = 1.3, numerator of eq. (22)


def test_feedforward_gain_outer_loops_and_error():
    assert lti.feedforward_gain(-0.24, 0.03, 1.0) == pytest.approx(0.24 / 0.03, rel=1e-15)  # eq. (21)
    assert lti.feedforward_gain(-0.09, 0.3, 1.0) == pytest.approx(0.09 / 0.3, rel=1e-15)  # eq. (27)
    with pytest.raises(ValueError, match="undefined"):
        lti.feedforward_gain(design.pitch_reference_model()[0], [0.0, 1.0], [0.0, 1.0])  # q = s/(...): zero DC gain


# ---------------------------------------------------------------------------
# Filters and minimal realizations
# ---------------------------------------------------------------------------

def _freq_response(A, B, C, D, s):
    n = A.shape[0]
    return (C @ np.linalg.solve(s * np.eye(n) - A, B) + D) if n else D.astype(complex)


def _min_root_distance(num, den):
    return min(abs(z - p) for z in np.roots(num) for p in np.roots(den))


@pytest.mark.parametrize("name, tf, order", [
    ("D_theta", design.D_theta(), 4),
    ("D_gamma", design.D_gamma(), 6),
    ("D_V", design.D_V(), 1),
    ("common factor (s+2)/((s+2)(s+1))", (np.array([1.0, 2.0]), np.polymul([1.0, 2.0], [1.0, 1.0])), 1),
    ("double cancellation (s+6)/(s+6)^3", (np.array([1.0, 6.0]), np.poly([-6.0, -6.0, -6.0])), 2),
    ("complex cancellation", (np.array([1.0, 2.0, 5.0]), np.polymul([1.0, 2.0, 5.0], [1.0, 3.0, 1.0])), 2),
])
def test_minimal_realization_order_and_frequency_response(name, tf, order):
    num, den = tf
    A, B, C, D = lti.tf_to_minimal_ss(num, den)
    assert A.shape == (order, order), name
    for w in (0.01, 0.3, 1.0, 4.0, 30.0):
        s = 1j * w
        ref = np.polyval(num, s) / np.polyval(den, s)
        assert abs(_freq_response(A, B, C, D, s)[0, 0] - ref) <= 1e-10 * abs(ref), (name, w)


def test_paper_filters_have_no_common_roots():
    # So their McMillan degree is the denominator degree: 4 for eq. (20), 6 for eq. (26).
    for (num, den), degree in ((design.D_theta(), 4), (design.D_gamma(), 6)):
        assert len(den) - 1 == degree
        assert _min_root_distance(num, den) > 0.1


def test_paper_filter_polynomials():
    w = 6.0
    num, den = design.D_theta(w)
    np.testing.assert_allclose(num, w**2 * np.array([3.0, w]), rtol=1e-15)
    np.testing.assert_allclose(den, np.polymul([1.0, 0.0], np.poly([-w, -w, -w])), rtol=1e-14)
    w = 1.2
    num, den = design.D_gamma(w)
    s = 0.7 + 0.4j
    ref = (s**2 + 2 * s + 5) / (s**3 + 20 * s**2 + 200 * s) * (3 * w**2 * s + w**3) / (s + w) ** 3
    assert np.polyval(num, s) / np.polyval(den, s) == pytest.approx(ref, rel=1e-14)


def test_d_gamma_pole_speed_moves_only_the_pole_pair_and_keeps_the_low_frequency_filter():
    """Oracle: the factor p^2 (s^2 + 2 s + 5) / (s^3 + 20 p s^2 + 200 p^2 s) written out; its pole pair at
    p (-10 +- 10j); at 0.01 rad/s D is the paper's to 1e-3 (first order 0.1 w (1 - 1/p) = 6.7e-4), far above the
    pair p^2 times the paper's."""
    from hsv_casadi.core.errors import InputRangeError
    w, p = 2.5, 3.0
    num, den = design.D_gamma(w, p)
    s = 0.7 + 0.4j
    ref = p**2 * (s**2 + 2 * s + 5) / (s**3 + 20 * p * s**2 + 200 * p**2 * s) * (3 * w**2 * s + w**3) / (s + w) ** 3
    assert np.polyval(num, s) / np.polyval(den, s) == pytest.approx(ref, rel=1e-14)
    roots = np.roots(den)
    assert np.min(np.abs(roots - p * (-10 + 10j))) < 1e-9 and np.min(np.abs(roots - p * (-10 - 10j))) < 1e-9
    paper = design.D_gamma(w)
    low, high = 0.01j, 2000j
    ratio = lambda z: (np.polyval(num, z) / np.polyval(den, z)) / (np.polyval(*paper[:1], z) / np.polyval(paper[1], z))
    assert abs(ratio(low) - 1) < 1e-3 and abs(ratio(high)) == pytest.approx(p**2, rel=1e-3)
    assert all(np.array_equal(a, b) for a, b in zip(design.D_gamma(w, 1.0), paper))
    with pytest.raises(InputRangeError, match="pole_speed"):
        design.D_gamma(w, 0.0)


def test_static_gain_realization():
    A, B, C, D = lti.tf_to_minimal_ss([2.0], [4.0])
    assert A.shape == (0, 0) and D[0, 0] == 0.5


@pytest.mark.parametrize("k, D, order", [
    (design.K_THETA, design.D_theta(), 4),
    (design.K_GAMMA, design.D_gamma(), 6),
    (design.K_V, design.D_V(), 1),
])
def test_C_filters_unit_dc_gain_stable(k, D, order):
    num, den = design.C_filter(k, *D)
    assert np.polyval(num, 0.0) / np.polyval(den, 0.0) == pytest.approx(1.0, abs=1e-14)
    assert np.roots(den).real.max() < 0
    assert lti.tf_to_minimal_ss(num, den)[0].shape == (order, order)
    assert len(num) < len(den)  # strictly proper


def test_C_filter_velocity_loop_is_first_order_lag():
    num, den = design.C_filter(0.1, *design.D_V())
    np.testing.assert_allclose(num, [0.1], rtol=1e-15)
    np.testing.assert_allclose(den, [1.0, 0.1], rtol=1e-15)


def test_C_filter_with_actuator_dynamics():
    # Outer loop with F_theta of eq. (22): still C(0) = 1, order 6 + 2.
    num, den = design.C_filter(design.K_GAMMA, *design.D_gamma(), F_num=[1.3], F_den=[1.0, 1.8, 1.3])
    assert np.polyval(num, 0.0) / np.polyval(den, 0.0) == pytest.approx(1.0, abs=1e-14)
    assert len(den) - 1 == 8


def test_C_filter_errors():
    with pytest.raises(ValueError, match="C\\(0\\)"):
        design.C_filter(1.0, [1.0], [1.0, 1.0])  # no integrator: C(0) = k/(1+k)
    with pytest.raises(ValueError, match="unstable"):
        design.C_filter(20.0, *design.D_theta())  # k_theta too high for eq. (20)
    with pytest.raises(ValueError, match="strictly proper"):
        design.C_filter(1.0, [1.0, 0.0], [1.0, 0.0])


# ---------------------------------------------------------------------------
# Discretization
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("dt", [1e-3, 0.01, 0.5, 3.0])
def test_zoh_first_order(dt):
    Ad, Bd, Cd, Dd = lti.discretize([[-1.0]], [[1.0]], [[1.0]], [[0.0]], dt)
    assert Ad[0, 0] == pytest.approx(math.exp(-dt), rel=1e-15)
    assert Bd[0, 0] == pytest.approx(-math.expm1(-dt), rel=1e-14)
    assert Cd[0, 0] == 1.0 and Dd[0, 0] == 0.0


def test_zoh_matches_scipy_for_pitch_filter():
    sys = lti.tf_to_minimal_ss(*design.C_filter(design.K_THETA, *design.D_theta()))
    mine = lti.discretize(*sys, 0.01)
    ref = scipy.signal.cont2discrete(sys, 0.01, method="zoh")[:4]
    for a, b in zip(mine, ref):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)


# ---------------------------------------------------------------------------
# L1 norm
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("a", [0.1, 1.0, 7.0, 300.0])
def test_l1_norm_first_order_lag_is_one(a):
    assert l1_norm([[-a]], [[a]], [[1.0]], [[0.0]]) == pytest.approx(1.0, rel=1e-9)


@pytest.mark.parametrize("zeta, omega", [(0.05, 2.0), (0.2, 0.5)])
def test_l1_norm_lightly_damped_second_order(zeta, omega):
    wd = omega * math.sqrt(1.0 - zeta**2)

    def g(t):  # impulse response of omega^2 / (s^2 + 2 zeta omega s + omega^2)
        return omega**2 / wd * math.exp(-zeta * omega * t) * math.sin(wd * t)

    # Reference 1: adaptive quadrature of |g| lobe by lobe (zeros at k pi / wd).
    ref, k = 0.0, 0
    while True:
        lobe = scipy.integrate.quad(lambda t: abs(g(t)), k * math.pi / wd, (k + 1) * math.pi / wd,
                                    epsabs=0.0, epsrel=1e-13)[0]
        ref += lobe
        k += 1
        if lobe < 1e-14 * ref:
            break
    # Reference 2: the lobes form a geometric series, sum = coth(pi zeta / (2 sqrt(1 - zeta^2))).
    closed = 1.0 / math.tanh(math.pi * zeta / (2.0 * math.sqrt(1.0 - zeta**2)))
    assert ref == pytest.approx(closed, rel=1e-11)
    A = [[0.0, 1.0], [-omega**2, -2 * zeta * omega]]
    assert l1_norm(A, [[0.0], [omega**2]], [[1.0, 0.0]], [[0.0]]) == pytest.approx(ref, rel=1e-9)


def test_l1_norm_static_gains():
    assert l1_norm(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[-2.5]]) == 2.5
    # MIMO: max over rows of the row sums of |D|.
    assert l1_norm(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), [[1.0, -2.0], [3.0, 0.5]]) == 3.5


def test_l1_norm_mimo_is_max_row_sum():
    # G = [[1/(s+1), 2/(s+1) + 0.5], [0.5/(s+1), 1/(s+1)]]: row sums 1 + 2.5 = 3.5 and 0.5 + 1 = 1.5.
    A, B, C, D = [[-1.0]], [[1.0, 2.0]], [[1.0], [0.5]], [[0.0, 0.5], [0.0, 0.0]]
    assert l1_norm(A, B, C, D) == pytest.approx(3.5, rel=1e-9)


def test_l1_norm_ignores_hidden_unstable_mode_and_rejects_unstable():
    A, B, C, D = scipy.signal.tf2ss([1.0, -1.0], np.polymul([1.0, -1.0], [1.0, 1.0]))  # (s-1)/((s-1)(s+1))
    assert l1_norm(A, B, C, D) == pytest.approx(1.0, rel=1e-9)
    with pytest.raises(ValueError, match="Hurwitz"):
        l1_norm([[0.5]], [[1.0]], [[1.0]], [[0.0]])


def test_l1_norm_finite_horizon():
    assert l1_norm([[-1.0]], [[1.0]], [[1.0]], [[0.0]], t_final=2.0) == pytest.approx(-math.expm1(-2.0), rel=1e-12)


# ---------------------------------------------------------------------------
# G_theta and condition (18) at the paper's design
# ---------------------------------------------------------------------------

def _G_theta_polys(e1=-1.3, e2=-1.8, k=3.0, w=6.0):
    """Entries of G_theta = H_theta (1 - C_theta) by polynomial algebra, straight from eqs. (13), (17), (19), (20)."""
    D_num = w**2 * np.array([3.0, w])
    D_den = np.polymul([1.0, 0.0], np.poly([-w, -w, -w]))
    one_minus_C = (D_den, np.polyadd(D_den, k * D_num))  # 1/(1 + kD) with F_M = 1
    char = np.array([1.0, -e2, -e1])  # det(sI - A_m,theta); H = [1, s]^T / char
    den = np.polymul(char, one_minus_C[1])
    return [(one_minus_C[0], den), (np.polymul([1.0, 0.0], one_minus_C[0]), den)]


def _l1_by_residues(num, den, t_end=60.0):
    """int_0^inf |g| with g = sum r_i e^{p_i t} (distinct poles), zeros bracketed on a grid and refined."""
    r, p, direct = scipy.signal.residue(num, den)
    assert direct.size == 0 or np.all(direct == 0)
    assert min(abs(a - b) for i, a in enumerate(p) for b in p[i + 1:]) > 1e-3  # distinct poles

    def g(t):
        return float(np.real(np.sum(r * np.exp(p * t))))

    grid = np.linspace(0.0, t_end, 60001)
    vals = np.array([g(t) for t in grid])
    cuts = [0.0]
    for i in np.nonzero(vals[:-1] * vals[1:] < 0)[0]:
        cuts.append(scipy.optimize.brentq(g, grid[i], grid[i + 1], xtol=1e-15))
    cuts.append(t_end)
    total = sum(abs(scipy.integrate.quad(g, a, b, epsabs=1e-15, epsrel=1e-13, limit=200)[0])
                for a, b in zip(cuts[:-1], cuts[1:]))
    return total, abs(g(t_end))


def test_G_theta_realization_matches_transfer_functions():
    A, B, C, D = l1_check.G_theta()
    assert (A.shape, B.shape, C.shape, D.shape) == ((6, 6), (6, 1), (2, 6), (2, 1))
    assert np.linalg.eigvals(A).real.max() < 0
    for w in (0.0, 0.2, 1.0, 5.0, 40.0):
        G = _freq_response(A, B, C, D, 1j * w)[:, 0]
        for i, (num, den) in enumerate(_G_theta_polys()):
            ref = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
            assert abs(G[i] - ref) <= 1e-10 * abs(ref) + 1e-14, (i, w)  # G(0) = 0: absolute part


def test_l1_condition_at_paper_design():
    refs = []
    for num, den in _G_theta_polys():
        value, tail_sample = _l1_by_residues(num, den)
        assert tail_sample < 1e-18  # 60 s is far into the negligible tail (slowest pole -0.9)
        refs.append(value)
    reference = max(refs)  # MIMO L1 norm: max over the two outputs (one input)
    cond = l1_check.l1_condition(L_chi=1.0)
    assert cond.g_norm == pytest.approx(reference, rel=1e-8), \
        f"||G_theta||_L1 = {cond.g_norm:.12g}, residue/quad reference {reference:.12g}"
    assert cond.max_L_chi == pytest.approx(1.0 / reference, rel=1e-8)
    # Peak-to-peak gain bounds the peak sinusoidal gain: ||G_i||_L1 >= max_w |G_i(jw)|.
    w = np.logspace(-3, 3, 2001)
    for (num, den), r in zip(_G_theta_polys(), refs):
        assert np.max(np.abs(np.polyval(num, 1j * w) / np.polyval(den, 1j * w))) <= r
    # Condition (18) is strict.
    assert l1_check.l1_condition(0.999 * cond.max_L_chi).holds is True
    assert l1_check.l1_condition(cond.max_L_chi * 1.001).holds is False
    assert l1_check.l1_condition().holds is None


@pytest.mark.parametrize("t_final", [0.0, -1.0, math.nan, math.inf])
def test_the_l1_norms_horizon_must_be_a_finite_positive_time(t_final):
    """l1_norm(t_final=...) truncates the impulse response's integral there: zero, negative, NaN or infinite is
    refused with one line naming it (None is the default, the whole response)."""
    from hsv_casadi.core.errors import InputRangeError
    from hsv_casadi.core.l1_norm import l1_norm

    A, B, C, D = np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[0.0]])
    with pytest.raises(InputRangeError, match="t_final"):
        l1_norm(A, B, C, D, t_final=t_final)
    assert l1_norm(A, B, C, D) == pytest.approx(1.0, rel=1e-9)  # exp(-t): integral 1
    assert l1_norm(A, B, C, D, t_final=1.0) == pytest.approx(1.0 - math.exp(-1.0), rel=1e-9)
