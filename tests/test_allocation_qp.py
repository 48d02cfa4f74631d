"""QP allocation with position and rate limits: OSQP, exact enumeration (NumPy) and the CasADi Function."""
import inspect
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from allocation import osqp_allocator, qp
from tests.ctools import require
from allocation.closed_form import allocate
from allocation.osqp_allocator import QPAllocator
from allocation.qp import QPAllocatorSettings, exact_allocation, exact_allocation_function
from hsv_casadi.core.errors import InputRangeError
from hsv_casadi.core.params import DEG, VehicleParams

P = VehicleParams()
SC = P.reference_area * P.mean_chord * P.elevator_coefficient  # E = q_bar * SC
# Mach 15 cruise (h = 33528 m, V = 4590.28 m/s): q_bar from eq. (3); thrust of the order of the trim value.
QBAR = 0.5 * 1.2266 * math.exp(-33528.0 / 7315.2) * 4590.28**2
THRUST = 2.0e5
NO_RATE = QPAllocatorSettings(elevator_rate_limit=math.inf, nozzle_rate_limit=math.inf)
DEFAULT = QPAllocatorSettings()
ARGS = ("delta_M", "kappa", "dynamic_pressure", "thrust", "delta_e_prev", "phi_prev", "dt")

# Round numbers: E = q_bar S c_bar c_e = 0.1 q_bar, B = T l = 4 T; with q_bar = 20 Pa, T = 0.25 N:
# E = 2 N m/rad, B = 1 N m.  Limits 0.2 rad and asin(0.25) rad, so B sin(phi_max) = 0.25 N m.
SIMPLE = VehicleParams().replace(reference_area=2.0, mean_chord=0.5, elevator_coefficient=0.1, nozzle_arm=4.0,
                                 elevator_limit=0.2, nozzle_limit=math.asin(0.25))
SIMPLE_QBAR, SIMPLE_T = 20.0, 0.25


def solve_all(params, s, *problem):
    """OSQP result, exact NumPy result and CasADi outputs (as floats) of one problem."""
    r = QPAllocator(params, s).allocate(*problem)
    e = exact_allocation(*problem, params, s)
    c = [float(v) for v in exact_allocation_function(params, s)(*problem)]
    return r, e, c


def box(prev, rate, dt, limit):
    """Independent statement of the box: rate box within the position box, else the nearest position limit."""
    lo, hi = max(-limit, prev - rate * dt), min(limit, prev + rate * dt)
    if lo > hi:
        lo = hi = limit if prev > 0 else -limit
    return lo, hi


def limits_of(params, s):
    return (s.elevator_limit or params.elevator_limit), (s.nozzle_limit or params.nozzle_limit)


def skip_fallback(r, params, s, problem):
    """In property tests: a fallback (OSQP hit max_iter, ~1e-4 of random problems, rate bounded by
    test_agreement_seeded_sweep) must still be inside the box; then the example is discarded."""
    if r.fallback:
        dlim, plim = limits_of(params, s)
        de_lo, de_hi = box(problem[4], s.elevator_rate_limit, problem[6], dlim)
        ph_lo, ph_hi = box(problem[5], s.nozzle_rate_limit, problem[6], plim)
        assert de_lo <= r.delta_e <= de_hi and ph_lo <= r.phi <= ph_hi
    assume(not r.fallback)


def assert_agree(r, e, c, tol=1e-6):
    assert not r.fallback, r.status
    assert abs(r.delta_e - float(e.delta_e)) <= tol and abs(r.phi - float(e.phi)) <= tol
    assert abs(c[0] - float(e.delta_e)) <= 1e-12 and abs(c[1] - float(e.phi)) <= 1e-12
    assert c[2] == pytest.approx(float(e.achieved_moment), rel=1e-12, abs=1e-9)


# ---------------------------------------------------------------- inside the limits: eq. (35)

@given(qbar=st.floats(2e4, 3e5), thrust=st.floats(5e4, 1e6), kappa=st.floats(0.0, 1.0), frac=st.floats(-0.95, 0.95),
       de0=st.floats(-0.3, 0.3), phi0=st.floats(-0.25, 0.25))
@settings(max_examples=300)
def test_inside_limits_equals_closed_form(qbar, thrust, kappa, frac, de0, phi0):
    E, B = qbar * SC, thrust * P.nozzle_arm
    # Largest |Delta M| for which eq. (35) needs neither limit.
    cap = min(E * P.elevator_limit / max(1 - kappa, 1e-12), B * math.sin(P.nozzle_limit) / max(kappa, 1e-12))
    dM = frac * cap
    cf = allocate(dM, kappa, qbar, thrust, P)
    assert not cf.saturated
    r, e, c = solve_all(P, NO_RATE, dM, kappa, qbar, thrust, de0, phi0, 0.01)
    skip_fallback(r, P, NO_RATE, (dM, kappa, qbar, thrust, de0, phi0, 0.01))
    assert abs(r.delta_e - float(cf.delta_e)) <= 1e-6 and abs(r.phi - float(cf.phi)) <= 1e-6
    assert abs(float(e.delta_e) - float(cf.delta_e)) <= 1e-12 and abs(float(e.phi) - float(cf.phi)) <= 1e-12
    assert_agree(r, e, c)
    assert not (r.saturated_elevator or r.saturated_nozzle or e.saturated_elevator or e.saturated_nozzle)
    assert c[3] == 0.0 and c[4] == 0.0
    assert r.moment_error == pytest.approx(0.0, abs=1e-6 * max(abs(dM), 1.0))


