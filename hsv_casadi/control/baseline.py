"""A non-adaptive baseline on the same loop structure: fixed-gain PI loops from the trim linearization.

Same cascade as the L1 design (velocity loop -> beta_c; flight-path loop -> theta_c; pitch loop
-> Delta M_c -> allocation (34)-(35)), same reference and kappa filters, same allocation, but each
loop is a fixed-gain PI(D) law whose gains place the poles of the loop's linearization at the trim:

* pitch: Delta M_c = Delta M_c0 - k_theta (theta - theta_c) - k_q q - k_i int(theta - theta_c), with
  q_dot = M_alpha d_alpha + M_q q + Delta M' (M_alpha, M_q from the Jacobian); closed-loop
  polynomial (s^2 + 1.8 s + 1.3)(s + 0.5): the L1 pitch reference model A_m,theta (13) plus an
  integrator pole;
* flight path: theta_c = gamma_r + alpha_0 + gamma_r_dot / Z_alpha + k_p e + k_i int e, e = gamma_r - gamma,
  with gamma_dot = Z_alpha (theta - gamma - alpha_0) (Z_alpha = d gamma_dot / d alpha) and theta = theta_c:
  s^2 + 2 zeta w s + w^2, w = 0.4 rad/s, zeta = 0.8 (a third of the pitch loop's 1.14 rad/s);
* velocity: beta_c = beta_0 + V_r_dot / X_beta + k_p e + k_i int e, e = V_r - V, with
  V_dot = X_V dV + X_beta d beta (engine lag neglected): w = 0.3 rad/s, zeta = 0.8.

The throttle integrator stops while the command is saturated in the direction of the error
(anti-windup).  Gains are computed once, at the nominal trim of the run, and never scheduled:
this is what a fixed-gain design gives when the vehicle climbs away from its design point.

The gains and trim offsets (:class:`BaselineGains`) are not constants of the step: they are the
controller state ``baseline_design``, which the step carries unchanged and the design's ``init``
fills.  So one step Function, and one compiled flight, serves every design trim (a campaign that
trims each run at its own uncertain start designs each run anew without compiling anew); the
arithmetic is the same operations on the same values as with the numbers written in.
"""
from __future__ import annotations

from dataclasses import astuple, dataclass, fields
from functools import lru_cache
from typing import Optional

import casadi as ca
import numpy as np


from hsv_casadi.core.effectiveness import delivered_moment, dynamic_pressure, thrust
from hsv_casadi.core.linearize import jacobian_function
from hsv_casadi.core.model import vehicle_model
from hsv_casadi.core.params import AeroCoefficients, VehicleParams
from hsv_casadi.core.params import sourced as _f
from hsv_casadi.core.validation import POSITIVE, check_fields

from .design import E1_THETA, E2_THETA
from .controller import Controller, ControllerSettings, actuate, assemble, front_end




@dataclass(frozen=True)
class BaselineSettings:
    """Closed-loop targets of the three PI loops (design choices, see the module docstring)."""

    pitch_integrator_pole: float = _f(0.5, "1/s", "design choice: integrator pole beside the L1 pitch reference model (13)", POSITIVE)
    flight_path_bandwidth: float = _f(0.4, "rad/s", "design choice: a third of the pitch loop's natural frequency", POSITIVE)
    flight_path_damping: float = _f(0.8, "-", "design choice", POSITIVE)
    velocity_bandwidth: float = _f(0.3, "rad/s", "design choice", POSITIVE)
    velocity_damping: float = _f(0.8, "-", "design choice", POSITIVE)

    def __post_init__(self) -> None:
        check_fields(self, "baseline setting")


@dataclass(frozen=True)
class BaselineGains:
    """Gains and trim offsets of the baseline (SI)."""

    k_theta: float
    k_q: float
    k_i_theta: float
    k_p_gamma: float
    k_i_gamma: float
    k_p_V: float
    k_i_V: float
    Z_alpha: float
    X_beta: float
    alpha_0: float
    beta_0: float
    delta_M_c0: float


def baseline_gains(x0, u0, settings: BaselineSettings = BaselineSettings(), params: VehicleParams = VehicleParams(),
                   aero: AeroCoefficients = AeroCoefficients()) -> BaselineGains:
    """Pole-placement gains from the nominal linearization at the trim (x0, u0).

    Parameters
    ----------
    x0, u0 : sequence of float
        Trim state and input.
    settings : BaselineSettings
        Closed-loop targets.
    params, aero :
        Nominal vehicle.
    """
    x0, u0 = np.asarray(x0, float), np.asarray(u0, float)
    model = vehicle_model(params, aero)  # the nominal vehicle: every multiplier 1
    A, B, _, _ = (np.array(M) for M in jacobian_function(model)(x0, u0, np.ones(model.n_parameters)))
    M_alpha, M_q = A[4, 2], A[4, 4]
    Z_alpha, X_V, X_beta = A[3, 2], A[0, 0], A[0, 5]
    a2, a1, a0 = np.poly(np.r_[np.roots([1.0, -E2_THETA, -E1_THETA]), -settings.pitch_integrator_pole])[1:]
    wg, zg = settings.flight_path_bandwidth, settings.flight_path_damping
    wv, zv = settings.velocity_bandwidth, settings.velocity_damping
    h, V = x0[1], x0[0]
    qbar = dynamic_pressure(V, h, params)
    delta_M = delivered_moment(qbar, float(thrust(qbar, u0[0], params, aero)), u0[1], u0[2], params)
    return BaselineGains(k_theta=float(a1 + M_alpha), k_q=float(a2 + M_q), k_i_theta=float(a0),
                         k_p_gamma=float(2 * zg * wg / Z_alpha - 1), k_i_gamma=float(wg**2 / Z_alpha),
                         k_p_V=float((2 * zv * wv + X_V) / X_beta), k_i_V=float(wv**2 / X_beta),
                         Z_alpha=float(Z_alpha), X_beta=float(X_beta), alpha_0=float(x0[2]), beta_0=float(u0[0]),
                         delta_M_c0=float(delta_M / params.pitch_inertia))


