"""Longitudinal winged-cone dynamics as CasADi SX Functions (paper eqs. (1)-(11)).

State, input and parameter vectors
----------------------------------
x = [V, h, alpha, gamma, q, beta, beta_dot]   (m/s, m, rad, rad, rad/s, -, 1/s)
u = [beta_c, delta_e, phi]                    (-, rad, rad)
p = the multipliers of the model's parameter set (``parameters``, names of
    :data:`hsv_casadi.core.uncertain.UNCERTAIN_PARAMETERS`), nominally 1; by default the
    five of Table 1 in the order of eq. (42).

All Functions are built once per ``(VehicleParams, AeroCoefficients, parameters)`` and
cached (:func:`vehicle_model`); call them numerically as often as needed, or
call them on MX/SX symbols to embed them in larger expressions (controllers,
integrators, code generation).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca

from .effectiveness import air_density, thrust_coefficient, thrust_coefficient_slope
from .errors import InputRangeError
from .params import AeroCoefficients, VehicleParams
from .uncertain import MODEL_TERMS, PAPER_PARAMETERS, UNCERTAIN_PARAMETERS, check_parameter_set

STATE_NAMES: tuple[str, ...] = ("V", "h", "alpha", "gamma", "q", "beta", "beta_dot")
STATE_UNITS: tuple[str, ...] = ("m/s", "m", "rad", "rad", "rad/s", "-", "1/s")
INPUT_NAMES: tuple[str, ...] = ("beta_c", "delta_e", "phi")
INPUT_UNITS: tuple[str, ...] = ("-", "rad", "rad")
#: The tracked outputs ``y`` of :attr:`VehicleModel.output` (the loops' commands are on V and gamma).
TRACKED_NAMES: tuple[str, ...] = ("V", "gamma")
#: Every signal of :attr:`VehicleModel.signals`, by name, with its unit: each state, the pitch attitude
#: theta = alpha + gamma, the normal load factor n_z (docs/FIDELITY.md), the dynamic pressure and the
#: effector signals (the three inputs, the thrust, the elevator's and the nozzle's pitching moments).
#: These are the outputs of the linearization (:mod:`hsv_casadi.core.linearize`).
OUTPUT_NAMES: tuple[str, ...] = ("V", "h", "alpha", "gamma", "q", "beta", "beta_dot", "theta", "n_z", "q_bar",
                                 "beta_c", "delta_e", "phi", "thrust", "elevator_moment", "nozzle_moment")
OUTPUT_UNITS: tuple[str, ...] = ("m/s", "m", "rad", "rad", "rad/s", "-", "1/s", "rad", "g", "Pa",
                                 "-", "rad", "rad", "N", "N m", "N m")
NX, NU = len(STATE_NAMES), len(INPUT_NAMES)
#: Size of ``p`` for the paper's parameter set (a model of another set: ``VehicleModel.n_parameters``).
NP = len(PAPER_PARAMETERS)


def multipliers(p, parameters: tuple[str, ...]) -> dict:
    """``{model term: p[i]}`` for the parameter set ``parameters`` (terms outside the set are absent: factor 1)."""
    return {UNCERTAIN_PARAMETERS[name].term: p[i] for i, name in enumerate(parameters)}


def term_multipliers(p, parameters: tuple) -> dict:
    """``{model term: float}`` for every term of :data:`MODEL_TERMS`: the values of ``p`` by name, 1.0 outside the set.

    For numerical estimates (a trim's initial guess); the Functions multiply only the terms in the set.
    """
    return {**{t: 1.0 for t in MODEL_TERMS}, **{k: float(v) for k, v in multipliers(p, parameters).items()}}


def _scaled(eps: dict, term: str, value):
    """``eps[term] * value``, or ``value`` itself when the set has no multiplier on ``term`` (no ``* 1`` in the graph)."""
    return eps[term] * value if term in eps else value


def _terms(x, u, p, params: VehicleParams, aero: AeroCoefficients, parameters: tuple[str, ...] = PAPER_PARAMETERS) -> dict:
    """The quantities of eqs. (1)-(5) the model's Functions are built from, as symbolic expressions."""
    V, h, alpha, gamma, q, beta, beta_dot = (x[i] for i in range(NX))
    beta_c, delta_e, phi = (u[i] for i in range(NU))
    eps = multipliers(p, parameters)
    P, A = params, aero

    rho = air_density(h, P)
    dynamic_pressure = 0.5 * rho * V**2
    r = h + P.earth_radius
    mass = _scaled(eps, "mass", P.mass)
    c_e = _scaled(eps, "c_e", P.elevator_coefficient)  # Table 1: uncertainty on the elevator derivative

    # eq. (5), each coefficient scaled by its multiplier (when the set has one).
    C_L = _scaled(eps, "C_L", A.lift_alpha) * alpha
    C_D = _scaled(eps, "C_D", A.drag_alpha2 * alpha**2 + A.drag_alpha * alpha + A.drag_zero)
    C_T = _scaled(eps, "C_T", thrust_coefficient(beta, A))
    C_M_alpha = _scaled(eps, "C_M_alpha", A.moment_alpha2 * alpha**2 + A.moment_alpha * alpha + A.moment_zero)
    pitch_damping_poly = A.pitch_damping_alpha2 * alpha**2 + A.pitch_damping_alpha * alpha + A.pitch_damping_zero
    C_M_q = _scaled(eps, "C_M_q", q) * P.mean_chord / (2 * V) * pitch_damping_poly
    C_M_de0 = -c_e * alpha

    # eq. (2)
    qS = dynamic_pressure * P.reference_area
    lift, drag, thrust = qS * C_L, qS * C_D, qS * C_T
    elevator_moment = qS * P.mean_chord * c_e * delta_e
    nozzle_moment = thrust * P.nozzle_arm * ca.sin(phi)
    control_moment = elevator_moment + nozzle_moment
    aero_moment = qS * P.mean_chord * (C_M_alpha + C_M_de0 + C_M_q)
    pitching_moment = aero_moment + control_moment

    # eq. (1)
    mu = P.gravitational_parameter
    V_dot = (thrust * ca.cos(alpha + phi) - drag) / mass - mu * ca.sin(gamma) / r**2
    gamma_dot = (lift + thrust * ca.sin(alpha + phi)) / (mass * V) - (mu - V**2 * r) * ca.cos(gamma) / (V * r**2)
    h_dot = V * ca.sin(gamma)
    alpha_dot = q - gamma_dot
    q_dot = pitching_moment / P.pitch_inertia
    # eq. (4)
    wn, zeta = P.engine_natural_frequency, P.engine_damping
    beta_ddot = -2 * zeta * wn * beta_dot - wn**2 * beta + wn**2 * beta_c

    # The normal load factor: the specific force normal to the velocity, in the plane of symmetry,
    # positive up (lift and the thrust's normal component over the weight at the surface, m g_0 with
    # g_0 = mu / R_E^2); docs/FIDELITY.md.  Level flight at 4590 m/s gives n_z < 1 (centrifugal relief).
    g_0 = P.gravitational_parameter / P.earth_radius**2
    n_z = (lift + thrust * ca.sin(alpha + phi)) / (mass * g_0)
    signals = ca.vertcat(V, h, alpha, gamma, q, beta, beta_dot, alpha + gamma, n_z, dynamic_pressure,
                         beta_c, delta_e, phi, thrust, elevator_moment, nozzle_moment)  # OUTPUT_NAMES, in order

    return dict(
        V=V, alpha=alpha, gamma=gamma, beta=beta, phi=phi, r=r, rho=rho, eps=eps, mass=mass,
        dynamic_pressure=dynamic_pressure, C_M_alpha=C_M_alpha, C_M_q=C_M_q, C_M_de0=C_M_de0,
        pitch_damping_poly=pitch_damping_poly, lift=lift, drag=drag, thrust=thrust, elevator_moment=elevator_moment,
        nozzle_moment=nozzle_moment, control_moment=control_moment, pitching_moment=pitching_moment,
        xdot=ca.vertcat(V_dot, h_dot, alpha_dot, gamma_dot, q_dot, beta_dot, beta_ddot), signals=signals,
    )


@dataclass(frozen=True)
class VehicleModel:
    """Cached CasADi Functions of one vehicle.  Build with :func:`vehicle_model`.

    Attributes
    ----------
    dynamics : casadi.Function
        ``(x[7], u[3], p[n_parameters]) -> xdot[7]``, eqs. (1) and (4).
    forces : casadi.Function
        ``(x, u, p) -> (lift, drag, thrust, pitching_moment, control_moment, dynamic_pressure)``,
        N, N, N, N m, N m, Pa; eqs. (2), (3), (5).  ``pitching_moment`` is M_yy and
        ``control_moment`` is Delta M.
    output : casadi.Function
        ``x -> y = [V, gamma]`` (:data:`TRACKED_NAMES`).
    decomposition : casadi.Function
        ``(x, u, p, V_r, V_r_dot) -> (M_q, M_star, sigma_gamma, sigma_V, thrust_per_throttle)``,
        the terms of eqs. (8), (10) and (28) (1/s, rad/s^2, rad/s, m/s^2, N).
    params, aero :
        The constants the Functions were built from.
    parameters : tuple of str
        The parameter set: the names of the multipliers in ``p``, in order.
    signals : casadi.Function
        ``(x, u, p) -> s`` with one entry per :data:`OUTPUT_NAMES` (units :data:`OUTPUT_UNITS`): every
        state, theta, n_z, q_bar and the effector signals; the outputs of the linearization.
    """

    params: VehicleParams
    aero: AeroCoefficients
    dynamics: ca.Function
    forces: ca.Function
    output: ca.Function
    decomposition: ca.Function
    trim_terms: ca.Function
    parameters: tuple = PAPER_PARAMETERS
    signals: ca.Function = None

    @property
    def n_parameters(self) -> int:
        """Number of multipliers in ``p``."""
        return len(self.parameters)


def vehicle_model(params: VehicleParams = VehicleParams(), aero: AeroCoefficients = AeroCoefficients(),
                  parameters: tuple = PAPER_PARAMETERS) -> VehicleModel:
    """Build (once per constant set and parameter set) and return the vehicle's CasADi Functions.

    Parameters
    ----------
    params : VehicleParams
        Mass, geometry, environment, engine and actuator constants.
    aero : AeroCoefficients
        The eq. (5) fits.
    parameters : sequence of str
        The uncertain parameters ``p`` holds, names of :data:`hsv_casadi.core.uncertain.UNCERTAIN_PARAMETERS`
        (default: the paper's five, eq. (42)); each multiplies its model term, the others are 1.
    """
    # positional, so vehicle_model() and vehicle_model(VehicleParams()) share
    return _vehicle_model(params, aero, check_parameter_set(parameters))


@lru_cache(maxsize=32)
def _vehicle_model(params: VehicleParams, aero: AeroCoefficients, parameters: tuple = PAPER_PARAMETERS) -> VehicleModel:
    unknown = sorted({UNCERTAIN_PARAMETERS[n].term for n in parameters} - set(MODEL_TERMS))
    if unknown:  # a registry entry naming a term this model does not apply
        raise InputRangeError(f"the model applies no multiplier to term(s) {', '.join(unknown)}")
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    p = ca.SX.sym("p", len(parameters))
    t = _terms(x, u, p, params, aero, parameters)

    dynamics = ca.Function("hsv_dynamics", [x, u, p], [t["xdot"]], ["x", "u", "p"], ["xdot"])
    forces = ca.Function(
        "hsv_forces", [x, u, p],
        [t["lift"], t["drag"], t["thrust"], t["pitching_moment"], t["control_moment"], t["dynamic_pressure"]],
        ["x", "u", "p"], ["lift", "drag", "thrust", "pitching_moment", "control_moment", "dynamic_pressure"])
    output = ca.Function("hsv_output", [x], [ca.vertcat(x[0], x[3])], ["x"], ["y"])

    # eqs. (7)-(11) and (27)-(28): the split the L1 loops are designed on.
    V, alpha, gamma, r = t["V"], t["alpha"], t["gamma"], t["r"]
    mu, m, I_yy = params.gravitational_parameter, t["mass"], params.pitch_inertia
    theta = alpha + gamma
    M_q = t["rho"] * V * params.reference_area * params.mean_chord**2 / (4 * I_yy)
    if "C_M_q" in t["eps"]:
        M_q = M_q * t["eps"]["C_M_q"]
    M_q = M_q * t["pitch_damping_poly"]  # eq. (8), with the Table 1 multiplier on C_M(q)
    M_star = t["dynamic_pressure"] * params.reference_area * params.mean_chord / I_yy * (t["C_M_alpha"] + t["C_M_de0"])
    T_over_mV = t["thrust"] / (m * V)
    gamma_dot = t["xdot"][3]
    sigma_gamma = gamma_dot + T_over_mV * gamma - T_over_mV * theta  # eq. (10)
    V_r = ca.SX.sym("V_r")
    V_r_dot = ca.SX.sym("V_r_dot")
    V_e = V - V_r
    thrust_per_throttle = t["dynamic_pressure"] * params.reference_area * _scaled(
        t["eps"], "C_T", thrust_coefficient_slope(t["beta"], aero))
    sigma_V = (-thrust_per_throttle / m * t["beta"] + 2 * mu * ca.sin(gamma) / r**2 * V_e
               + t["xdot"][0] - V_r_dot)  # eq. (28)
    decomposition = ca.Function(
        "hsv_decomposition", [x, u, p, V_r, V_r_dot], [M_q, M_star, sigma_gamma, sigma_V, thrust_per_throttle],
        ["x", "u", "p", "V_r", "V_r_dot"], ["M_q", "M_star", "sigma_gamma", "sigma_V", "thrust_per_throttle"])

    # Absolute sizes of the terms of the V, gamma and q equations: the denominators of the
    # relative trim residual (a residual is judged against the largest forces it balances).
    Tc, Ts = t["thrust"] * ca.cos(alpha + t["phi"]), t["thrust"] * ca.sin(alpha + t["phi"])
    qSc = t["dynamic_pressure"] * params.reference_area * params.mean_chord
    scale_V = (ca.fabs(Tc) + ca.fabs(t["drag"])) / m + ca.fabs(mu * ca.sin(gamma)) / r**2
    scale_gamma = ((ca.fabs(t["lift"]) + ca.fabs(Ts)) / (m * V)
                   + (mu / r**2 + V**2 / r) * ca.fabs(ca.cos(gamma)) / V)
    scale_q = (qSc * (ca.fabs(t["C_M_alpha"]) + ca.fabs(t["C_M_de0"]) + ca.fabs(t["C_M_q"]))
               + ca.fabs(t["elevator_moment"]) + ca.fabs(t["nozzle_moment"])) / I_yy
    trim_terms = ca.Function(
        "hsv_trim_terms", [x, u, p],
        [ca.vertcat(scale_V, scale_gamma, scale_q), t["elevator_moment"], t["nozzle_moment"], qSc],
        ["x", "u", "p"], ["scales", "elevator_moment", "nozzle_moment", "qSc"])

    signals = ca.Function("hsv_signals", [x, u, p], [t["signals"]], ["x", "u", "p"], ["s"])
    return VehicleModel(params, aero, dynamics, forces, output, decomposition, trim_terms, parameters, signals)