# ---------------------------------------------------------------- one effector saturated: the other takes over

def takeover_bound(s, m_ref, authority):
    """Documented WLS shortfall bound (module docstring) for |moved share| <= |Delta M|: relative to Delta M."""
    return s.preference_weight / s.moment_weight * (m_ref / authority) ** 2


@given(kappa=st.floats(0.0, 0.6), frac=st.floats(0.0, 1.0))
@settings(max_examples=150)
def test_thermally_reduced_elevator_nozzle_takes_over(kappa, frac):
    s = QPAllocatorSettings(elevator_limit=1.0 * DEG, elevator_rate_limit=math.inf, nozzle_rate_limit=math.inf)
    E, B = QBAR * SC, THRUST * P.nozzle_arm
    Ede, Bs = E * s.elevator_limit, B * math.sin(P.nozzle_limit)
    # Demand between "elevator share exceeds 1 deg" and the most the box can give.
    lo = Ede / (1 - kappa) * 1.001
    hi = Ede + Bs * 0.999
    assert lo < hi  # kappa <= 0.6 leaves such demands
    dM = lo + frac * (hi - lo)
    r, e, c = solve_all(P, s, dM, kappa, QBAR, THRUST, 0.0, 0.0, 0.01)
    skip_fallback(r, P, s, (dM, kappa, QBAR, THRUST, 0.0, 0.0, 0.01))
    assert_agree(r, e, c)
    assert r.delta_e == s.elevator_limit and float(e.delta_e) == s.elevator_limit  # exactly on the reduced limit
    assert r.saturated_elevator and not r.saturated_nozzle and c[3] == 1.0 and c[4] == 0.0
    assert r.phi < P.nozzle_limit and r.phi > math.asin(min(kappa * dM / B, 1.0))  # took over the missing moment
    bound = takeover_bound(s, Ede + Bs, Bs)  # = 2.1e-6 here: (M_ref / (T l sin phi_max))^2 = 2.1
    assert abs(r.moment_error) <= bound * dM and abs(float(e.moment_error)) <= bound * dM
    # The shortfall is the weight ratio, not the solver: 100x the weight ratio -> <= 1e-6 relative.
    s_hi = QPAllocatorSettings(elevator_limit=1.0 * DEG, elevator_rate_limit=math.inf, nozzle_rate_limit=math.inf,
                               moment_weight=1e8)
    assert abs(float(exact_allocation(dM, kappa, QBAR, THRUST, 0.0, 0.0, 0.01, P, s_hi).moment_error)) <= 1e-6 * dM


@pytest.mark.parametrize("case", ["elevator_saturates", "nozzle_saturates"])
@pytest.mark.parametrize("frac", [0.05, 0.5, 0.95])
def test_beyond_one_effector_authority_other_takes_over(case, frac):
    E, B = QBAR * SC, THRUST * P.nozzle_arm
    Ede, Bs = E * P.elevator_limit, B * math.sin(P.nozzle_limit)
    if case == "elevator_saturates":  # kappa = 0: everything to the elevator, demand beyond its authority
        kappa, dM, authority = 0.0, -(Ede + frac * Bs), Bs
    else:  # kappa = 1: everything to the nozzle, demand beyond its authority
        kappa, dM, authority = 1.0, Bs + frac * Ede, Ede
    r, e, c = solve_all(P, NO_RATE, dM, kappa, QBAR, THRUST, 0.0, 0.0, 0.01)
    assert_agree(r, e, c)
    cf = allocate(dM, kappa, QBAR, THRUST, P)
    assert cf.saturated  # the closed form loses moment here ...
    assert abs(float(cf.achieved_moment) - dM) > 0.04 * Bs
    # ... the QP does not (WLS shortfall bound of the module docstring).
    assert abs(r.moment_error) <= takeover_bound(NO_RATE, Ede + Bs, authority) * abs(dM)
    if case == "elevator_saturates":
        assert r.delta_e == -P.elevator_limit and r.saturated_elevator and not r.saturated_nozzle
    else:
        assert r.phi == P.nozzle_limit and r.saturated_nozzle and not r.saturated_elevator


# ---------------------------------------------------------------- not achievable: smallest possible moment error

@given(qbar=st.floats(2e4, 3e5), thrust=st.floats(5e4, 1e6), kappa=st.floats(0.0, 1.0), excess=st.floats(0.01, 2.0),
       sign=st.sampled_from([-1.0, 1.0]), de0=st.floats(-0.4, 0.4), phi0=st.floats(-0.3, 0.3),
       dt=st.sampled_from([0.002, 0.01, 0.05]))
