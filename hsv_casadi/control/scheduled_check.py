"""``hsv l1-check --controller l1-scheduled``: (18), the projection bounds and the closed loop over the envelope.

At every nominal level trim of a V-h grid (the envelope the schedule serves), and for the Table 1
extremes of the lift slope (which sets the flight-path loop's real input gain):

* pitch loop, (18): ||G_theta||_L1 L_chi,theta < 1 with L_chi the chi_hat projection bound (the pitch
  loop is not scheduled, so this is the paper's number at every point);
* flight-path loop, the same condition for its own loop: G_gamma = H_gamma (1 - C_gamma) with
  H_gamma = b / (s - A_m,gamma) and C_gamma = k omega F_theta D / (1 + k omega F_theta D), where k is the
  scheduled gain at the point, omega the real input gain Z_alpha / b (times eps_CL) and F_theta (22)
  the pitch loop's desired dynamics; C_gamma must also be stable;
* closed loop: the sampled closed loop of every loop (the controller's step linearized at its rest on the
  trim, the plant's zero-order-hold Jacobian, :func:`hsv_casadi.control.loop_analysis.closed_loop`) has
  no pole outside the unit disc: its least damping ratio is > 0.  (18) for the flight path uses the
  pitch loop's desired dynamics F_theta; this row sees the real pitch loop of the vehicle at the trim;
* projection bounds: the real input gains of the flight-path and velocity loops, in the units their
  adaptation laws see (theta_c over the gain scale; the velocity loop's design-trim-equivalent
  throttle), lie inside the omega_hat bounds, and the controller's initial estimates at the trim
  (omega_hat, sigma_hat of every loop) inside theirs.

With ``corners`` every check is repeated on the uncertain vehicle trimmed at each Table 1 corner (its own
exact Jacobian); the points may also come from a trim map (``hsv l1-check --grid``).

Margins: 1 - product for (18); for a bound, the distance of the value to the nearer end over the
bound's width (negative: outside).  The check fails (exit 1) if any margin is <= 0.
"""
from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from hsv_casadi.core.effectiveness import dynamic_pressure
from hsv_casadi.core.errors import InputRangeError, TrimInfeasibleError
from hsv_casadi.core.l1_norm import l1_norm
from hsv_casadi.core.linearize import jacobian_function
from hsv_casadi.core.lti import tf_to_minimal_ss
from hsv_casadi.core.model import vehicle_model
from hsv_casadi.core.params import AeroCoefficients, VehicleParams
from hsv_casadi.core.uncertain import PAPER_PARAMETERS, UNCERTAIN_PARAMETERS, parameter_bounds
from trim import trim
from trim.trim_map import read_trim_map_points

from .controller import ControllerSettings
from .design import C_filter
from .envelope_grid import (ENVELOPE_ALTITUDE_STEP, ENVELOPE_H_MAX, ENVELOPE_H_MIN, ENVELOPE_SPEED_STEP,  # noqa: F401
                            ENVELOPE_V_MAX, ENVELOPE_V_MIN, MAX_ENVELOPE_POINTS, grid_axes)
from .l1_check import loop_condition
from .loop_analysis import NO_REST_STATE, closed_loop
from .scheduled import ScheduleSettings, build_scheduled_controller, normalized_flight_path_input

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
    corner: Optional[int] = None  # index of the Table 1 corner (itertools.product order), None: nominal
    detail: str = ""  # where a closed-loop row's least-damped pole lies