def build_baseline(x0, u0, controller: ControllerSettings = ControllerSettings(),
                   settings: BaselineSettings = BaselineSettings(), params: VehicleParams = VehicleParams(),
                   aero: AeroCoefficients = AeroCoefficients()) -> Controller:
    """The baseline controller (same step signature as the L1 controller), built once per trim.

    Parameters
    ----------
    x0, u0 : sequence of float
        Trim the gains are designed at.
    controller : ControllerSettings
        Supplies the period ``dt`` (the L1-specific fields are unused).
    settings : BaselineSettings
        Closed-loop targets.
    params, aero :
        Nominal vehicle.
    """
    return _build_baseline(tuple(np.asarray(x0, float).tolist()), tuple(np.asarray(u0, float).tolist()),
                           controller, settings, params, aero)


def build_for_run(settings: ControllerSettings, params: VehicleParams, aero: AeroCoefficients, point=None,
                  kind_settings: Optional[BaselineSettings] = None) -> Controller:
    """The registry's builder of ``baseline`` (:mod:`hsv_casadi.core.registry`): designed at the run's trim ``point``."""
    if point is None:
        raise TypeError("the baseline is designed at a trim: pass the run's trim point")
    return build_baseline(point.x, point.u, settings, kind_settings or BaselineSettings(), params=params, aero=aero)


#: The controller-state part that holds the design (:class:`BaselineGains`, in field order).
DESIGN_PART = "baseline_design"


@lru_cache(maxsize=32)
def _build_baseline(x0: tuple, u0: tuple, controller: ControllerSettings, settings: BaselineSettings,
                    params: VehicleParams, aero: AeroCoefficients) -> Controller:
    g = baseline_gains(x0, u0, settings, params, aero)
    step, layout = _baseline_step(controller, params, aero)
    x0s, u0s = ca.SX.sym("x0", 7), ca.SX.sym("u0", 3)
    k0, V0, gam0 = ca.SX.sym("kappa0"), ca.SX.sym("V0"), ca.SX.sym("gamma0")
    c0 = [V0, V0, 0, gam0, gam0, 0, k0, k0, 0, 0, 0, 0]  # integrators start empty
    c0 += list(astuple(g))  # the design this controller flies
    if controller.allocator == "qp":
        c0 += [u0s[1], u0s[2]]  # previous deflections for the rate limits
    init = ca.Function("baseline_controller_init", [x0s, u0s, k0, V0, gam0], [ca.vertcat(*c0)],
                       ["x0", "u0", "kappa0", "V0", "gamma0"], ["c0"])
    return Controller(controller, params, aero, step, layout, {}, init, "baseline", constant_parts=(DESIGN_PART,))


@lru_cache(maxsize=8)
def _baseline_step(controller: ControllerSettings, params: VehicleParams, aero: AeroCoefficients) -> tuple:
    """``(step, layout)``: the baseline's step for any design (its gains read from the state ``baseline_design``)."""
    dt = controller.dt
    fe, layout = front_end(dt, [("baseline", 3), (DESIGN_PART, len(fields(BaselineGains)))], controller.allocator)
    x, integ = fe.x, fe.parts["baseline"]
    g = BaselineGains(*ca.vertsplit(fe.parts[DESIGN_PART]))
    V, alpha, gamma, q = x[0], x[2], x[3], x[4]
    theta = alpha + gamma
    e_V, e_gamma = fe.V_r - V, fe.gamma_r - gamma
    beta_c_raw = g.beta_0 + fe.V_r_dot / g.X_beta + g.k_p_V * e_V + g.k_i_V * integ[0]
    theta_c = fe.gamma_r + g.alpha_0 + fe.gamma_r_dot / g.Z_alpha + g.k_p_gamma * e_gamma + g.k_i_gamma * integ[1]
    e_theta = theta - theta_c
    delta_M_c = g.delta_M_c0 - g.k_theta * e_theta - g.k_q * q - g.k_i_theta * integ[2]
    winding = ca.logic_or(ca.logic_and(beta_c_raw >= params.throttle_max, e_V > 0),
                          ca.logic_and(beta_c_raw <= params.throttle_min, e_V < 0))
    nxt = {"baseline": ca.vertcat(integ[0] + dt * ca.if_else(winding, 0.0, e_V), integ[1] + dt * e_gamma,
                                  integ[2] + dt * e_theta),
           DESIGN_PART: fe.parts[DESIGN_PART]}  # carried unchanged
    act = actuate(fe, beta_c_raw, delta_M_c, controller, params, aero)
    step = assemble(fe, layout, nxt, act, beta_c_raw, theta_c, delta_M_c, [0.0] * 9, "baseline_controller_step")
    return step, dict(layout.slices)