@settings(max_examples=300)
def test_unachievable_gives_smallest_moment_error(qbar, thrust, kappa, excess, sign, de0, phi0, dt):
    s = DEFAULT
    E, B = qbar * SC, thrust * P.nozzle_arm
    de_lo, de_hi = box(de0, s.elevator_rate_limit, dt, P.elevator_limit)
    ph_lo, ph_hi = box(phi0, s.nozzle_rate_limit, dt, P.nozzle_limit)
    M_lo, M_hi = E * de_lo + B * math.sin(ph_lo), E * de_hi + B * math.sin(ph_hi)  # achievable moments
    dM = (M_hi + excess * abs(M_hi) + 1.0) if sign > 0 else (M_lo - excess * abs(M_lo) - 1.0)
    smallest = dM - M_hi if sign > 0 else M_lo - dM
    r, e, c = solve_all(P, s, dM, kappa, qbar, thrust, de0, phi0, dt)
    skip_fallback(r, P, s, (dM, kappa, qbar, thrust, de0, phi0, dt))
    assert_agree(r, e, c)
    assert abs(abs(r.moment_error) - smallest) <= 1e-6 * abs(dM)
    assert abs(abs(float(e.moment_error)) - smallest) <= 1e-9 * abs(dM)
    assert math.copysign(1.0, -r.moment_error) == sign  # short of the demand, on its side


# ---------------------------------------------------------------- OSQP == NumPy exact == CasADi, random problems



def _problems(qbar, thrust):
    return st.tuples(
        st.floats(-3.0, 3.0),  # Delta M / M_ref
        st.floats(0.0, 1.0),  # kappa
        qbar, thrust,
        st.floats(-2.0, 2.0),  # delta_e_prev / elevator limit (outside the limits too)
        st.floats(-2.0, 2.0),  # phi_prev / nozzle limit
        st.sampled_from([1e-3, 0.01, 0.05, 0.5]),  # dt
        st.sampled_from([None, 1.0 * DEG, 5.0 * DEG]),  # elevator limit override
    )


# Everything the inputs allow, down to authorities just above the zero-authority guards.
problems = _problems(st.floats(0.0, 3e5), st.floats(0.0, 1e6))
# Flight values or exactly zero (q_bar = 0, engine off).  Not in between: with T l ~ 1e-6 N m next to
# E de_max ~ 1e7 N m the preferred s* = kappa Delta M / (T l) ~ 1e12 and OSQP may not converge (the
# allocator then falls back, see test_position_and_rate_limits_never_violated).
flight_problems = _problems(st.one_of(st.just(0.0), st.floats(1e2, 3e5)), st.one_of(st.just(0.0), st.floats(1e3, 1e6)))


def _unpack(prob, params=P):
    u, kappa, qbar, thrust, de0, phi0, dt, de_lim = prob
    s = QPAllocatorSettings(elevator_limit=de_lim)
    dlim, plim = limits_of(params, s)
    m_ref = qbar * SC * dlim + thrust * params.nozzle_arm * math.sin(plim)
    return s, (u * max(m_ref, 1.0), kappa, qbar, thrust, de0 * params.elevator_limit, phi0 * params.nozzle_limit, dt)


@given(prob=flight_problems)
@settings(max_examples=1000)
def test_osqp_numpy_casadi_agree(prob):
    s, problem = _unpack(prob)
    r, e, c = solve_all(P, s, *problem)
    skip_fallback(r, P, s, problem)
    assert_agree(r, e, c)
    assert r.achieved_moment == pytest.approx(float(e.achieved_moment), rel=1e-6, abs=1e-6 * (abs(problem[0]) + 1))
    assert (r.saturated_elevator, r.saturated_nozzle) == (c[3] == 1.0, c[4] == 1.0)


@given(prob=problems)
@settings(max_examples=600)
def test_numpy_and_casadi_exact_agree_everywhere(prob):
    s, problem = _unpack(prob)
    e = exact_allocation(*problem, P, s)
    c = [float(v) for v in exact_allocation_function(P, s)(*problem)]
    assert c[0] == pytest.approx(float(e.delta_e), abs=1e-15) and c[1] == pytest.approx(float(e.phi), abs=1e-15)
    assert (c[3], c[4]) == (float(e.saturated_elevator), float(e.saturated_nozzle))
    # KKT: a variable strictly inside its box range has zero gradient; one on a bound has no descent into the box.
    dM, kappa, qbar, thrust = problem[:4]
    dlim, plim = limits_of(P, s)
    E, B = qbar * SC, thrust * P.nozzle_arm
    E, B = (E if E > 1e-6 else 0.0), (B if B > 1e-6 else 0.0)
    m_ref = (E * dlim + B * math.sin(plim)) or 1.0
    de_star = (1 - kappa) * dM / E if E else 0.0
    s_star = kappa * dM / B if B else 0.0
    de, sn = float(e.delta_e), math.sin(float(e.phi))
    r = (E * de + B * sn - dM) / m_ref
    g = (2 * s.moment_weight * E / m_ref * r + 2 * s.preference_weight * (de - de_star) / dlim**2,
         2 * s.moment_weight * B / m_ref * r + 2 * s.preference_weight * (sn - s_star) / math.sin(plim)**2)
    de_lo, de_hi = box(problem[4], s.elevator_rate_limit, problem[6], dlim)
    ph_lo, ph_hi = box(problem[5], s.nozzle_rate_limit, problem[6], plim)
    # Size of the terms of each gradient component, for a rounding-aware zero test.
    scale = [2 * s.moment_weight * abs(c_) / m_ref * (abs(dM) / m_ref + 2)
             + 2 * s.preference_weight * (abs(x) + 1) / lim**2
             for c_, x, lim in ((E, de_star, dlim), (B, s_star, math.sin(plim)))]
    for gi, v, lo, hi, sc in ((g[0], de, de_lo, de_hi, scale[0]),
                              (g[1], sn, math.sin(ph_lo), math.sin(ph_hi), scale[1])):
        if lo + 1e-12 < v < hi - 1e-12:
            assert abs(gi) <= 1e-7 * sc
        elif v >= hi - 1e-12 and lo < hi:
            assert gi <= 1e-7 * sc
        elif v <= lo + 1e-12 and lo < hi:
            assert gi >= -1e-7 * sc