#: The name of a row that records a Table 1 corner without a level trim at a point (not a check).
UNTRIMMED_CORNER = "corner without a level trim (skipped)"
#: The name of a row that records a corner trim at which the controller has no rest state (kappa > 0: the trim
#: splits the moment with the corner's elevator power, the controller with the nominal one): its closed loop is
#: not checked there.
UNREPRESENTED_CLOSED_LOOP = "closed loop without a rest state at a corner trim (skipped)"
SKIPPED = (UNTRIMMED_CORNER, UNREPRESENTED_CLOSED_LOOP)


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
                    speeds=CHECK_SPEEDS, altitudes=CHECK_ALTITUDES, points=None, corners: bool = False,
                    kappa: float = 0.0) -> list:
    """All :class:`CheckRow` over the trimmable part of ``speeds`` x ``altitudes`` (or of ``points``).

    Parameters
    ----------
    settings, params, aero, schedule :
        The l1-scheduled controller checked.
    speeds, altitudes : sequence of float
        Grid, m/s and m; each speed's column stops at its first untrimmable altitude.
    points : sequence of (V, h), optional
        Check exactly these points instead of the grid (e.g. a trim map's trimmable points); an untrimmable
        one is skipped.
    corners : bool
        Also check every corner of the Table 1 box at every point: the uncertain vehicle trimmed at the
        corner, its exact Jacobian giving the real input gains (a corner without a level trim at a point is
        outside that vehicle's envelope and skipped; see :func:`summarize`).
    kappa : float
        Nozzle share of the trims (a trim map's kappa).
    """
    ctrl = build_scheduled_controller(settings, params, aero, schedule)
    ev = _Evaluator(ctrl, settings, schedule, params, aero, kappa)
    box = list(itertools.product(*parameter_bounds(PAPER_PARAMETERS))) if corners else []
    grid = [(float(V), [float(h) for h in altitudes]) for V in speeds] if points is None else \
        [(float(V), [float(h)]) for V, h in points]
    rows = []
    for V, column in grid:
        for h in column:
            try:
                p = trim(V, h, 0.0, kappa, params=params, aero=aero)
            except TrimInfeasibleError:
                if points is None:
                    break  # the throttle limit ends the column
                continue
            rows += ev.nominal_rows(V, h, p)
            for k, corner in enumerate(box):
                try:
                    pc = trim(V, h, 0.0, resting_share(kappa, corner), params=params, aero=aero,
                              uncertainty=corner, initial_guess=p.unknowns)
                except TrimInfeasibleError:
                    rows.append(CheckRow(UNTRIMMED_CORNER, V, h, ev.qbar(V, h), math.nan, "-", math.inf, k))
                    continue
                rows += ev.corner_rows(V, h, pc, np.asarray(corner, float), k)
    if not any(r.name not in SKIPPED for r in rows):
        raise InputRangeError("no trimmable point on the check grid")
    return rows


def resting_share(kappa: float, corner) -> float:
    """The nozzle share of the control moment where the controller rests on a Table 1 corner's vehicle.

    The controller splits Delta M_c by ``kappa`` with the nominal elevator power; the corner's elevator gives
    eps_CM_delta_e times its part, so the true split is kappa / (kappa + eps (1 - kappa)): the corner is trimmed
    there (at kappa = 0 it is 0), and its closed loop is linearized with the command ``kappa``.
    """
    eps = float(corner[PAPER_PARAMETERS.index("eps_CM_delta_e")])
    return kappa / (kappa + eps * (1.0 - kappa)) if kappa > 0 else 0.0


