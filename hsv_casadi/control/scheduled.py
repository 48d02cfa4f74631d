"""A scheduled L1 design beyond the paper: the paper's three loops, the flight-path gain and the velocity input scheduled.

Why (docs/FIDELITY.md, "Beyond the paper: l1-scheduled"): the flight-path loop's real input gain,
omega_gamma = (d gamma_dot / d alpha) / b_gamma = Z_alpha / b_gamma, is almost exactly proportional
to q_bar / V (Z_alpha V / q_bar varies by < 3 % over the trimmable envelope).  On the paper's
+0.8 deg segment q_bar falls from 132 to 18 kPa, omega_gamma by ~7.7x, and with it the loop's
effective bandwidth C_gamma(s) = k omega D F / (1 + k omega D F).  Two changes restore it:

* **gain schedule**: k_gamma(V, q_bar) = k_gamma omega_gamma(V0, q_bar0) / omega_gamma(V, q_bar), so that
  k omega stays at its design value (k_gamma = 36 at the paper's trim: 12 x ``gain_factor``, with
  omega_c,gamma = 2.5 rad/s and D_gamma's pole pair at 3x its natural frequency, which the higher gain needs;
  docs/FIDELITY.md); omega_gamma(V, q_bar) = g(q_bar) q_bar / V with g a B-spline in
  log q_bar through g = Z_alpha V / q_bar of a grid of nominal trims (the project's trim and exact
  Jacobian), computed once and evaluated inside the step (it code-generates as plain expressions);
* **reference-rate feedforward**: the flight-path loop's reference is r = gamma_r + gamma_r_dot / |A_m,gamma|,
  which makes the reference filter's output (38)-(41) an exact trajectory of the loop's desired
  dynamics gamma_dot = A_m (gamma - r) (k_g b = -A_m); the paper's r = gamma_r lags it by 1/0.24 s
  and sets a 4.8 % floor on the peak error.

* **flight-path input in the loop's units**: the flight-path loop's adaptation laws and predictor see
  theta_c over the gain scale, so that the input gain they estimate is omega_gamma(V0, q_bar0) (times
  eps_CL) everywhere, inside its omega_hat set [0.1, 5] (seeing theta_c it is 7.95 at 5400 m/s / 24 km);
* **velocity-loop input schedule**: the velocity loop commands the throttle that gives, at the measured
  q_bar and on either branch of the thrust fit (5), the thrust acceleration its output would give at
  the paper's trim (:mod:`hsv_casadi.control.velocity_schedule`, from the same grid trims), so that its
  real input gain stays at the paper's-trim value 27.7 inside its omega_hat set [5, 100] (unscheduled:
  0.49 at 5250 m/s / 50 km, 113 at 24 km).

* **a faster pitch loop**: D_theta (20) at omega_c,theta = 24 rad/s and k_theta = 12 (the paper's 6 and
  3: C_theta of the same shape, k / omega_c = 0.5, 4x the bandwidth) and the pitch reference model (13)
  at twice the paper's natural frequency (e1 = -5.2, e2 = -3.6: 2.28 rad/s, damping 0.79).  With the
  paper's pitch loop the sampled closed loop has an unstable ~1.2 rad/s mode at the Table 1 corners with
  +15 % pitch instability (eps_CM_alpha 1.15) from ~130 kPa, linearized at kappa = 0 (corners 22, 28 and 30
  at the paper's trim already; ``hsv l1-check --corners`` checks the closed loop at every corner trim),
  and a 1-s lift-slope process reaches 5.5 % of the step.

Everything else (predictors, adaptation laws, the other projection bounds and reference models, the allocation)
is the paper's, as in :mod:`hsv_casadi.controller`.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Optional

import casadi as ca
import numpy as np

from hsv_casadi.core.effectiveness import dynamic_pressure
from hsv_casadi.core.errors import InputRangeError, TrimInfeasibleError
from hsv_casadi.core.linearize import jacobian_function
from hsv_casadi.core.model import vehicle_model
from hsv_casadi.core.params import NOMINAL_ALTITUDE, NOMINAL_SPEED, AeroCoefficients, VehicleParams
from hsv_casadi.core.params import sourced as _f
from trim import trim

from .controller import (Controller, ControllerSettings, _integrator_direction, _l1_init_function, actuate,
                         adapt_and_assemble, front_end, memoized_controller)
from .design import B_V, D_gamma, D_theta
from .loop import loop_step
from .velocity_schedule import VelocitySchedule, build_velocity_schedule

DESIGN_V = NOMINAL_SPEED  # m/s, the paper's trim (Section 4.1): where the schedule equals the paper's gain
DESIGN_H = NOMINAL_ALTITUDE  # m


@dataclass(frozen=True)
class ScheduleSettings:
    """How the flight-path schedule is built, and which parts of the design are on (for the ablations)."""

    schedule_speed: float = _f(4840.0, "m/s", "design choice: middle of the paper-case2 speeds (4590 -> 5090 m/s); "
                               "g = Z_alpha V / q_bar changes < 1.5 % over that range")
    h_min: float = _f(24000.0, "m", "lowest grid altitude (q_bar ~ 460 kPa at the schedule speed)")
    h_step: float = _f(1000.0, "m", "grid spacing in altitude; the grid stops at the last trimmable altitude")
    h_max: float = _f(60000.0, "m", "highest altitude tried (the throttle limit ends the grid near 48 km)")
    gain_schedule: bool = _f(True, "-", "schedule k_gamma with omega_gamma(V0, q_bar0) / omega_gamma(V, q_bar)")
    gamma_feedforward: bool = _f(True, "-", "r = gamma_r + gamma_r_dot / |A_m,gamma| in the flight-path loop")
    flight_path_omega_c: float = _f(2.5, "rad/s", "omega_c,gamma of D_gamma (26), the paper's 1.2: better damped C_gamma "
                                    "poles, which admits the higher gain below (measured, docs/FIDELITY.md)")
    flight_path_pole_speed: float = _f(3.0, "-", "D_gamma's (26) pole pair s^2 + 20 s + 200 at this multiple of its 14.1 rad/s, "
                                       "damping and low-frequency D kept (design.D_gamma): the paper's pair puts a lightly "
                                       "damped C_gamma mode at ~15 rad/s that caps k_gamma (x1.4: flight-path loop PM 15 deg); "
                                       "at 42 rad/s the loop keeps 34-42 deg at x3 (measured, docs/FIDELITY.md)")
    gain_factor: float = _f(3.0, "-", "k_gamma at the design trim over the paper's k_gamma = 12 (36): lift-disturbance "
                            "rejection at ~1 rad/s for the 1-s uncertainty time scale; with the paper's D_gamma pole pair "
                            "x3 leaves PM 6 deg and x1.5 at omega_c,gamma = 1.2 diverges (docs/FIDELITY.md)")
    pitch_omega_c: float = _f(24.0, "rad/s", "omega_c,theta of D_theta (20), the paper's 6: with pitch_gain_factor the pitch "
                              "loop's C_theta keeps its shape at 4x the bandwidth; at 1x the Table 1 corners with +15 % "
                              "pitch instability lose closed-loop stability from ~130 kPa (docs/FIDELITY.md)")
    pitch_gain_factor: float = _f(4.0, "-", "k_theta over the study's (the paper's 3: 12), scaled with pitch_omega_c so "
                                  "that k_theta / omega_c,theta stays the paper's 0.5")
    pitch_reference_speed: float = _f(2.0, "-", "the pitch reference model (13) at this multiple of the study's natural "
                                      "frequency, its damping kept (e1 w^2, e2 w: 2.28 rad/s for the paper's 1.14), and the "
                                      "pitch sigma_hat bounds times w^2 (sigma_hat holds -e1 theta at rest): with the paper's "
                                      "pitch dynamics a 1-s lift-slope process reaches 5.5 % (docs/FIDELITY.md)")
    max_gain_scale: float = _f(20.0, "-", "upper clip of the gain scale (reached only below q_bar ~ 7 kPa)")
    flight_path_input_schedule: bool = _f(True, "-", "the flight-path loop's laws see theta_c / (k_gamma scale), so that its "
                                          "input gain stays omega_gamma(V0, q_bar0) inside its omega_hat set (docs/FIDELITY.md)")
    velocity_schedule: bool = _f(True, "-", "the velocity loop commands the design-trim-equivalent throttle: beta_c = "
                                 "C_T^-1(G_0 u / (g(q_bar) q_bar)), so that its input gain stays 27.7 (docs/FIDELITY.md)")

    def __post_init__(self) -> None:
        for name in ("schedule_speed", "h_step", "max_gain_scale", "gain_factor", "flight_path_omega_c",
                     "flight_path_pole_speed", "pitch_omega_c", "pitch_gain_factor", "pitch_reference_speed"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputRangeError(f"ScheduleSettings.{name} must be a finite number > 0, got {v!r}")
        if not 0 <= self.h_min < self.h_max:
            raise InputRangeError(f"ScheduleSettings needs 0 <= h_min < h_max, got [{self.h_min:g}, {self.h_max:g}] m")


@dataclass(frozen=True, eq=False)
class FlightPathSchedule:
    """The grid of trims behind the schedule and its Functions (built once per vehicle and settings).

    Attributes
    ----------
    h, qbar, alpha, Z_alpha, g : ndarray
        Grid altitude (m), dynamic pressure (Pa), trim alpha (rad), Z_alpha = d gamma_dot / d alpha (1/s)
        and g = Z_alpha V / q_bar (m/(Pa s^2)), ordered by increasing q_bar.
    omega : casadi.Function
        ``(V, qbar) -> omega_gamma``: real input gain of the flight-path loop, Z_alpha / b_gamma.
    gain_scale : casadi.Function
        ``(V, qbar) -> k_gamma(V, q_bar) / k_gamma``, 1 at the design trim, clipped to [1 / max, max].
    omega_design : float
        omega_gamma at the paper's trim (V = 4590.28 m/s, h = 33528 m).
    """

    settings: ScheduleSettings
    V: float
    h: np.ndarray
    qbar: np.ndarray
    alpha: np.ndarray
    Z_alpha: np.ndarray
    g: np.ndarray
    omega: ca.Function
    gain_scale: ca.Function
    omega_design: float

    @property
    def qbar_range(self) -> tuple:
        return float(self.qbar[0]), float(self.qbar[-1])


def flight_path_schedule(settings: ScheduleSettings = ScheduleSettings(), params: VehicleParams = VehicleParams(),
                         aero: AeroCoefficients = AeroCoefficients(), b_gamma: float = 0.03) -> FlightPathSchedule:
    """The q_bar schedule of the flight-path loop from a grid of nominal level trims (cached).

    Parameters
    ----------
    settings : ScheduleSettings
        Grid speed and altitudes.
    params, aero :
        Nominal vehicle.
    b_gamma : float
        Input matrix b_gamma of eq. (21) (0.03).
    """
    return _flight_path_schedule(settings, params, aero, float(b_gamma))


@dataclass(frozen=True, eq=False)
class GridTrims:
    """The nominal level trims both schedules are built from, ordered by increasing q_bar.

    Attributes
    ----------
    h, qbar, alpha, beta : ndarray
        Altitude (m), dynamic pressure (Pa), trim alpha (rad) and throttle.
    Z_alpha, V_beta : ndarray
        d gamma_dot / d alpha (1/s) and d V_dot / d beta (m/s^2) of the exact Jacobian.
    """

    h: np.ndarray
    qbar: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    Z_alpha: np.ndarray
    V_beta: np.ndarray


@lru_cache(maxsize=8)
def grid_trims(settings: ScheduleSettings, params: VehicleParams, aero: AeroCoefficients) -> GridTrims:
    """Nominal level trims at ``settings.schedule_speed`` from ``h_min`` up to the throttle limit (cached)."""
    model = vehicle_model(params, aero)  # the nominal vehicle: every multiplier 1
    jac = jacobian_function(model)
    V = float(settings.schedule_speed)
    rows = []
    for h in np.arange(settings.h_min, settings.h_max + 0.5 * settings.h_step, settings.h_step):
        try:
            p = trim(V, float(h), 0.0, 0.0, params=params, aero=aero)
        except TrimInfeasibleError:
            break  # the throttle limit: nothing above is trimmable either
        A = np.array(jac(p.x, p.u, np.ones(model.n_parameters))[0])
        rows.append((float(h), p.dynamic_pressure, p.alpha, p.beta, A[3, 2], A[0, 5]))
    if len(rows) < 4:
        raise InputRangeError(f"only {len(rows)} trimmable grid points at V = {V:g} m/s from h = {settings.h_min:g} m; "
                              "the schedule needs >= 4")
    return GridTrims(*(np.array(c)[::-1] for c in zip(*rows)))


@lru_cache(maxsize=8)
def _flight_path_schedule(settings: ScheduleSettings, params: VehicleParams, aero: AeroCoefficients,
                          b_gamma: float) -> FlightPathSchedule:
    grid = grid_trims(settings, params, aero)
    V = float(settings.schedule_speed)
    h, qbar, alpha, Za = grid.h, grid.qbar, grid.alpha, grid.Z_alpha
    g = Za * V / qbar
    log_q = np.log(qbar)
    spline = ca.interpolant("flight_path_g", "bspline", [log_q], g)
    Vs, qs = ca.SX.sym("V"), ca.SX.sym("qbar")
    # Beyond the grid the spline would fall to 0: hold g at its end values instead (g changes < 3 % anyway).
    lq = ca.fmin(ca.fmax(ca.log(ca.fmax(qs, 1.0)), float(log_q[0])), float(log_q[-1]))
    omega_expr = spline(lq) * qs / Vs / b_gamma
    omega = ca.Function("flight_path_omega", [Vs, qs], [omega_expr], ["V", "qbar"], ["omega"])
    q0 = float(dynamic_pressure(DESIGN_V, DESIGN_H, params))
    omega_design = float(omega(DESIGN_V, q0))
    clip = float(settings.max_gain_scale)
    scale = ca.fmin(ca.fmax(omega_design / ca.fmax(omega_expr, 1e-9), 1.0 / clip), clip)
    gain_scale = ca.Function("flight_path_gain_scale", [Vs, qs], [scale], ["V", "qbar"], ["gain_scale"])
    return FlightPathSchedule(settings, V, h, qbar, alpha, Za, g, omega, gain_scale, omega_design)


def velocity_schedule(settings: ScheduleSettings = ScheduleSettings(), params: VehicleParams = VehicleParams(),
                      aero: AeroCoefficients = AeroCoefficients(), b_V: float = B_V) -> VelocitySchedule:
    """The velocity loop's throttle map (:mod:`hsv_casadi.control.velocity_schedule`) from the grid trims (cached).

    Parameters
    ----------
    settings : ScheduleSettings
        Grid speed and altitudes (shared with the flight-path schedule).
    params, aero :
        Nominal vehicle.
    b_V : float
        b_V of eq. (27) (design.B_V, 0.3).
    """
    return _velocity_schedule(settings, params, aero, float(b_V))


@lru_cache(maxsize=8)
def _velocity_schedule(settings: ScheduleSettings, params: VehicleParams, aero: AeroCoefficients,
                       b_V: float) -> VelocitySchedule:
    grid = grid_trims(settings, params, aero)
    design = trim(DESIGN_V, DESIGN_H, 0.0, 0.0, params=params, aero=aero)
    return build_velocity_schedule(grid.qbar, grid.V_beta, grid.beta, design.dynamic_pressure, design.beta, b_V, aero)


def build_scheduled_controller(settings: ControllerSettings = ControllerSettings(),
                               params: VehicleParams = VehicleParams(), aero: AeroCoefficients = AeroCoefficients(),
                               schedule: ScheduleSettings = ScheduleSettings()) -> Controller:
    """The ``l1-scheduled`` controller: same step signature and state layout as the paper's.

    Parameters
    ----------
    settings : ControllerSettings
        Period, norm, eq. (32) options, allocator and the three loop designs (the paper's).
    params, aero :
        Nominal vehicle (allocation model and schedule trims).
    schedule : ScheduleSettings
        Grid and the parts switched on.
    """
    return _build_scheduled(settings, params, aero, schedule)


def build_for_run(settings: ControllerSettings, params: VehicleParams, aero: AeroCoefficients, point=None,
                  kind_settings: Optional[ScheduleSettings] = None) -> Controller:
    """The registry's builder of ``l1-scheduled`` (:mod:`hsv_casadi.core.registry`); it needs no trim."""
    return build_scheduled_controller(settings, params, aero, kind_settings or ScheduleSettings())


@lru_cache(maxsize=16)
def _build_scheduled(settings: ControllerSettings, params: VehicleParams, aero: AeroCoefficients,
                     schedule: ScheduleSettings) -> Controller:
    return memoized_controller("l1-scheduled", (settings, params, aero, schedule),
                               lambda: _construct_scheduled(settings, params, aero, schedule))


def _construct_scheduled(settings: ControllerSettings, params: VehicleParams, aero: AeroCoefficients,
                         schedule: ScheduleSettings) -> Controller:
    dt = settings.dt
    settings = scheduled_loop_settings(settings, schedule)
    sched = flight_path_schedule(schedule, params, aero, settings.flight_path.b[0])
    loops = {"velocity": loop_step(settings.velocity, dt, settings.norm),
             "flight_path": loop_step(settings.flight_path, dt, settings.norm, gain_input=True),
             "pitch": loop_step(settings.pitch, dt, settings.norm)}
    fe, layout = front_end(dt, [(name, ls.step.size1_in(0)) for name, ls in loops.items()], settings.allocator)
    s, x = fe.parts, fe.x
    V, h = x[0], x[1]
    qbar = dynamic_pressure(V, h, params)  # the allocation's measured q_bar (nominal density model)
    g_scale = sched.gain_scale(V, qbar) if schedule.gain_schedule else 1.0
    k_scale = g_scale * schedule.gain_factor
    A_m_gamma = settings.flight_path.A_m[0][0]
    r_gamma = fe.gamma_r + (fe.gamma_r_dot / abs(A_m_gamma) if schedule.gamma_feedforward else 0.0)
    vsched = velocity_schedule(schedule, params, aero, settings.velocity.b[0])
    u_V = loops["velocity"].command(s["velocity"])
    beta_c_raw = vsched.throttle(qbar, u_V) if schedule.velocity_schedule else u_V
    theta_c = loops["flight_path"].command(s["flight_path"], k_scale)
    delta_M_c = loops["pitch"].command(s["pitch"])
    act = actuate(fe, beta_c_raw, delta_M_c, settings, params, aero)
    # With the schedule the velocity loop's laws see the applied throttle in its own units (the map's inverse).
    velocity_input = (lambda beta: vsched.loop_input(qbar, beta)) if schedule.velocity_schedule else None
    step, flat = adapt_and_assemble(fe, layout, loops, act, beta_c_raw, theta_c, delta_M_c, r_gamma, settings, params,
                                    "l1_scheduled_controller_step", velocity_input,
                                    (lambda theta: theta / g_scale) if normalized_flight_path_input(schedule) else None)
    ctrl = Controller(settings, params, aero, step, flat, loops, kind="l1-scheduled")
    object.__setattr__(ctrl, "init", _scheduled_init(ctrl, sched, vsched, schedule))
    object.__setattr__(ctrl, "schedule", sched)
    object.__setattr__(ctrl, "velocity_schedule", vsched)
    return ctrl


def _scheduled_init(ctrl: Controller, sched: FlightPathSchedule, vsched: VelocitySchedule,
                    schedule: ScheduleSettings) -> ca.Function:
    """The paper controller's init with the flight-path D(s) state rescaled for the scheduled gain at x0, and
    (with the velocity schedule) the velocity loop's omega_hat, sigma_hat and D(s) state in its own units."""
    base = _l1_init_function(ctrl)
    x0, u0 = ca.SX.sym("x0", 7), ca.SX.sym("u0", 3)
    kappa0, V0, gamma0 = ca.SX.sym("kappa0"), ca.SX.sym("V0"), ca.SX.sym("gamma0")
    c0 = base(x0, u0, kappa0, V0, gamma0)
    qbar = dynamic_pressure(x0[0], x0[1], ctrl.params)
    k_scale = (sched.gain_scale(x0[0], qbar) if schedule.gain_schedule else 1.0) * schedule.gain_factor
    parts = {k: c0[ctrl.layout[k]] for k in ("flight_path.z", "velocity.omega", "velocity.sigma", "velocity.z")}
    parts["flight_path.z"] = parts["flight_path.z"] / k_scale  # first theta_c = the trim theta
    if normalized_flight_path_input(schedule):
        # the laws see theta_c / scale: the input gain in those units is omega_gamma scale; sigma_hat is unchanged
        # (omega scale * theta0 / scale), as is the D(s) state (in the loop's output units already)
        parts["flight_path.omega"] = c0[ctrl.layout["flight_path.omega"]] * sched.gain_scale(x0[0], qbar)
    if schedule.velocity_schedule:
        # The base holds (eta - omega_beta beta0) and z for the output beta0; in the loop's units the trim
        # input is u0 = loop_input(beta0) and the input gain omega_beta d beta / d u (27.7 on the grid).
        beta0 = u0[0]
        u_trim = vsched.loop_input(qbar, beta0)
        omega_beta = c0[ctrl.layout["velocity.omega"]]
        eta = parts["velocity.sigma"] + omega_beta * beta0
        omega = omega_beta / ca.jacobian(u_trim, u0)[0]  # d beta / d u: the map's slope on beta0's branch
        A_D, _, C_D = ctrl.loops["velocity"].D_realization
        v = _integrator_direction(A_D)
        k = ctrl.settings.velocity.feedback_gain
        parts.update({"velocity.omega": omega, "velocity.sigma": eta - omega * u_trim,
                      "velocity.z": ca.DM(v) * (u_trim / float(-k * (C_D @ v).item()))})
    out = c0
    for name, value in parts.items():
        sl = ctrl.layout[name]
        out = ca.vertcat(out[:sl.start], value, out[sl.stop:])
    return ca.Function("l1_scheduled_controller_init", [x0, u0, kappa0, V0, gamma0], [out],
                       ["x0", "u0", "kappa0", "V0", "gamma0"], ["c0"])


def scheduled_loop_settings(settings: ControllerSettings, schedule: ScheduleSettings) -> ControllerSettings:
    """The study's loop designs with l1-scheduled's own: D_gamma at ``flight_path_omega_c``; D_theta at
    ``pitch_omega_c``, k_theta times ``pitch_gain_factor``, the pitch reference model (13) ``pitch_reference_speed``
    times faster at the same damping and its sigma_hat bounds times its square (the controller's ``settings``)."""
    D_num, D_den = D_gamma(schedule.flight_path_omega_c, schedule.flight_path_pole_speed)
    P_num, P_den = D_theta(schedule.pitch_omega_c)
    pitch, w = settings.pitch, schedule.pitch_reference_speed
    (a00, a01), (e1, e2) = pitch.A_m
    bounds = dataclasses.replace(pitch.bounds, sigma=tuple(w * w * v for v in pitch.bounds.sigma))
    return dataclasses.replace(
        settings,
        flight_path=dataclasses.replace(settings.flight_path, D_num=tuple(D_num), D_den=tuple(D_den)),
        pitch=dataclasses.replace(pitch, feedback_gain=pitch.feedback_gain * schedule.pitch_gain_factor,
                                  D_num=tuple(float(v) for v in P_num), D_den=tuple(float(v) for v in P_den),
                                  A_m=((a00, a01), (e1 * w * w, e2 * w)), bounds=bounds))


def normalized_flight_path_input(schedule: ScheduleSettings) -> bool:
    """Whether the flight-path loop's laws see theta_c over the gain scale (only with the gain schedule on)."""
    return schedule.flight_path_input_schedule and schedule.gain_schedule


def ablation(gain_schedule: bool, gamma_feedforward: bool, velocity_schedule: bool = True,
             flight_path_input_schedule: bool = True) -> ScheduleSettings:
    """Schedule settings with only the named parts on (for the measured effect of each part)."""
    return dataclasses.replace(ScheduleSettings(), gain_schedule=gain_schedule, gamma_feedforward=gamma_feedforward,
                               velocity_schedule=velocity_schedule, flight_path_input_schedule=flight_path_input_schedule)
