"""Step-response metrics of every reference step of a run (python-control's ``step_info`` conventions).

For each commanded step - the V step(s) and each gamma step of the scenario's reference - the
recorded response over the window from that step to the next step of the same channel (or the end
of the run) is taken relative to its last value before the step and divided by the step size, so
it starts at about 0 and is commanded to 1.  On that normalized response, as
``control.step_info`` computes them on time-series data (its final value: the window's last
sample):

* rise time: from the first sample at or past 10 % of the final value to the first at or past 90 %;
* settling time: from the step to the first sample after the last one outside a 2 % band of the
  final value (NaN if the last sample is outside it - cannot happen with this final value);
* overshoot: how far the peak passes the final value, % of the final value (0 if it does not).

The steady-state error is the window's last value minus the commanded value (SI: m/s for V, rad
for gamma).  docs/FIDELITY.md records why these choices.
"""
from __future__ import annotations

import math

import numpy as np

from hsv_casadi.control.references import step_sum

#: step_info's default limits: the rise-time fractions of the final value and the settling band.
RISE_TIME_LIMITS = (0.1, 0.9)
SETTLING_BAND = 0.02
#: The channels: (name in the metrics, history key, unit of its SI values).
CHANNELS = (("V", "V", "m/s"), ("gamma", "gamma", "rad"))


def step_info_of(t: np.ndarray, y: np.ndarray) -> dict:
    """``rise_time_s``, ``settling_time_s``, ``overshoot_pct``, ``final_value`` of a sampled step response.

    ``y`` starts from 0 (a response relative to its pre-step value) and ``t`` from the step; the
    final value is ``y[-1]`` (python-control's ``step_info`` on time-series data, module doc).
    """
    t, y = np.asarray(t, float), np.asarray(y, float)
    nan = {"rise_time_s": math.nan, "settling_time_s": math.nan, "overshoot_pct": math.nan, "final_value": math.nan}
    if y.size == 0 or not np.isfinite(y[-1]) or y[-1] == 0:
        return nan
    final = float(y[-1])
    sign = math.copysign(1.0, final)
    lower = np.flatnonzero(sign * (y - RISE_TIME_LIMITS[0] * final) >= 0)
    upper = np.flatnonzero(sign * (y - RISE_TIME_LIMITS[1] * final) >= 0)
    outside = np.flatnonzero(np.abs(y / final - 1.0) >= SETTLING_BAND)
    settled = 0 if outside.size == 0 else int(outside[-1]) + 1
    peak_excess = float(np.max(sign * y)) - abs(final)
    return {"rise_time_s": float(t[upper[0]] - t[lower[0]]),
            "settling_time_s": float(t[settled]) if settled < t.size else math.nan,
            "overshoot_pct": abs(100.0 * peak_excess / final) if peak_excess > 0 else 0.0,
            "final_value": final}


def reference_step_metrics(history: dict, reference, duration: float) -> list:
    """One dict per commanded step of ``reference`` (``V`` steps first, then ``gamma``, each in time order).

    Parameters
    ----------
    history : dict
        The run's recorded histories (``t`` and the channels' keys, SI; NaN after a divergence).
    reference : ReferenceScenario
        The steps: ``V0``, ``V_step_times``/``V_step_sizes``, ``gamma0``, ``gamma_step_times``/``gamma_step_sizes``.
    duration : float
        End of the run, s (the last window's end).

    Returns
    -------
    list of dict
        ``channel``, ``unit``, ``t_step_s``, ``window_end_s``, ``step_size``, ``commanded``, the four
        :func:`step_info_of` numbers on the normalized response (``final_value`` as a fraction of the
        step) and ``steady_state_error`` (SI); NaN where the window has no finite samples or the run
        diverged inside it (a non-finite sample).
    """
    t_all = np.asarray(history["t"], float)
    rows = []
    for channel, key, unit in CHANNELS:
        times = tuple(getattr(reference, f"{channel}_step_times"))
        sizes = tuple(getattr(reference, f"{channel}_step_sizes"))
        initial = float(getattr(reference, f"{channel}0"))
        y_all = np.asarray(history[key], float)
        for t0, size in sorted(zip(times, sizes)):
            if not 0.0 <= t0 < duration or size == 0:
                continue
            end = min((x for x in times if t0 < x < duration), default=duration)
            before = np.flatnonzero((t_all < t0) & np.isfinite(y_all))
            within = t_all <= end if end >= duration else t_all < end  # the next step's sample is its own
            span = (t_all >= t0) & within
            window = span & np.isfinite(y_all)
            commanded = float(step_sum(t0, initial, times, sizes))  # the command the step sets
            row = {"channel": channel, "unit": unit, "t_step_s": float(t0), "window_end_s": float(end),
                   "step_size": float(size), "commanded": commanded}
            # a run that diverged inside the window has no step response to measure (not one cut at the NaN)
            if before.size == 0 or not window.any() or not np.isfinite(y_all[span]).all():
                info = step_info_of(np.zeros(0), np.zeros(0))
                row.update(info, steady_state_error=math.nan)
            else:
                y0 = float(y_all[before[-1]])
                t_w, y_w = t_all[window], y_all[window]
                row.update(step_info_of(t_w - t0, (y_w - y0) / size), steady_state_error=float(y_w[-1]) - commanded)
            rows.append(row)
    return rows


def summary_lines(metrics: list) -> list:
    """Text lines of the step metrics of each run (gamma in degrees), for the run summary."""
    lines = []
    for m in metrics:
        steps = m.get("reference_steps") or []
        if not steps:
            continue
        lines.append(f"  step responses, {m['label']} (rise 10-90 %, settling 2 %, overshoot, final error):")
        for s in steps:
            deg = s["unit"] == "rad"
            scale, unit = (math.degrees(1.0), "deg") if deg else (1.0, s["unit"])
            lines.append(f"    {s['channel']:<5} step {s['step_size'] * scale:+.4g} {unit} at {s['t_step_s']:g} s: "
                         f"rise {s['rise_time_s']:.4g} s, settling {s['settling_time_s']:.4g} s, overshoot "
                         f"{s['overshoot_pct']:.3g} %, error {s['steady_state_error'] * scale:+.3g} {unit} "
                         f"at {s['window_end_s']:g} s")
    return lines


__all__ = ["CHANNELS", "RISE_TIME_LIMITS", "SETTLING_BAND", "reference_step_metrics", "step_info_of",
           "summary_lines"]