@pytest.mark.parametrize("elevator_limit", [None, 5.0 * DEG, 1.0 * DEG])
def test_agreement_seeded_sweep(elevator_limit):
    s = QPAllocatorSettings(elevator_limit=elevator_limit)
    dlim = s.elevator_limit or P.elevator_limit
    rng = np.random.default_rng(20240611)
    n = 1000
    qbar = np.where(rng.uniform(size=n) < 0.05, 0.0, 10 ** rng.uniform(2, 5.5, n))
    thrust = np.where(rng.uniform(size=n) < 0.05, 0.0, 10 ** rng.uniform(3, 6, n))
    m_ref = np.maximum(qbar * SC * dlim + thrust * P.nozzle_arm * math.sin(P.nozzle_limit), 1.0)
    dM, kappa = rng.uniform(-2, 2, n) * m_ref, rng.uniform(0, 1, n)
    de0 = rng.uniform(-1.5, 1.5, n) * P.elevator_limit
    phi0 = rng.uniform(-1.5, 1.5, n) * P.nozzle_limit
    dt = rng.choice([0.002, 0.01, 0.05, 0.5], n)
    alloc = QPAllocator(P, s)
    res = [alloc.allocate(*a) for a in zip(dM, kappa, qbar, thrust, de0, phi0, dt)]
    e = exact_allocation(dM, kappa, qbar, thrust, de0, phi0, dt, P, s)
    c = exact_allocation_function(P, s).map(n)(*[np.reshape(a, (1, -1)) for a in (dM, kappa, qbar, thrust,
                                                                                    de0, phi0, dt)])
    ok = ~np.array([r.fallback for r in res])
    assert alloc.solve_count == n and alloc.fallback_count == n - ok.sum() <= 2  # fallbacks are rare
    err = np.maximum(np.abs([r.delta_e for r in res] - e.delta_e), np.abs([r.phi for r in res] - e.phi))
    assert err[ok].max() <= 1e-6
    assert np.abs(np.asarray(c[0]).ravel() - e.delta_e).max() <= 1e-12
    assert np.abs(np.asarray(c[1]).ravel() - e.phi).max() <= 1e-12
    assert np.array_equal(np.asarray(c[3]).ravel() > 0.5, e.saturated_elevator)
    assert np.array_equal(np.asarray(c[4]).ravel() > 0.5, e.saturated_nozzle)
    # A mixed sample: both flags occur, and so do unsaturated problems.
    assert 0 < e.saturated_elevator.sum() < n and 0 < e.saturated_nozzle.sum() < n


# ---------------------------------------------------------------- limits are never violated

@given(prob=problems)
@settings(max_examples=800)
def test_position_and_rate_limits_never_violated(prob):
    s, problem = _unpack(prob)
    _, _, _, _, de0, phi0, dt = problem
    dlim, plim = limits_of(P, s)
    de_lo, de_hi = box(de0, s.elevator_rate_limit, dt, dlim)
    ph_lo, ph_hi = box(phi0, s.nozzle_rate_limit, dt, plim)
    r, e, c = solve_all(P, s, *problem)
    for de, phi in ((r.delta_e, r.phi), (float(e.delta_e), float(e.phi)), (c[0], c[1])):
        assert -dlim <= de <= dlim and -plim <= phi <= plim  # position, always
        assert de_lo <= de <= de_hi and ph_lo <= phi <= ph_hi  # rate (or nearest position limit if empty)
        # Previous value feasible: the rate limit holds (to the rounding of prev +- rate dt).
        if abs(de0) <= dlim:
            assert abs(de - de0) <= s.elevator_rate_limit * dt + 1e-15
        if abs(phi0) <= plim:
            assert abs(phi - phi0) <= s.nozzle_rate_limit * dt + 1e-15


