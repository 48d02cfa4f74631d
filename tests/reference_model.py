"""Independent plain-Python implementation of the paper's eqs. (1)-(5), for cross-checks.

Written from the paper and the imperial constants of Wang & Stengel directly,
without importing hsv_casadi, so that a slip in the CasADi model shows up as a
disagreement rather than being copied into the test.
"""
import math

SLUG, FT = 14.5939029372, 0.3048
m, Iyy, S, cbar = 9375 * SLUG, 7e6 * SLUG * FT**2, 3603 * FT**2, 80 * FT
ce, mu, RE, l_nozzle = 0.0292, 1.39e16 * FT**3, 20903500 * FT, 23.16
wn, zeta = 20.0, 0.7


def xdot(x, u, p=(1, 1, 1, 1, 1), mass=None, lift_slope=0.6203):
    """Eqs. (1), (4); ``mass`` (kg, default Wang & Stengel's) and ``lift_slope`` (C_L per rad) may be changed."""
    m_ = m if mass is None else mass
    V, h, a, g, q, b, bd = x
    bc, de, phi = u
    rho = 1.2266 * math.exp(-h / 7315.2)
    qbar = 0.5 * rho * V * V
    r = h + RE
    c_e = ce * p[4]
    CL = p[0] * lift_slope * a
    CD = p[1] * (0.6450 * a * a + 0.0043378 * a + 0.003772)
    CT = 0.02576 * b if b < 1 else 0.0224 + 0.00336 * b
    CMa = p[2] * (-0.035 * a * a + 0.036617 * a + 5.3261e-6)
    CMq = p[3] * q * cbar / (2 * V) * (-6.796 * a * a + 0.3015 * a - 0.2289)
    L, D, T = qbar * S * CL, qbar * S * CD, qbar * S * CT
    dM = qbar * S * cbar * c_e * de + T * l_nozzle * math.sin(phi)
    M = qbar * S * cbar * (CMa - c_e * a + CMq) + dM
    Vd = (T * math.cos(a + phi) - D) / m_ - mu * math.sin(g) / r**2
    gd = (L + T * math.sin(a + phi)) / (m_ * V) - (mu - V * V * r) * math.cos(g) / (V * r * r)
    return [Vd, V * math.sin(g), q - gd, gd, M / Iyy, bd, -2 * zeta * wn * bd - wn**2 * b + wn**2 * bc]


def thrust(x):
    """T = q_bar S C_T(beta), N, eqs. (2), (3), (5) (same constants as :func:`xdot`)."""
    V, h, b = x[0], x[1], x[5]
    qbar = 0.5 * 1.2266 * math.exp(-h / 7315.2) * V * V
    return qbar * S * (0.02576 * b if b < 1 else 0.0224 + 0.00336 * b)