class _Evaluator:
    """The per-trim checks of one controller (its loops, schedules and bounds)."""

    def __init__(self, ctrl, settings: ControllerSettings, schedule: ScheduleSettings, params: VehicleParams,
                 aero: AeroCoefficients, kappa: float):
        self.ctrl, self.schedule, self.params, self.kappa = ctrl, schedule, params, float(kappa)
        self.model = vehicle_model(params, aero)  # multipliers are an input: the nominal and the corners
        self.jac = jacobian_function(self.model)
        self.fp, self.vel, self.pitch = ctrl.settings.flight_path, ctrl.settings.velocity, ctrl.settings.pitch
        self.pitch_g = loop_condition(self.pitch).g_norm  # the pitch loop as built (l1-scheduled's own D_theta, k)
        self.aero, self.settings = aero, settings  # the study's settings: ctrl.settings has the schedule's filters in
        self.L_theta, self.L_gamma = max(map(abs, self.pitch.bounds.chi)), max(map(abs, self.fp.bounds.chi))

    def qbar(self, V: float, h: float) -> float:
        return float(dynamic_pressure(V, h, self.params))

    def velocity_omega(self, V_beta: float, qbar: float, beta: float) -> float:
        """The velocity loop's real input gain in its own units at a trim with dV_dot/dbeta ``V_beta``."""
        omega = V_beta / self.vel.b[0]
        if self.schedule.velocity_schedule:
            omega /= float(self.ctrl.velocity_schedule.input_slope(qbar, beta))
        return omega

    def _k_gamma(self, V: float, qbar: float) -> float:
        k_scale = float(self.ctrl.schedule.gain_scale(V, qbar)) if self.schedule.gain_schedule else 1.0
        return self.fp.feedback_gain * k_scale * self.schedule.gain_factor

    def _gamma_rows(self, label: str, at: dict, k: float, omega: float, corner) -> list:
        """(18) with the real gain ``omega`` (loop gain k omega) and omega in the units the laws see."""
        fp = self.fp
        try:
            prod = _gamma_condition(k, omega, fp, self.pitch) * self.L_gamma
        except InputRangeError:
            prod = math.inf  # C_gamma unstable
        if normalized_flight_path_input(self.schedule):
            omega *= float(self.ctrl.schedule.gain_scale(at["V"], at["qbar"]))
        return [CheckRow(f"flight path (18) {label}: ||G_gamma|| L_chi", **at, value=prod, limit="< 1",
                         margin=1.0 - prod, corner=corner),
                CheckRow(f"flight path omega {label} in omega_hat bounds", **at, value=omega,
                         limit=f"[{fp.bounds.omega[0]:g}, {fp.bounds.omega[1]:g}]",
                         margin=_bound_margin(omega, *fp.bounds.omega), corner=corner)]

    def _estimate_rows(self, label: str, at: dict, p, corner) -> list:
        ctrl, rows = self.ctrl, []
        c0 = np.asarray(ctrl.init(p.x, p.u, self.kappa, at["V"], 0.0)).ravel()
        for name, design in (("pitch", self.pitch), ("flight_path", self.fp), ("velocity", self.vel)):
            for est in ("omega", "sigma"):
                value = float(c0[ctrl.layout[f"{name}.{est}"]][0])
                lo, hi = getattr(design.bounds, est)
                rows.append(CheckRow(f"{name} initial {est}_hat{label} in bounds", **at, value=value,
                                     limit=f"[{lo:g}, {hi:g}]", margin=_bound_margin(value, lo, hi), corner=corner))
        return rows

    def _velocity_row(self, label: str, at: dict, A: np.ndarray, beta: float, corner) -> CheckRow:
        omega_V = self.velocity_omega(A[0, 5], at["qbar"], beta)
        lo, hi = self.vel.bounds.omega
        return CheckRow(f"velocity omega{label} in omega_hat bounds", **at, value=omega_V, limit=f"[{lo:g}, {hi:g}]",
                        margin=_bound_margin(omega_V, lo, hi), corner=corner)

    def nominal_rows(self, V: float, h: float, p) -> list:
        """The nominal trim's rows, the flight-path loop at both eps_CL extremes of its Jacobian."""
        qbar = self.qbar(V, h)
        A = np.array(self.jac(p.x, p.u, np.ones(self.model.n_parameters))[0])
        at = dict(V=V, h=h, qbar=qbar)
        k = self._k_gamma(V, qbar)
        rows = [CheckRow("pitch (18): ||G_theta|| L_chi", **at, value=self.pitch_g * self.L_theta, limit="< 1",
                         margin=1.0 - self.pitch_g * self.L_theta)]
        for eps in UNCERTAIN_PARAMETERS["eps_CL_alpha"].bounds:
            rows += self._gamma_rows(f"at eps_CL = {eps:g}", at, k, eps * A[3, 2] / self.fp.b[0], None)
        rows.append(self._velocity_row("", at, A, p.beta, None))
        return rows + self._estimate_rows("", at, p, None) + [self._closed_loop_row("", at, p, None)]

    def corner_rows(self, V: float, h: float, p, corner: np.ndarray, index: int) -> list:
        """Rows of the uncertain vehicle trimmed at one Table 1 corner (its own Jacobian)."""
        qbar = self.qbar(V, h)
        A = np.array(self.jac(p.x, p.u, corner)[0])
        at = dict(V=V, h=h, qbar=qbar)
        rows = self._gamma_rows("at the Table 1 corners", at, self._k_gamma(V, qbar), A[3, 2] / self.fp.b[0], index)
        rows.append(self._velocity_row(" at the Table 1 corners", at, A, p.beta, index))
        return (rows + self._estimate_rows(" at the Table 1 corners", at, p, index)
                + [self._closed_loop_row(" at the Table 1 corners", at, p, index)])

    def _closed_loop_row(self, label: str, at: dict, p, corner) -> CheckRow:
        """The sampled closed loop of every loop on the trim ``p`` (the real pitch loop, not F_theta): the least
        damping ratio of its poles, > 0 (stable).  A corner trim without a rest state of the controller is
        recorded as skipped (:data:`UNREPRESENTED_CLOSED_LOOP`; not expected at the resting share); any other
        loop not represented (a projection or an actuator at its limit at rest) fails."""
        p = dataclasses.replace(p, kappa=self.kappa)  # the command; a corner is trimmed at its resting share
        cl = closed_loop("l1-scheduled", p, settings=self.settings, params=self.params, aero=self.aero,
                         kind_settings=self.schedule, parameters=PAPER_PARAMETERS)
        name = f"closed loop{label}: least damping ratio"
        if corner is not None and cl.status.startswith(NO_REST_STATE):
            return CheckRow(UNREPRESENTED_CLOSED_LOOP, **at, value=math.nan, limit="-", margin=math.inf, corner=corner,
                            detail=cl.status)
        if cl.status != "ok":
            return CheckRow(name, **at, value=math.nan, limit="> 0", margin=-math.inf, corner=corner, detail=cl.status)
        zeta, pole = cl.least_damped()
        return CheckRow(name, **at, value=zeta, limit="> 0", margin=zeta, corner=corner,
                        detail=f"pole s = {pole.real:.3g}{pole.imag:+.3g}j 1/s")