def test_previous_deflection_outside_reduced_limit():
    # Elevator at 10 deg, limit just reduced to 1 deg, 60 deg/s * 0.01 s = 0.6 deg per step: the rate box
    # [9.4, 10.6] deg misses [-1, 1] deg, so the command is the nearest position limit, +1 deg.
    s = QPAllocatorSettings(elevator_limit=1.0 * DEG)
    r, e, c = solve_all(P, s, 0.0, 0.5, QBAR, THRUST, 10.0 * DEG, 0.0, 0.01)
    assert r.delta_e == e.delta_e == c[0] == 1.0 * DEG
    # Within reach (1.3 deg, 0.6 deg per step): intersection [0.7, 1] deg; Delta M = 0 wants 0 -> 0.7 deg.
    r, e, c = solve_all(P, s, 0.0, 0.5, QBAR, THRUST, 1.3 * DEG, 0.0, 0.01)
    assert r.delta_e == pytest.approx(0.7 * DEG, abs=1e-12) and float(e.delta_e) == pytest.approx(0.7 * DEG, abs=1e-15)
    assert r.saturated_elevator and c[3] == 1.0  # the rate bound keeps it from 0


# ---------------------------------------------------------------- exact values, small geometry

def test_hand_computed_values_simple_geometry():
    # E = 2 N m/rad, B = 1 N m, de_max = 0.2 rad, sin(phi_max) = 0.25, M_ref = 2*0.2 + 1*0.25 = 0.65 N m.
    no_rate = NO_RATE
    # (a) Delta M = 0.3, kappa = 0.5: delta_e* = 0.15/2 = 0.075 rad, s* = 0.15/1 = 0.15, inside: eq. (35).
    r, e, c = solve_all(SIMPLE, no_rate, 0.3, 0.5, SIMPLE_QBAR, SIMPLE_T, 0.0, 0.0, 0.01)
    # (OSQP to ~1e-12: the interior solution solves P v = -q with cond(P) ~ w_M / w_p = 1e6.)
    assert r.delta_e == pytest.approx(0.075, abs=1e-9) and r.phi == pytest.approx(math.asin(0.15), abs=1e-9)
    assert not r.saturated_elevator and not r.saturated_nozzle and c[3:] == [0.0, 0.0]
    assert c[0] == pytest.approx(0.075, abs=1e-15) and c[2] == pytest.approx(0.3, abs=1e-15)
    # (b) Delta M = 1, kappa = 0.5: at most 2*0.2 + 0.25 = 0.65 N m -> corner, error -0.35 N m, both flagged.
    r, e, c = solve_all(SIMPLE, no_rate, 1.0, 0.5, SIMPLE_QBAR, SIMPLE_T, 0.0, 0.0, 0.01)
    assert (r.delta_e, r.phi) == (0.2, math.asin(0.25)) and c[:2] == [0.2, math.asin(0.25)]
    assert r.moment_error == pytest.approx(-0.35, abs=1e-12) and c[3:] == [1.0, 1.0]
    # (b') Same with kappa = 1: delta_e* = 0 lies inside, but the elevator is pushed to its limit compensating
    #      for the nozzle (s* = 1 > 0.25): same corner, and both are flagged (the bound binds).
    r, e, c = solve_all(SIMPLE, no_rate, 1.0, 1.0, SIMPLE_QBAR, SIMPLE_T, 0.0, 0.0, 0.01)
    assert (r.delta_e, r.phi) == (0.2, math.asin(0.25)) and r.saturated_elevator and r.saturated_nozzle
    assert c[3:] == [1.0, 1.0] and bool(e.saturated_elevator) and bool(e.saturated_nozzle)
    # (c) Elevator limit 0.05 rad (thermal), Delta M = 0.3, kappa = 0: delta_e* = 0.15 -> 0.05 (0.1 N m);
    #     the nozzle takes over 0.2 N m.  M_ref = 2*0.05 + 0.25 = 0.35, w2 = 1/0.25^2 = 16, and with
    #     delta_e fixed, dJ/ds = 0 gives s = 0.2 / (1 + w2 M_ref^2 / (w_M B^2)) = 0.2 / (1 + 1.96e-6);
    #     the shortfall 0.2 * 1.96e-6 / (1 + 1.96e-6) = 3.92e-7 N m is the documented WLS bound.
    s = QPAllocatorSettings(elevator_limit=0.05, elevator_rate_limit=math.inf, nozzle_rate_limit=math.inf)
    r, e, c = solve_all(SIMPLE, s, 0.3, 0.0, SIMPLE_QBAR, SIMPLE_T, 0.0, 0.0, 0.01)
    s_expected = 0.2 / (1 + 1.96e-6)
    assert r.delta_e == 0.05 and math.sin(r.phi) == pytest.approx(s_expected, abs=1e-12)
    assert math.sin(c[1]) == pytest.approx(s_expected, abs=1e-15)
    assert r.moment_error == pytest.approx(-0.2 * 1.96e-6 / (1 + 1.96e-6), rel=1e-6)
    assert r.saturated_elevator and not r.saturated_nozzle
    # (d) Rate limits 1 rad/s, dt = 0.05 s; delta_e_prev = 0.3 (beyond 0.2): rate box [0.25, 0.35] misses
    #     [-0.2, 0.2] -> delta_e = 0.2 (0.4 N m); phi_prev = 0 -> phi in [-0.05, 0.05]; Delta M = 0, so the
    #     nozzle cancels as much as it can: phi = -0.05, moment 0.4 - sin(0.05) = 0.350020834... N m.
    s = QPAllocatorSettings(elevator_rate_limit=1.0, nozzle_rate_limit=1.0)
    r, e, c = solve_all(SIMPLE, s, 0.0, 0.5, SIMPLE_QBAR, SIMPLE_T, 0.3, 0.0, 0.05)
    assert (r.delta_e, c[0]) == (0.2, 0.2) and r.phi == pytest.approx(-0.05, abs=1e-15) and c[1] == -0.05
    assert r.achieved_moment == pytest.approx(0.4 - math.sin(0.05), abs=1e-15)
    assert r.saturated_elevator and r.saturated_nozzle and c[3:] == [1.0, 1.0]


