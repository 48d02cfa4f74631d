"""Hand-derived quantities of the model against automatic differentiation and finite differences.

dC_T/dbeta and dT/dbeta (eq. (27)), M_q, M* (eq. (8)), sigma_gamma (eq. (10)) and sigma_V
(eq. (28)) are written out by hand in :mod:`hsv_casadi.core.model`.  Here each is checked on both
branches of the thrust fit (beta < 1 and beta > 1) against ``casadi.jacobian`` of the model's
own dynamics or against central differences of the independent plain-Python model in
``tests/reference_model.py`` -- never against the same hand-written expression.
"""
import math

import casadi as ca
import numpy as np
import pytest

from hsv_casadi.core.model import NP, NU, NX, thrust_coefficient, thrust_coefficient_slope, vehicle_model
from hsv_casadi.core.params import AeroCoefficients
from tests import reference_model as ref
from trim import trim

# (x, u, p): trims on both thrust branches, and direct states with q, phi, delta_e != 0.
STATES = {
    "nominal trim, beta 0.18": lambda: _trim(4590.28, 33528.0, 0.0),
    "climb 10 deg at 42 km, beta 1.20": lambda: _trim(4590.28, 42000.0, math.radians(10.0)),
    "high altitude 47 km, beta 1.70": lambda: _trim(4590.28, 47000.0, 0.0),
    "direct, beta 0.6": lambda: ([4200.0, 30000.0, 0.04, -0.01, 0.02, 0.6, 0.3], [0.7, 0.01, -0.02],
                                 [1.2, 0.9, 1.1, 0.7, 0.95]),
    "direct, beta 1.5": lambda: ([5000.0, 40000.0, 0.06, 0.03, -0.015, 1.5, -0.2], [1.4, -0.02, 0.03],
                                 [0.8, 1.1, 0.9, 1.3, 1.05]),
}


def _trim(V, h, gamma):
    point = trim(V, h, gamma, 0.3)
    return list(point.x), list(point.u), [1.0] * NP


def _central(f, x, i, step):
    xp, xm = list(x), list(x)
    xp[i] += step
    xm[i] -= step
    return (f(xp) - f(xm)) / (2 * step)


@pytest.mark.parametrize("beta", [0.05, 0.4, 0.99, 1.0, 1.01, 1.5, 1.95])
def test_thrust_coefficient_slope_is_the_derivative_of_the_fit_on_each_branch(beta):
    aero = AeroCoefficients()
    b = ca.SX.sym("b")
    ad = float(ca.Function("d", [b], [ca.jacobian(thrust_coefficient(b, aero), b)])(beta))
    assert float(thrust_coefficient_slope(beta, aero)) == pytest.approx(ad, rel=1e-14)
    # Independent of CasADi: central (one-sided at the kink, from the rich side) differences of the fit.
    fit = lambda v: float(thrust_coefficient(v, aero))  # noqa: E731
    step = 1e-6
    fd = (fit(beta + step) - fit(beta)) / step if beta == 1.0 else (fit(beta + step) - fit(beta - step)) / (2 * step)
    assert float(thrust_coefficient_slope(beta, aero)) == pytest.approx(fd, rel=1e-6)
    assert fd == pytest.approx(aero.thrust_lean_slope if beta < 1 else aero.thrust_rich_slope, rel=1e-6)


@pytest.fixture(scope="module")
def jacobians():
    model = vehicle_model()
    x, u, p = ca.SX.sym("x", NX), ca.SX.sym("u", NU), ca.SX.sym("p", NP)
    xdot = model.dynamics(x, u, p)
    thrust = model.forces(x, u, p)[2]
    return model, ca.Function("J", [x, u, p], [ca.jacobian(xdot, x), ca.jacobian(thrust, x)])


@pytest.mark.parametrize("name", sorted(STATES))
def test_decomposition_terms_against_ad_and_the_independent_model(name, jacobians):
    model, J = jacobians
    x, u, p = STATES[name]()
    P = model.params
    V, h, alpha, gamma, q, beta = x[:6]
    V_r, V_r_dot = V - 3.0, 0.4
    M_q, M_star, sigma_gamma, sigma_V, dT_dbeta = (
        float(v) for v in model.decomposition(x, u, p, V_r, V_r_dot))
    dxdot_dx, dT_dx = (np.asarray(m) for m in J(x, u, p))

    # dT/dbeta (eq. (27)): AD of the model's thrust, and central differences of the independent thrust.
    assert dT_dbeta == pytest.approx(dT_dx[0, 5], rel=1e-12)
    assert dT_dbeta == pytest.approx(_central(ref.thrust, x, 5, 1e-5), rel=1e-7)
    # M_q (eq. (8)) = d q_dot / d q: q enters q_dot only through C_M(q).
    assert M_q == pytest.approx(dxdot_dx[4, 4], rel=1e-12)
    q_dot_ref = lambda s: ref.xdot(s, u, p)[4]  # noqa: E731
    assert M_q == pytest.approx(_central(q_dot_ref, x, 4, 1e-4), rel=1e-7)
    # M* (eq. (8)): q_dot with q = 0 and no control moment (delta_e = 0, phi = 0), independent model.
    x0 = list(x)
    x0[4] = 0.0
    assert M_star == pytest.approx(ref.xdot(x0, [u[0], 0.0, 0.0], p)[4], rel=1e-9)
    # sigma_gamma (eq. (10)) from the independent gamma_dot and thrust.
    xd = ref.xdot(x, u, p)
    T = ref.thrust(x)
    k = T / (P.mass * V)
    assert sigma_gamma == pytest.approx(xd[3] + k * gamma - k * (alpha + gamma), rel=1e-9, abs=1e-15)
    # sigma_V (eq. (28)) with dT/dbeta from central differences of the independent thrust.
    r = h + P.earth_radius
    dT_fd = _central(ref.thrust, x, 5, 1e-5)
    want = -dT_fd / P.mass * beta + 2 * P.gravitational_parameter * math.sin(gamma) / r**2 * (V - V_r) \
        + xd[0] - V_r_dot
    scale = abs(dT_fd / P.mass * beta) + abs(xd[0]) + abs(V_r_dot)
    assert sigma_V == pytest.approx(want, abs=1e-9 * scale)


def test_the_states_cover_both_thrust_branches():
    betas = [STATES[n]()[0][5] for n in STATES]
    assert min(betas) < 1 < max(betas) and sum(b > 1 for b in betas) >= 3
