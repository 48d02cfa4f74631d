"""Classical stability margins of the baseline pitch loop (the continuous law; python-control builds L).

The loop is the fixed-gain baseline's inner pitch law (:mod:`hsv_casadi.control.baseline`) with
the elevator only (kappa = 0), broken at the elevator command:

    delta_e = -(I / E) [k_theta theta + k_q q + k_i int(theta) dt],   theta = alpha + gamma,

about a trim, with theta_c frozen, the throttle held at its trim value (the velocity and
flight-path loops open) and E = q_bar S c_bar c_e the elevator effectiveness at the operating
point (the allocation (34)-(35) divides by the measured q_bar).  The plant is the full 7-state
linearization.  The loop transfer is L(s) = (I / E) [(k_theta + k_i / s) G_theta(s) + k_q G_q(s)]
with negative unity feedback, so margins are read off 1 + L(s) = 0.  The gains are designed
once at the ``design`` trim and flown unchanged at ``point`` (the baseline is never scheduled),
so a point away from the design trim shows how far the fixed-gain loop has drifted.

The model is continuous: the 1 ms controller period (a 0.5 ms equivalent delay) costs
omega_c * 0.5e-3 rad of phase (0.06 deg at the 2.2 rad/s crossover), negligible here.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from hsv_casadi.core.effectiveness import dynamic_pressure, elevator_effectiveness
from hsv_casadi.core.linearize import linearize_trim, python_control
from hsv_casadi.core.model import STATE_NAMES, vehicle_model
from hsv_casadi.core.params import VehicleParams

from .baseline import BaselineSettings, baseline_gains
from .loop_margins import loop_margins

_THETA_ROW = np.array([[1.0 if s in ("alpha", "gamma") else 0.0 for s in STATE_NAMES]])  # theta = alpha + gamma
_Q_ROW = np.array([[1.0 if s == "q" else 0.0 for s in STATE_NAMES]])


@dataclass(frozen=True)
class PitchLoopMargins:
    """Margins of the baseline pitch loop at one trim.

    Attributes
    ----------
    gain_margin : float
        Factor (not dB) on L at the phase crossover; below 1 it is a gain-reduction margin (the
        open loop is unstable, so the loop needs at least this much gain); inf if no crossover.
    phase_margin : float
        rad, at the gain crossover.
    phase_crossover : float
        rad/s, where arg L = -180 deg (nan if none).
    gain_crossover : float
        rad/s, where |L| = 1 (nan if none).
    delay_margin : float
        s, phase_margin / gain_crossover: the pure delay the loop tolerates.
    closed_loop_stable : bool
        All closed-loop poles have negative real part (an integrator pole at the origin, the
        neutral height mode, is allowed if it stays at |s| < 1e-9).
    open_loop_unstable_poles : int
        Poles of L in the open right half plane (Nyquist needs that many encirclements).
    loop : control.StateSpace
        L(s), input ``delta_e``, output ``delta_e_fb`` (the fed-back elevator, rad).
    """

    gain_margin: float
    phase_margin: float
    phase_crossover: float
    gain_crossover: float
    delay_margin: float
    closed_loop_stable: bool
    open_loop_unstable_poles: int
    loop: object


def pitch_loop_transfer(point, design=None, settings: BaselineSettings = BaselineSettings(),
                        params: VehicleParams = VehicleParams()):
    """L(s) of the baseline pitch loop at ``point`` with gains designed at ``design`` (see module doc).

    Parameters
    ----------
    point : trim.TrimPoint
        Operating point of the plant (kappa = 0 trim).
    design : trim.TrimPoint, optional
        Trim the gains are designed at; ``point`` by default.
    settings : BaselineSettings
        Baseline closed-loop targets.
    params : VehicleParams
        Vehicle constants.

    Returns
    -------
    control.StateSpace
        8 states (the 7 plant states and ``int_theta``), input ``delta_e``, output ``delta_e_fb``.
    """
    control = python_control()
    design = point if design is None else design
    gains = baseline_gains(design.x, design.u, settings, params)
    lin = linearize_trim(point, vehicle_model(params))
    to_elevator = params.pitch_inertia / float(elevator_effectiveness(dynamic_pressure(point.V, point.h, params),
                                                                      params))
    b_e = lin.B[:, [lin.input_names.index("delta_e")]]
    A = np.block([[lin.A, np.zeros((7, 1))], [_THETA_ROW, np.zeros((1, 1))]])
    B = np.vstack([b_e, [[0.0]]])
    C = to_elevator * np.hstack([gains.k_theta * _THETA_ROW + gains.k_q * _Q_ROW, [[gains.k_i_theta]]])
    return control.ss(A, B, C, np.zeros((1, 1)), states=list(lin.state_names) + ["int_theta"], inputs=["delta_e"],
                      outputs=["delta_e_fb"], name=f"pitch_loop_h{point.h:.0f}")


def pitch_loop_margins(point, design=None, settings: BaselineSettings = BaselineSettings(),
                       params: VehicleParams = VehicleParams()) -> PitchLoopMargins:
    """Gain, phase and delay margins of :func:`pitch_loop_transfer` by :func:`~hsv_casadi.control.loop_margins.loop_margins`.

    The same margin arithmetic as ``hsv margins`` (:mod:`hsv_casadi.control.loop_analysis`), whose
    ``pitch`` loop is this loop linearized from the baseline's own step by AD and sampled at the
    controller period; python-control's ``margin`` on this loop is the test oracle.

    Parameters
    ----------
    point : trim.TrimPoint
        Operating point of the plant (kappa = 0 trim).
    design : trim.TrimPoint, optional
        Trim the gains are designed at; ``point`` by default.
    settings : BaselineSettings
        Baseline closed-loop targets.
    params : VehicleParams
        Vehicle constants.
    """
    loop = pitch_loop_transfer(point, design, settings, params)
    m = loop_margins(loop.A, loop.B, loop.C, loop.D)  # the one margin code path (hsv margins uses it too)
    return PitchLoopMargins(gain_margin=m.gain_margin, phase_margin=m.phase_margin, phase_crossover=m.phase_crossover,
                            gain_crossover=m.gain_crossover, delay_margin=m.delay_margin,
                            closed_loop_stable=m.closed_loop_stable,
                            open_loop_unstable_poles=m.open_loop_unstable_poles, loop=loop)


def margins_summary(m: PitchLoopMargins, label: Optional[str] = None) -> str:
    """One line: GM (factor and dB), PM (deg), crossovers, delay margin, stability.

    Parameters
    ----------
    m : PitchLoopMargins
        From :func:`pitch_loop_margins`.
    label : str, optional
        Prefix, e.g. the operating point.
    """
    gm_db = 20 * np.log10(m.gain_margin) if np.isfinite(m.gain_margin) and m.gain_margin > 0 else float("inf")
    return (f"{label + ': ' if label else ''}GM = {m.gain_margin:.4g} ({gm_db:+.2f} dB) at {m.phase_crossover:.4g} rad/s, "
            f"PM = {np.rad2deg(m.phase_margin):.2f} deg at {m.gain_crossover:.4g} rad/s, "
            f"delay margin = {m.delay_margin * 1e3:.1f} ms, closed loop {'stable' if m.closed_loop_stable else 'UNSTABLE'}")