def test_zero_authority_shifts_demand_to_the_other_effector():
    E, B = QBAR * SC, THRUST * P.nozzle_arm
    # Engine off: the elevator takes the whole demand (its preferred half plus the nozzle's half), the nozzle
    # stays at 0.  M_ref = E de_max, so the WLS shortfall bound is 1e-6 of the moved 1e6 N m: 1 N m.
    r, e, c = solve_all(P, NO_RATE, 2e6, 0.5, QBAR, 0.0, 0.0, 0.0, 0.01)
    assert r.phi == 0.0 and c[1] == 0.0 and r.delta_e == pytest.approx(2e6 / E, rel=1e-6)
    assert abs(r.moment_error) <= 1e-6 * 1e6 * (1 + 1e-6) and not r.saturated_elevator
    # No dynamic pressure: the nozzle takes it (sin phi = Delta M / B), shortfall <= 1e-6 of the moved 4e5 N m.
    r, e, c = solve_all(P, NO_RATE, 5e5, 0.2, 0.0, THRUST, 0.0, 0.0, 0.01)
    assert r.delta_e == 0.0 and c[0] == 0.0 and math.sin(r.phi) == pytest.approx(5e5 / B, rel=1e-6)
    assert abs(r.moment_error) <= 1e-6 * 4e5 * (1 + 1e-6)
    # Neither: nothing to do, the point of the box nearest 0 (here the lower rate bound 0.1 - 0.6 deg).
    r, e, c = solve_all(P, DEFAULT, 1e6, 0.5, 0.0, 0.0, 0.1, 0.0, 0.01)
    assert r.delta_e == pytest.approx(0.1 - 60 * DEG * 0.01, abs=1e-12) and r.phi == 0.0 and c[2] == 0.0


# ---------------------------------------------------------------- monotonic sweeps

@pytest.mark.parametrize("settings_, prev", [(DEFAULT, (0.05, -0.02)), (NO_RATE, (0.0, 0.0)),
                                             (QPAllocatorSettings(elevator_limit=1.0 * DEG), (0.0, 0.1))])
def test_achieved_moment_nondecreasing_in_demand(settings_, prev):
    E, B = QBAR * SC, THRUST * P.nozzle_arm
    dlim, plim = limits_of(P, settings_)
    de_lo, de_hi = box(prev[0], settings_.elevator_rate_limit, 0.01, dlim)
    ph_lo, ph_hi = box(prev[1], settings_.nozzle_rate_limit, 0.01, plim)
    M_lo, M_hi = E * de_lo + B * math.sin(ph_lo), E * de_hi + B * math.sin(ph_hi)  # what the box can give
    dM = np.linspace(M_lo - 0.2 * (M_hi - M_lo), M_hi + 0.2 * (M_hi - M_lo), 301)
    alloc = QPAllocator(P, settings_)
    osqp_moment = np.array([alloc.allocate(d, 0.4, QBAR, THRUST, *prev, 0.01).achieved_moment for d in dM])
    exact_moment = exact_allocation(dM, 0.4, QBAR, THRUST, *prev, 0.01, P, settings_).achieved_moment
    for m in (osqp_moment, exact_moment):
        assert np.all(np.diff(m) >= -1e-9 * (M_hi - M_lo))
        # A real sweep: from the least to the most moment, through ~200 distinct values in between.
        assert m[0] == pytest.approx(M_lo, rel=1e-9) and m[-1] == pytest.approx(M_hi, rel=1e-9)
        assert np.unique(np.round((m - M_lo) / (M_hi - M_lo), 6)).size > 200


def test_nozzle_deflection_increases_with_kappa_when_nothing_binds():
    B = THRUST * P.nozzle_arm
    kappa = np.linspace(0.0, 1.0, 51)
    dM = 0.8 * B * math.sin(P.nozzle_limit)  # even kappa = 1 stays inside the nozzle limit
    alloc = QPAllocator(P, NO_RATE)
    phi = np.array([alloc.allocate(dM, k, QBAR, THRUST, 0.0, 0.0, 0.01).phi for k in kappa])
    exact = exact_allocation(dM, kappa, QBAR, THRUST, 0.0, 0.0, 0.01, P, NO_RATE)
    assert not exact.saturated_elevator.any() and not exact.saturated_nozzle.any()
    for p in (phi, exact.phi):
        assert np.all(np.diff(p) > 0) and p[0] == pytest.approx(0.0, abs=1e-12)
    assert phi[-1] == pytest.approx(math.asin(0.8 * math.sin(P.nozzle_limit)), abs=1e-9)