def summarize(rows: list) -> dict:
    """Per check name, the smallest margin and where it occurs; ``passed`` if every margin is > 0.

    Untrimmable corners (no level trim of that uncertain vehicle at a point) are counted, not checked.
    """
    out = {}
    checked = [r for r in rows if r.name not in SKIPPED]
    for r in checked:
        cur = out.get(r.name)
        if cur is None or r.margin < cur["margin"]:
            out[r.name] = {"margin": r.margin, "value": r.value, "limit": r.limit, "V_mps": r.V, "h_m": r.h,
                           "qbar_Pa": r.qbar, "corner": r.corner, "detail": r.detail}
    smallest = min(out.items(), key=lambda kv: kv[1]["margin"])
    return {"checks": out, "points": len({(r.V, r.h) for r in checked}), "passed": all(r.margin > 0 for r in checked),
            "smallest": smallest[0], "smallest_margin": smallest[1]["margin"],
            "smallest_at": {k: smallest[1][k] for k in ("V_mps", "h_m", "qbar_Pa", "corner")},
            "corner_trims": sum(1 for r in checked if r.corner is not None and r.name.startswith("velocity omega")),
            "untrimmable_corners": sum(1 for r in rows if r.name == UNTRIMMED_CORNER),
            "closed_loop_without_rest": sum(1 for r in rows if r.name == UNREPRESENTED_CLOSED_LOOP)}


#: Default corners of :func:`envelope_check`'s V-h grid, m/s and m (control/envelope_grid.py).
DEFAULT_BOX = {"V_min": ENVELOPE_V_MIN, "V_max": ENVELOPE_V_MAX, "h_min": ENVELOPE_H_MIN, "h_max": ENVELOPE_H_MAX}


