"""The velocity loop's input of ``l1-scheduled``: the throttle normalized by a trim-grid schedule of dV_dot/dbeta.

Why (docs/FIDELITY.md, "The velocity loop scheduled"): the velocity loop's real input gain
omega_V = (dV_dot / dbeta) / b_V is q_bar S C_T'(beta) cos(alpha) / (m b_V).  It changes with q_bar
(27.7 at the paper's trim, 113 at 24 km, 0.49 at 5250 m/s / 50 km) and jumps by 7.7x where the
thrust fit (5) changes branch at beta = 1 (C_T' = 0.02576 below, 0.00336 above); the paper's omega_hat
projection set [5, 100] holds only part of the envelope.

The loop's output u is therefore not beta but the throttle *at the design trim* that would give the
same thrust acceleration: the throttle command is

    beta_c = C_T^-1( G_0 u / (g(q_bar) q_bar) ),    G_0 = g(q_bar_0) q_bar_0 C_T'(beta_0),

with g = (dV_dot / dbeta) / (q_bar C_T'(beta)) = S cos(alpha) / m a B-spline in log q_bar through the
grid trims of the flight-path schedule (the project's trim and exact Jacobian), C_T^-1 the exact inverse
of both branches of (5), and (q_bar_0, beta_0) the paper's trim.  Then dV_dot/du = G_0 (g at the trim
over its spline value) everywhere and on both branches: the loop's effective input gain stays at its
design value omega_V,0 = G_0 / b_V = 27.7, the paper's omega_hat at its trim.  The map is the identity at
the paper's trim (u = beta there).  The adaptation laws and the predictor see the applied throttle in
the loop's units, u_applied = g(q_bar) q_bar C_T(beta_applied) / G_0 (the map's exact inverse).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from hsv_casadi.core.effectiveness import thrust_coefficient, thrust_coefficient_slope
from hsv_casadi.core.params import AeroCoefficients

#: Lowest q_bar the map divides by, Pa (far below any trimmable point, ~7 kPa).
QBAR_FLOOR = 1.0


@dataclass(frozen=True, eq=False)
class VelocitySchedule:
    """The throttle map of the velocity loop and the grid behind it.

    Attributes
    ----------
    qbar, g : ndarray
        Grid dynamic pressure (Pa, increasing) and g = (dV_dot/dbeta) / (q_bar C_T'(beta)) (m^2/kg) of
        each grid trim.
    G0 : float
        dV_dot/du at the paper's trim, 1/s^2 per unit u (G_0 of the module docstring).
    omega_design : float
        G_0 / b_V: the loop's effective input gain everywhere (27.7).
    throttle : casadi.Function
        ``(qbar, u) -> beta_c``: the throttle command (unclipped) for the loop's output u.
    loop_input : casadi.Function
        ``(qbar, beta) -> u``: the exact inverse (the applied throttle in the loop's units).
    omega_real : casadi.Function
        ``(qbar, beta) -> (dV_dot/dbeta) / b_V`` as the schedule models it: g q_bar C_T'(beta) / b_V.
    input_slope : casadi.Function
        ``(qbar, beta) -> du/dbeta`` of ``loop_input``: the real input gain in the loop's units is
        (dV_dot/dbeta) / (b_V du/dbeta).
    """

    qbar: np.ndarray
    g: np.ndarray
    G0: float
    omega_design: float
    throttle: ca.Function
    loop_input: ca.Function
    omega_real: ca.Function
    input_slope: ca.Function


def build_velocity_schedule(qbar, V_beta, beta, qbar_design: float, beta_design: float, b_V: float,
                            aero: AeroCoefficients) -> VelocitySchedule:
    """The velocity loop's throttle map from grid trims (built once, by :mod:`hsv_casadi.control.scheduled`).

    Parameters
    ----------
    qbar, V_beta, beta : sequence of float
        Per grid trim (increasing q_bar): dynamic pressure (Pa), dV_dot/dbeta of the exact Jacobian (m/s^2)
        and the trim throttle (which branch of (5) it is on).
    qbar_design, beta_design : float
        q_bar (Pa) and throttle of the paper's trim, where u = beta.
    b_V : float
        b_V of eq. (27) (design.B_V, 0.3).
    aero : AeroCoefficients
        The thrust fit (5).
    """
    qbar, V_beta, beta = (np.asarray(a, float) for a in (qbar, V_beta, beta))
    g = V_beta / (qbar * np.asarray(thrust_coefficient_slope(beta, aero), float))
    log_q = np.log(qbar)
    spline = ca.interpolant("velocity_g", "bspline", [log_q], g)
    qs, us, bs = ca.SX.sym("qbar"), ca.SX.sym("u"), ca.SX.sym("beta")

    def g_of(q):  # held at its end values beyond the grid (g = S cos(alpha) / m changes < 2 % over it)
        return spline(ca.fmin(ca.fmax(ca.log(ca.fmax(q, QBAR_FLOOR)), float(log_q[0])), float(log_q[-1])))

    g0 = float(g_of(ca.DM(qbar_design)))
    G0 = g0 * qbar_design * float(thrust_coefficient_slope(beta_design, aero))
    scale = g_of(qs) * ca.fmax(qs, QBAR_FLOOR)  # dV_dot / dC_T
    c_T = G0 * us / scale  # the thrust coefficient that gives dV_dot = G0 u
    lean, off, rich = aero.thrust_lean_slope, aero.thrust_rich_offset, aero.thrust_rich_slope
    beta_c = ca.if_else(c_T < lean, c_T / lean, (c_T - off) / rich)  # (5) inverted, continuous at beta = 1
    throttle = ca.Function("velocity_throttle", [qs, us], [beta_c], ["qbar", "u"], ["beta_c"])
    u_of_beta = scale * thrust_coefficient(bs, aero) / G0
    loop_input = ca.Function("velocity_loop_input", [qs, bs], [u_of_beta], ["qbar", "beta"], ["u"])
    input_slope = ca.Function("velocity_input_slope", [qs, bs], [ca.jacobian(u_of_beta, bs)], ["qbar", "beta"],
                              ["du_dbeta"])
    omega_real = ca.Function("velocity_omega_real", [qs, bs], [scale * thrust_coefficient_slope(bs, aero) / b_V],
                             ["qbar", "beta"], ["omega"])
    return VelocitySchedule(qbar, g, G0, G0 / b_V, throttle, loop_input, omega_real, input_slope)