# ---------------------------------------------------------------- fallback, setup once, output

def test_fallback_on_osqp_failure_is_safe_and_counted():
    s = QPAllocatorSettings(max_iter=1)  # ADMM cannot converge in one iteration at eps 1e-9
    alloc = QPAllocator(P, s)
    # 0.6 deg/step elevator and 0.4 deg/step nozzle: the clipped eq. (35) (8.3 deg, 9.2 deg) is rate-clipped.
    dM, kappa, prev = 5e6, 0.3, (0.02, 0.01)
    r = alloc.allocate(dM, kappa, QBAR, THRUST, *prev, 0.01)
    assert r.fallback and r.status != "solved" and alloc.fallback_count == 1 and alloc.solve_count == 1
    cf = allocate(dM, kappa, QBAR, THRUST, P)
    de_lo, de_hi = box(prev[0], s.elevator_rate_limit, 0.01, P.elevator_limit)
    ph_lo, ph_hi = box(prev[1], s.nozzle_rate_limit, 0.01, P.nozzle_limit)
    assert r.delta_e == min(max(float(cf.delta_e), de_lo), de_hi) == de_hi
    assert r.phi == min(max(float(cf.phi), ph_lo), ph_hi) == ph_hi
    assert r.saturated_elevator and r.saturated_nozzle
    assert r.achieved_moment == pytest.approx(QBAR * SC * de_hi + THRUST * P.nozzle_arm * math.sin(ph_hi), rel=1e-12)
    alloc.allocate(dM, kappa, QBAR, THRUST, *prev, 0.01)
    assert alloc.fallback_count == 2 and alloc.solve_count == 2


@pytest.mark.parametrize("status_val, x", [(3, [0.0, 0.0]), (1, [float("nan"), 0.0])])
def test_fallback_on_any_status_but_solved(monkeypatch, status_val, x):
    alloc = QPAllocator(P, DEFAULT)
    real_solve = alloc.solver.solve

    def broken_solve(*args, **kwargs):
        res = real_solve(*args, **kwargs)
        res.info.status_val, res.info.status = status_val, "primal infeasible" if status_val == 3 else "solved"
        res.x = np.array(x)
        return res

    monkeypatch.setattr(alloc.solver, "solve", broken_solve)
    r = alloc.allocate(1e6, 0.5, QBAR, THRUST, 0.0, 0.0, 0.01)
    assert r.fallback and alloc.fallback_count == 1
    assert abs(r.delta_e) <= 60 * DEG * 0.01 and abs(r.phi) <= 40 * DEG * 0.01 * (1 + 1e-15)


def test_osqp_problem_set_up_once(monkeypatch):
    alloc = QPAllocator(P, DEFAULT)
    solver = alloc.solver
    calls = []
    monkeypatch.setattr(type(solver), "setup", lambda *a, **k: calls.append(1))
    rng = np.random.default_rng(0)
    for i in range(20):
        alloc.allocate(rng.uniform(-5e6, 5e6), rng.uniform(), QBAR, THRUST, 0.0, 0.0, 0.01)
        assert alloc.solve_count == i + 1
    assert alloc.solver is solver and calls == []


def test_solver_output_is_silenced(capsys):
    alloc = QPAllocator(P, NO_RATE)
    # Interior optimum: OSQP 1.x prints "Polishing not needed" here despite verbose=False (osqp issue 785).
    r = alloc.allocate(1e5, 0.5, QBAR, THRUST, 0.0, 0.0, 0.01)
    assert not r.fallback and capsys.readouterr().out == ""


# ---------------------------------------------------------------- CasADi Function

def test_function_cached_and_code_generatable(tmp_path):
    f = exact_allocation_function(P, DEFAULT)
    assert f is exact_allocation_function() is exact_allocation_function(P) is exact_allocation_function(P, DEFAULT)
    assert f.name_in() == list(ARGS)
    assert f.name_out() == ["delta_e", "phi", "achieved_moment", "saturated_elevator", "saturated_nozzle"]
    require("gcc")  # .ci/run provides it: a missing compiler fails loudly, never skips
    from hsv_casadi.core.codegen import CodegenOptions, compiled
    fc = compiled(f, CodegenOptions(cache_dir=str(tmp_path), verbose=False))
    rng = np.random.default_rng(1)
    n = 200
    rows = [rng.uniform(-2e7, 2e7, n), rng.uniform(0, 1, n), rng.uniform(0, 3e5, n), rng.uniform(0, 1e6, n),
            rng.uniform(-0.5, 0.5, n), rng.uniform(-0.4, 0.4, n), rng.choice([0.01, 0.1], n)]
    rows = [np.reshape(a, (1, -1)) for a in rows]
    for a, b in zip(f.map(n)(*rows), fc.map(n)(*rows)):
        assert np.abs(np.asarray(a) - np.asarray(b)).max() <= 1e-12 * max(1.0, np.abs(np.asarray(a)).max())


# ---------------------------------------------------------------- validation and documentation

@pytest.mark.parametrize("name, value", [("delta_M", float("nan")), ("kappa", 1.5), ("kappa", -0.1),
                                         ("dynamic_pressure", -1.0), ("thrust", -1.0), ("delta_e_prev", math.inf),
                                         ("phi_prev", float("nan")), ("dt", 0.0), ("dt", -0.01)])
