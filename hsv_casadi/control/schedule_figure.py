"""Figure of ``l1-scheduled``'s schedules over q_bar, with the grid trims they are built from (``hsv l1-check --plot``)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from hsv_casadi.core.effectiveness import thrust_coefficient_slope
from hsv_casadi.core.figures import pyplot, save_figure
from hsv_casadi.core.params import NOMINAL_SPEED, AeroCoefficients, VehicleParams

from .controller import ControllerSettings
from .design import K_GAMMA
from .scheduled import ScheduleSettings, build_scheduled_controller, grid_trims


def plot_schedule(path, settings: ControllerSettings = ControllerSettings(), params: VehicleParams = VehicleParams(),
                  aero: AeroCoefficients = AeroCoefficients(), schedule: ScheduleSettings = ScheduleSettings()):
    """Figure of the scheduled quantities over q_bar (the trims of the grid as dots); returns the path.

    Top row: the flight-path schedule (g, omega_gamma, k_gamma); bottom row: the velocity loop's (g_V,
    its real input gain per unit beta on both thrust branches, and in the loop's own units).

    Parameters
    ----------
    path : path
        PNG file to write.
    settings, params, aero, schedule :
        The l1-scheduled controller plotted.
    """
    plt = pyplot()
    ctrl = build_scheduled_controller(settings, params, aero, schedule)
    sc, vs, grid = ctrl.schedule, ctrl.velocity_schedule, grid_trims(schedule, params, aero)
    b_gamma, b_V = float(ctrl.settings.flight_path.b[0]), float(ctrl.settings.velocity.b[0])
    q = np.geomspace(5e3, 6e5, 400)
    fig, ax = plt.subplots(2, 3, figsize=(13, 7.2))
    for V in (NOMINAL_SPEED, 4840.0, 5090.0):
        ax[0, 1].loglog(q / 1e3, [float(sc.omega(V, x)) for x in q], label=f"V = {V:.0f} m/s")
        ax[0, 2].loglog(q / 1e3, [K_GAMMA * schedule.gain_factor * float(sc.gain_scale(V, x)) for x in q],
                        label=f"V = {V:.0f} m/s")
    ax[0, 0].semilogx(q / 1e3, [float(sc.omega(sc.V, x)) * sc.V * b_gamma / x * 1e3 for x in q], "C0-")
    ax[0, 0].semilogx(sc.qbar / 1e3, sc.g * 1e3, "ko", ms=3, label=f"trims at {sc.V:.0f} m/s")
    ax[0, 1].loglog(sc.qbar / 1e3, sc.Z_alpha / b_gamma, "ko", ms=3, label="trims: Z_alpha / b_gamma")
    ax[0, 0].set(xlabel="q_bar [kPa]", ylabel="g = Z_alpha V / q_bar [1e-3 m/(Pa s^2)]", title="B-spline in log q_bar")
    ax[0, 1].set(xlabel="q_bar [kPa]", ylabel="omega_gamma = Z_alpha / b_gamma", title="real input gain of the gamma loop")
    ax[0, 2].set(xlabel="q_bar [kPa]", ylabel="k_gamma", title="scheduled k_gamma (paper: 12)")
    lean, rich = (float(thrust_coefficient_slope(b, aero)) for b in (0.5, 1.5))
    g_V = [float(vs.omega_real(x, 0.5)) * b_V / (x * lean) for x in q]
    ax[1, 0].semilogx(q / 1e3, np.array(g_V) * 1e3, "C0-")
    ax[1, 0].semilogx(vs.qbar / 1e3, vs.g * 1e3, "ko", ms=3, label=f"trims at {sc.V:.0f} m/s")
    for beta, label in ((0.5, "beta < 1"), (1.5, "beta > 1")):
        ax[1, 1].loglog(q / 1e3, [float(vs.omega_real(x, beta)) for x in q], label=f"schedule, {label}")
        ax[1, 2].semilogx(q / 1e3, [float(vs.omega_real(x, beta)) / float(vs.input_slope(x, beta)) for x in q],
                          label=f"scheduled loop, {label}")
    ax[1, 1].loglog(grid.qbar / 1e3, grid.V_beta / b_V, "ko", ms=3, label="trims: (dV_dot/dbeta) / b_V")
    ax[1, 2].semilogx(grid.qbar / 1e3, grid.V_beta / b_V / np.array([float(vs.input_slope(x, b)) for x, b in
                                                                     zip(grid.qbar, grid.beta)]),
                      "ko", ms=3, label="trims, in the loop's units")
    lo, hi = ctrl.settings.velocity.bounds.omega
    for a in (ax[1, 1], ax[1, 2]):
        a.axhline(lo, color="r", ls="--", lw=0.8, label=f"omega_hat bounds [{lo:g}, {hi:g}]")
        a.axhline(hi, color="r", ls="--", lw=0.8)
    ax[1, 0].set(xlabel="q_bar [kPa]", ylabel="g_V = (dV_dot/dbeta) / (q_bar C_T') [1e-3 m^2/kg]",
                 title="velocity: B-spline in log q_bar")
    ax[1, 1].set(xlabel="q_bar [kPa]", ylabel="(dV_dot/dbeta) / b_V", title="velocity: real input gain per beta")
    ax[1, 2].set(xlabel="q_bar [kPa]", ylabel="omega_V in the loop's units", ylim=(0, 110),
                 title=f"velocity: scheduled input gain ({vs.omega_design:.1f})")
    for a in ax.flat:
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, Path(path))
