"""``hsv l1-check --controller l1-scheduled``: condition (18) and the projection bounds over the trimmable envelope.

At every nominal level trim of a V-h grid (the envelope the schedule serves), and for the Table 1
extremes of the lift slope (which sets the flight-path loop's real input gain):

* pitch loop, (18): ||G_theta||_L1 L_chi,theta < 1 with L_chi the chi_hat projection bound (the pitch
  loop is not scheduled, so this is the paper's number at every point);
* flight-path loop, the same condition for its own loop: G_gamma = H_gamma (1 - C_gamma) with
  H_gamma = b / (s - A_m,gamma) and C_gamma = k omega F_theta D / (1 + k omega F_theta D), where k is the
  scheduled gain at the point, omega the real input gain Z_alpha / b (times eps_CL) and F_theta (22)
  the pitch loop's desired dynamics; C_gamma must also be stable;
* projection bounds: the real input gains of the flight-path and velocity loops lie inside the
  omega_hat bounds, and the controller's initial estimates at the trim (omega_hat, sigma_hat of
  every loop) inside theirs.

Margins: 1 - product for (18); for a bound, the distance of the value to the nearer end over the
bound's width (negative: outside).  The check fails (exit 1) if any margin is <= 0.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pathlib import Path

from hsv_casadi.core.effectiveness import dynamic_pressure
from hsv_casadi.core.errors import InputRangeError, TrimInfeasibleError
from hsv_casadi.core.figures import pyplot, save_figure
from hsv_casadi.core.l1_norm import l1_norm
from hsv_casadi.core.linearize import jacobian_function
from hsv_casadi.core.lti import tf_to_minimal_ss
from hsv_casadi.core.model import vehicle_model
from hsv_casadi.core.params import NOMINAL_SPEED, AeroCoefficients, VehicleParams
from hsv_casadi.core.uncertain import UNCERTAIN_PARAMETERS
from trim import trim

from .controller import ControllerSettings
from .design import K_GAMMA, OMEGA_C_THETA, C_filter
from .envelope_grid import (ENVELOPE_ALTITUDE_STEP, ENVELOPE_H_MAX, ENVELOPE_H_MIN, ENVELOPE_SPEED_STEP,  # noqa: F401
                            ENVELOPE_V_MAX, ENVELOPE_V_MIN, grid_axes)
from .l1_check import l1_condition
from .scheduled import ScheduleSettings, build_scheduled_controller

# The default envelope grid (control/envelope_grid.py); hsv l1-check widens it on request.
CHECK_SPEEDS, CHECK_ALTITUDES = (tuple(a) for a in grid_axes())  # m/s, m; the throttle limit ends each column


@dataclass(frozen=True)
class CheckRow:
    """One check at one trim: ``margin`` > 0 passes."""

    name: str
    V: float
    h: float
    qbar: float
    value: float
    limit: str
    margin: float


def _bound_margin(value: float, lo: float, hi: float) -> float:
    return min(value - lo, hi - value) / (hi - lo)


def _gamma_condition(k: float, omega: float, design, pitch) -> float:
    """||G_gamma||_L1 for loop gain k omega (raises InputRangeError if C_gamma is unstable)."""
    A_p = np.array(pitch.A_m)
    F_num, F_den = [-A_p[1, 0]], [1.0, -A_p[1, 1], -A_p[1, 0]]  # eq. (22)
    Cn, Cd = C_filter(k * omega, np.array(design.D_num), np.array(design.D_den), F_num=F_num, F_den=F_den)
    num = design.b[0] * np.polysub(Cd, Cn)
    den = np.polymul([1.0, -design.A_m[0][0]], Cd)
    return l1_norm(*tf_to_minimal_ss(num, den))


def scheduled_check(settings: ControllerSettings = ControllerSettings(), params: VehicleParams = VehicleParams(),
                    aero: AeroCoefficients = AeroCoefficients(), schedule: ScheduleSettings = ScheduleSettings(),
                    speeds=CHECK_SPEEDS, altitudes=CHECK_ALTITUDES) -> list:
    """All :class:`CheckRow` over the trimmable part of ``speeds`` x ``altitudes``.

    Parameters
    ----------
    settings, params, aero, schedule :
        The l1-scheduled controller checked.
    speeds, altitudes : sequence of float
        Grid, m/s and m; each speed's column stops at its first untrimmable altitude.
    """
    ctrl = build_scheduled_controller(settings, params, aero, schedule)
    sched = ctrl.schedule
    model = vehicle_model(params, aero)  # the nominal vehicle: every multiplier 1
    jac = jacobian_function(model)
    fp, vel, pitch = ctrl.settings.flight_path, ctrl.settings.velocity, ctrl.settings.pitch  # D_gamma as scheduled
    A_p = np.array(pitch.A_m)
    pitch_g = l1_condition(e1=A_p[1, 0], e2=A_p[1, 1], k=pitch.feedback_gain, omega_c=OMEGA_C_THETA).g_norm
    L_theta, L_gamma = max(map(abs, pitch.bounds.chi)), max(map(abs, fp.bounds.chi))
    eps_lift = UNCERTAIN_PARAMETERS["eps_CL_alpha"].bounds
    rows = []
    for V in speeds:
        for h in altitudes:
            try:
                p = trim(float(V), float(h), 0.0, 0.0, params=params, aero=aero)
            except TrimInfeasibleError:
                break
            qbar = float(dynamic_pressure(V, h, params))
            A = np.array(jac(p.x, p.u, np.ones(model.n_parameters))[0])
            k_scale = float(sched.gain_scale(V, qbar)) if schedule.gain_schedule else 1.0
            k = fp.feedback_gain * k_scale * schedule.gain_factor
            at = dict(V=float(V), h=float(h), qbar=qbar)
            rows.append(CheckRow("pitch (18): ||G_theta|| L_chi", **at, value=pitch_g * L_theta, limit="< 1",
                                 margin=1.0 - pitch_g * L_theta))
            for eps in eps_lift:
                omega = eps * A[3, 2] / fp.b[0]
                try:
                    prod = _gamma_condition(k, omega, fp, pitch) * L_gamma
                except InputRangeError:
                    prod = math.inf  # C_gamma unstable
                rows.append(CheckRow(f"flight path (18) at eps_CL = {eps:g}: ||G_gamma|| L_chi", **at, value=prod,
                                     limit="< 1", margin=1.0 - prod))
                rows.append(CheckRow(f"flight path omega at eps_CL = {eps:g} in omega_hat bounds", **at, value=omega,
                                     limit=f"[{fp.bounds.omega[0]:g}, {fp.bounds.omega[1]:g}]",
                                     margin=_bound_margin(omega, *fp.bounds.omega)))
            omega_V = A[0, 5] / vel.b[0]
            rows.append(CheckRow("velocity omega in omega_hat bounds", **at, value=omega_V,
                                 limit=f"[{vel.bounds.omega[0]:g}, {vel.bounds.omega[1]:g}]",
                                 margin=_bound_margin(omega_V, *vel.bounds.omega)))
            c0 = np.asarray(ctrl.init(p.x, p.u, 0.0, V, 0.0)).ravel()
            for name, design in (("pitch", pitch), ("flight_path", fp), ("velocity", vel)):
                for label in ("omega", "sigma"):
                    value = float(c0[ctrl.layout[f"{name}.{label}"]][0])
                    lo, hi = getattr(design.bounds, label)
                    rows.append(CheckRow(f"{name} initial {label}_hat in bounds", **at, value=value,
                                         limit=f"[{lo:g}, {hi:g}]", margin=_bound_margin(value, lo, hi)))
    if not rows:
        raise InputRangeError("no trimmable point on the check grid")
    return rows


def summarize(rows: list) -> dict:
    """Per check name, the smallest margin and where it occurs; ``passed`` if every margin is > 0."""
    out = {}
    for r in rows:
        cur = out.get(r.name)
        if cur is None or r.margin < cur["margin"]:
            out[r.name] = {"margin": r.margin, "value": r.value, "limit": r.limit, "V_mps": r.V, "h_m": r.h,
                           "qbar_Pa": r.qbar}
    return {"checks": out, "points": len({(r.V, r.h) for r in rows}), "passed": all(r.margin > 0 for r in rows),
            "smallest": min(out.items(), key=lambda kv: kv[1]["margin"])[0]}


def plot_schedule(path, settings: ControllerSettings = ControllerSettings(), params: VehicleParams = VehicleParams(),
                  aero: AeroCoefficients = AeroCoefficients(), schedule: ScheduleSettings = ScheduleSettings()):
    """Figure of the scheduled quantities over q_bar (the trims of the grid as dots); returns the path.

    Parameters
    ----------
    path : path
        PNG file to write.
    settings, params, aero, schedule :
        The l1-scheduled controller plotted.
    """
    plt = pyplot()
    ctrl = build_scheduled_controller(settings, params, aero, schedule)
    sc = ctrl.schedule
    q = np.geomspace(5e3, 6e5, 400)
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.6))
    for V in (NOMINAL_SPEED, 4840.0, 5090.0):
        ax[1].loglog(q / 1e3, [float(sc.omega(V, x)) for x in q], label=f"V = {V:.0f} m/s")
        ax[2].loglog(q / 1e3, [K_GAMMA * schedule.gain_factor * float(sc.gain_scale(V, x)) for x in q],
                     label=f"V = {V:.0f} m/s")
    ax[0].semilogx(q / 1e3, [float(sc.omega(sc.V, x)) * sc.V * fp_b(ctrl) / x * 1e3 for x in q], "C0-")
    ax[0].semilogx(sc.qbar / 1e3, sc.g * 1e3, "ko", ms=3, label=f"trims at {sc.V:.0f} m/s")
    ax[1].loglog(sc.qbar / 1e3, sc.Z_alpha / fp_b(ctrl), "ko", ms=3, label="trims: Z_alpha / b_gamma")
    ax[0].set(xlabel="q_bar [kPa]", ylabel="g = Z_alpha V / q_bar [1e-3 m/(Pa s^2)]", title="B-spline in log q_bar")
    ax[1].set(xlabel="q_bar [kPa]", ylabel="omega_gamma = Z_alpha / b_gamma", title="real input gain of the gamma loop")
    ax[2].set(xlabel="q_bar [kPa]", ylabel="k_gamma", title="scheduled k_gamma (paper: 12)")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, Path(path))


def fp_b(ctrl) -> float:
    """b_gamma of the controller's flight-path loop.

    Parameters
    ----------
    ctrl : Controller
        An l1-scheduled controller.
    """
    return float(ctrl.settings.flight_path.b[0])


def envelope_check(V_min: float = ENVELOPE_V_MIN, V_max: float = ENVELOPE_V_MAX, h_min: float = ENVELOPE_H_MIN,
                   h_max: float = ENVELOPE_H_MAX,
                   plot=None, settings: ControllerSettings = ControllerSettings(), params: VehicleParams = VehicleParams(),
                   aero: AeroCoefficients = AeroCoefficients(), kind_settings=None) -> dict:
    """``hsv l1-check`` for ``l1-scheduled``: (18) and the projection bounds at every trim of a V-h grid.

    Parameters
    ----------
    V_min, V_max, h_min, h_max : float
        Grid corners, m/s and m (steps :data:`ENVELOPE_SPEED_STEP`, :data:`ENVELOPE_ALTITUDE_STEP`; the
        throttle limit ends each speed's column).
    plot : path, optional
        Also draw the scheduled quantities over q_bar to this PNG.
    settings, params, aero, kind_settings :
        The controller checked (``kind_settings``: its :class:`ScheduleSettings`, default the shipped one).

    Returns
    -------
    dict
        ``document`` (the :func:`summarize` summary), ``lines`` (the text report) and ``passed``.
    """
    speeds, altitudes = grid_axes(V_min, V_max, h_min, h_max)
    schedule = kind_settings or ScheduleSettings()
    summary = summarize(scheduled_check(settings, params, aero, schedule, speeds=speeds, altitudes=altitudes))
    if plot:
        summary["figure"] = str(plot_schedule(plot, settings, params, aero, schedule))
    lines = [f"l1-scheduled: condition (18) and projection bounds at {summary['points']} trims "
             f"(V {V_min:g}-{V_max:g} m/s, h {h_min:g}-{h_max:g} m, both eps_CL extremes)"]
    for name, c in sorted(summary["checks"].items(), key=lambda kv: kv[1]["margin"]):
        lines.append(f"  {'ok  ' if c['margin'] > 0 else 'FAIL'} {name:<58} smallest margin {c['margin']:+.3f} "
                     f"(value {c['value']:.4g}, {c['limit']}) at V = {c['V_mps']:.0f} m/s, h = {c['h_m']:.0f} m, "
                     f"q_bar = {c['qbar_Pa'] / 1e3:.1f} kPa")
    lines.append(f"  smallest margin: {summary['smallest']} -> {'holds' if summary['passed'] else 'FAILS'}")
    if "figure" in summary:
        lines.append(f"wrote {summary['figure']}")
    return {"document": summary, "lines": lines, "passed": summary["passed"]}
