"""The fixed-gain baseline's design derivatives against central differences of the model (issue 21).

``baseline_gains`` reads Z_alpha = d gamma_dot / d alpha, X_V = d V_dot / d V, X_beta = d V_dot / d beta,
M_alpha = d q_dot / d alpha and M_q = d q_dot / d q out of the CasADi Jacobian at the trim (a drawn
mutant reading Z_alpha from the alpha_dot row survived).  Here they come from central differences of
``model.dynamics`` at the nominal trim, every multiplier 1, and the gains are rebuilt from the
documented pole-placement formulas (module docstring of ``hsv_casadi/control/baseline.py``).
Measured agreement (2026-12-22): relative 4e-12 or better for every derived quantity; the tolerance is
1e-10 (the differences' truncation and rounding error, a factor of 25 above the measurement).
"""
import numpy as np

from hsv_casadi import vehicle_model
from hsv_casadi.control.baseline import BaselineSettings, baseline_gains
from hsv_casadi.control.design import E1_THETA, E2_THETA

RTOL = 1e-10


def _central(f, z, i, step):
    zp, zm = np.array(z, float), np.array(z, float)
    zp[i] += step
    zm[i] -= step
    return (f(zp) - f(zm)) / (2 * step)


def test_baseline_gains_follow_the_models_derivatives_at_the_trim(nominal_trim):
    model = vehicle_model()
    x0, u0 = np.asarray(nominal_trim.x, float), np.asarray(nominal_trim.u, float)
    ones = np.ones(model.n_parameters)
    fx = lambda x: np.asarray(model.dynamics(x, u0, ones), float).ravel()  # noqa: E731
    d_alpha = _central(fx, x0, 2, 1e-6)
    d_V = _central(fx, x0, 0, 1e-3)
    d_q = _central(fx, x0, 4, 1e-6)
    d_beta = _central(fx, x0, 5, 1e-6)  # the engine state beta (state 6 of 7)
    Z_alpha, M_alpha = d_alpha[3], d_alpha[4]
    X_V, M_q, X_beta = d_V[0], d_q[4], d_beta[0]

    s = BaselineSettings()
    g = baseline_gains(x0, u0, s)
    np.testing.assert_allclose([g.Z_alpha, g.X_beta], [Z_alpha, X_beta], rtol=RTOL)
    wg, zg, wv, zv = s.flight_path_bandwidth, s.flight_path_damping, s.velocity_bandwidth, s.velocity_damping
    np.testing.assert_allclose([g.k_p_gamma, g.k_i_gamma], [2 * zg * wg / Z_alpha - 1, wg**2 / Z_alpha], rtol=RTOL)
    np.testing.assert_allclose([g.k_p_V, g.k_i_V], [(2 * zv * wv + X_V) / X_beta, wv**2 / X_beta], rtol=RTOL)
    # pitch: (s^2 - E2 s - E1)(s + p_i) = s^3 + a2 s^2 + a1 s + a0, k_theta = a1 + M_alpha, k_q = a2 + M_q
    p_i = s.pitch_integrator_pole
    a2, a1, a0 = p_i - E2_THETA, -E1_THETA - E2_THETA * p_i, -E1_THETA * p_i
    np.testing.assert_allclose([g.k_theta, g.k_q, g.k_i_theta], [a1 + M_alpha, a2 + M_q, a0], rtol=RTOL)
    assert g.alpha_0 == x0[2] and g.beta_0 == u0[0]