def test_invalid_inputs_name_the_argument(name, value):
    good = dict(zip(ARGS, (1e6, 0.5, QBAR, THRUST, 0.0, 0.0, 0.01)))
    bad = {**good, name: value}
    with pytest.raises(InputRangeError, match=rf"^{name}\b"):
        QPAllocator().allocate(**bad)
    with pytest.raises(InputRangeError, match=rf"^{name}\b"):
        exact_allocation(**bad)


@pytest.mark.parametrize("field, value", [("elevator_rate_limit", 0.0), ("nozzle_rate_limit", float("nan")),
                                          ("elevator_limit", 2.0), ("moment_weight", -1.0), ("eps_abs", 0.0),
                                          ("max_iter", 0), ("polish", 1)])
def test_invalid_settings_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        QPAllocatorSettings(**{field: value})


def test_limit_override_can_only_tighten():
    with pytest.raises(ValueError, match=r"elevator_limit.*exceeds"):
        QPAllocator(P, QPAllocatorSettings(elevator_limit=25 * DEG))
    with pytest.raises(ValueError, match=r"nozzle_limit.*exceeds"):
        exact_allocation_function(P, QPAllocatorSettings(nozzle_limit=20 * DEG))


def test_settings_fields_carry_unit_and_source():
    from dataclasses import fields
    for f in fields(QPAllocatorSettings):
        assert f.metadata.get("unit") and f.metadata.get("source"), f.name
    assert DEFAULT.elevator_rate_limit == pytest.approx(math.radians(60))
    assert DEFAULT.nozzle_rate_limit == pytest.approx(math.radians(40))


@pytest.mark.parametrize("fn", [qp.exact_allocation, qp.exact_allocation_function, osqp_allocator.QPAllocator.allocate,
                                osqp_allocator.QPAllocator])
def test_public_api_documents_every_argument(fn):
    doc = inspect.getdoc(fn) or ""
    assert doc
    target = fn.__init__ if inspect.isclass(fn) else fn
    for arg in inspect.signature(target).parameters:
        if arg != "self":
            assert arg in doc, f"{fn.__qualname__}: {arg!r} undocumented"


def test_one_warm_started_allocator_meets_the_documented_accuracy_over_30000_problems():
    """The module's claim: every non-fallback answer agrees with the exact solution to <= 1e-9 rad.

    One allocator, so OSQP is warm-started from the previous (unrelated) problem every time; 5 % of
    the problems have q_bar = 0, 5 % T = 0, thrust down to 1e3 N.  Before the KKT check this seed
    gave 3.8e-7 rad (5.6e-5 rad with a 5 deg limit) on answers OSQP reported as solved.
    """
    n = 30_000
    rng = np.random.default_rng(7)
    qbar = np.where(rng.uniform(size=n) < 0.05, 0.0, 10 ** rng.uniform(2, 5.5, n))
    thrust = np.where(rng.uniform(size=n) < 0.05, 0.0, 10 ** rng.uniform(3, 6, n))
    m_ref = np.maximum(qbar * SC * P.elevator_limit + thrust * P.nozzle_arm * math.sin(P.nozzle_limit), 1.0)
    dM, kappa = rng.uniform(-2, 2, n) * m_ref, rng.uniform(0, 1, n)
    de0 = rng.uniform(-2, 2, n) * P.elevator_limit
    phi0 = rng.uniform(-2, 2, n) * P.nozzle_limit
    dt = rng.choice([0.001, 0.01, 0.05, 0.5], n)
    alloc = QPAllocator(P, DEFAULT)
    res = [alloc.allocate(*a) for a in zip(dM, kappa, qbar, thrust, de0, phi0, dt)]
    e = exact_allocation(dM, kappa, qbar, thrust, de0, phi0, dt, P, DEFAULT)
    fallback = np.array([r.fallback for r in res])
    err = np.maximum(np.abs([r.delta_e for r in res] - e.delta_e), np.abs([r.phi for r in res] - e.phi))
    assert alloc.solve_count == n and alloc.fallback_count == fallback.sum() <= 3
    assert alloc.repair_count == sum(r.repaired for r in res) <= 3
    assert err[~fallback].max() <= 1e-9
    zero = ~fallback & ((qbar == 0) | (thrust == 0))
    assert zero.sum() > 2000 and err[zero].max() <= 1e-9


def test_the_allocator_reports_the_vehicle_and_settings_it_solves_with():
    """``params`` and ``settings`` are the ones given, and its deflections stay within their limits."""
    s = QPAllocatorSettings(elevator_limit=0.1)
    alloc = QPAllocator(SIMPLE, s)
    assert alloc.params is SIMPLE and alloc.settings is s
    r = alloc.allocate(1e3, 0.0, SIMPLE_QBAR, SIMPLE_T, 0.0, 0.0, 1.0)  # far beyond both authorities
    assert abs(r.delta_e) <= min(alloc.params.elevator_limit, alloc.settings.elevator_limit) + 1e-9
    assert abs(r.phi) <= alloc.params.nozzle_limit + 1e-9