def envelope_check(V_min: Optional[float] = None, V_max: Optional[float] = None, h_min: Optional[float] = None,
                   h_max: Optional[float] = None, grid=None, corners: Optional[bool] = None, plot=None,
                   settings: ControllerSettings = ControllerSettings(), params: VehicleParams = VehicleParams(),
                   aero: AeroCoefficients = AeroCoefficients(), kind_settings=None) -> dict:
    """``hsv l1-check`` for ``l1-scheduled``: (18), projection bounds and the closed loop at every trim of a V-h grid.

    Parameters
    ----------
    V_min, V_max, h_min, h_max : float, optional
        Grid corners, m/s and m (default :data:`DEFAULT_BOX`, steps :data:`ENVELOPE_SPEED_STEP`,
        :data:`ENVELOPE_ALTITUDE_STEP`; the throttle limit ends each speed's column).
    grid : path, optional
        A trim map (``trim_map.json`` of ``hsv trim-map``, or its folder): check its trimmable points instead
        of the V-h grid, with every Table 1 corner.
    corners : bool, optional
        Also check every Table 1 corner at every point (always with ``grid``).
    plot : path, optional
        Also draw the schedules over q_bar to this PNG.
    settings, params, aero, kind_settings :
        The controller checked (``kind_settings``: its :class:`ScheduleSettings`, default the shipped one).

    Returns
    -------
    dict
        ``document`` (the :func:`summarize` summary), ``lines`` (the text report) and ``passed``.
    """
    box = {k: v for k, v in dict(V_min=V_min, V_max=V_max, h_min=h_min, h_max=h_max).items() if v is not None}
    schedule = kind_settings or ScheduleSettings()
    if grid is not None:
        if box:
            raise InputRangeError(f"--grid and {', '.join('--' + k.replace('_', '-') for k in box)}: the trim map "
                                  "is the grid; give one of them")
        tmap = read_trim_map_points(grid)
        if tmap["gamma"] != 0.0:
            raise InputRangeError(f"--grid {grid}: the map is trimmed at gamma = {tmap['gamma']:g} rad; the check's "
                                  "trims are level (make it with hsv trim-map --gamma-deg 0)")
        rows = scheduled_check(settings, params, aero, schedule, points=tmap["points"], corners=True,
                               kappa=tmap["kappa"])
        where = f"{len(tmap['points'])} trimmable points of the trim map {grid}"
    else:
        box = {**DEFAULT_BOX, **box}
        speeds, altitudes = grid_axes(box["V_min"], box["V_max"], box["h_min"], box["h_max"],
                                      max_points=MAX_ENVELOPE_POINTS)
        rows = scheduled_check(settings, params, aero, schedule, speeds=speeds, altitudes=altitudes,
                               corners=bool(corners))
        where = f"V {box['V_min']:g}-{box['V_max']:g} m/s, h {box['h_min']:g}-{box['h_max']:g} m"
    summary = summarize(rows)
    if plot:
        from .schedule_figure import plot_schedule  # noqa: PLC0415 - matplotlib only when a figure is asked for
        summary["figure"] = str(plot_schedule(plot, settings, params, aero, schedule))
    with_corners = grid is not None or bool(corners)
    lines = [f"l1-scheduled: condition (18), projection bounds and closed loop at {summary['points']} trims ({where}, both "
             f"eps_CL extremes" + (f", {summary['corner_trims']} Table 1 corner trims" if with_corners else "") + ")"]
    for name, c in sorted(summary["checks"].items(), key=lambda kv: kv[1]["margin"]):
        lines.append(f"  {'ok  ' if c['margin'] > 0 else 'FAIL'} {name:<66} smallest margin {c['margin']:+.3f} "
                     f"(value {c['value']:.4g}, {c['limit']}) at {_where(c)}")
    if summary["untrimmable_corners"]:
        lines.append(f"  skipped: {summary['untrimmable_corners']} corner trims without a level trim of that "
                     "uncertain vehicle (outside its envelope)")
    if summary["closed_loop_without_rest"]:
        lines.append(f"  not checked: the closed loop at {summary['closed_loop_without_rest']} corner trims, where the "
                     "controller has no rest state (at kappa > 0 the trim splits the moment with the corner's elevator "
                     "power, the controller with the nominal one)")
    lines.append(f"  smallest margin {summary['smallest_margin']:+.3f}: {summary['smallest']} at "
                 f"{_where(summary['checks'][summary['smallest']])} -> {'holds' if summary['passed'] else 'FAILS'}")
    if "figure" in summary:
        lines.append(f"wrote {summary['figure']}")
    return {"document": summary, "lines": lines, "passed": summary["passed"]}


def _where(c: dict) -> str:
    corner = "" if c["corner"] is None else f", corner {c['corner']}"
    detail = f"; {c['detail']}" if c.get("detail") else ""
    return f"V = {c['V_mps']:.0f} m/s, h = {c['h_m']:.0f} m, q_bar = {c['qbar_Pa'] / 1e3:.1f} kPa{corner}{detail}"
