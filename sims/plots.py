"""Figures in the manner of the paper's Figures 3-7 (degrees and km on the axes, SI elsewhere)."""
from __future__ import annotations

import math
from pathlib import Path


from hsv_casadi.core.figures import pyplot as _plt
from hsv_casadi.core.figures import save_figure
from hsv_casadi.core.units import to_deg




DEG_PER_RAD = float(to_deg(1.0))  # plotting scale factor


#: ``gid`` of the lines that mark a limit (not a run) on a panel.
LIMIT_GID = "limit"


def _panels(plt, result, spec, title, limits=None):
    """One panel per ``(key, scale, ylabel, tag)`` of ``spec``; ``limits[key]``: ``(lo, hi)`` drawn dashed (SI).

    A limit within one span of the runs' range is in view; one further out leaves the axis to the
    runs (their detail would flatten) and is drawn off-view; the values are in the panel's title.
    """
    n = len(spec)
    cols = 2 if n > 3 else 1
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(7 * cols, 2.6 * rows), sharex=True, squeeze=False,
                             constrained_layout=True)
    for ax, (key, scale, ylabel, tag) in zip(axes.flat, spec):
        for sched, run in zip(result.schedules, result.runs):
            ax.plot(run.history["t"], run.history[key] * scale, lw=1.2, label=sched.label)
        bounds = (limits or {}).get(key, ())
        view = ax.get_ylim()
        for k, value in enumerate(bounds):
            ax.axhline(value * scale, color="C3", ls="--", lw=0.9, gid=LIMIT_GID,
                       label="limit" if k == 0 else "_nolegend_")
        if bounds:
            span = view[1] - view[0]
            near = [v * scale for v in bounds if view[0] - span <= v * scale <= view[1] + span]
            lo, hi = min([view[0], *near]), max([view[1], *near])
            pad = 0.04 * (hi - lo) if near else 0.0  # a limit in view off the frame
            ax.set_ylim(lo - pad, hi + pad)
            tag += f"  (limits {', '.join(f'{v * scale:g}' for v in bounds)})"
        ax.set_ylabel(ylabel)
        ax.set_title(tag, loc="left", fontsize=10)
        ax.grid(alpha=0.3)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    axes.flat[0].legend(fontsize=8, loc="best")
    fig.suptitle(title)
    return fig


def _multiplier_label(name: str) -> str:
    """Mathtext of a multiplier's name: ``eps_CM_delta_e`` -> ``$\\varepsilon_{\\mathrm{CM},\\delta_e}$``."""
    if not name.startswith("eps_"):
        return name
    first, _, second = name[4:].partition("_")
    second = {"alpha": r"\alpha", "delta_e": r"\delta_e"}.get(second, second)
    return rf"$\varepsilon_{{\mathrm{{{first}}}{',' + second if second else ''}}}$"


def scenario_figures(result) -> dict:
    """Figures (matplotlib ``Figure`` objects) of a :class:`sims.scenarios.ScenarioResult`, by name.

    Parameters
    ----------
    result : ScenarioResult
        Output of :func:`sims.scenarios.simulate_scenario`.
    """
    plt = _plt()
    name = result.scenario.name
    tag = "nominal" if result.options.nominal else f"seed {result.options.seed}"
    figs = {}

    h = result.runs[0].history
    fig, axes = plt.subplots(2, 1, figsize=(7, 5.2), sharex=True, constrained_layout=True)
    axes[0].plot(h["t"], h["V_c"], "k--", lw=0.8, label="command")
    axes[0].plot(h["t"], h["V_r"], lw=1.4, label=r"reference $V_r$ (38)")
    axes[0].set_ylabel(r"$V$ [m/s]")
    axes[1].plot(h["t"], h["gamma_c"] * DEG_PER_RAD, "k--", lw=0.8, label="command")
    axes[1].plot(h["t"], h["gamma_r"] * DEG_PER_RAD, lw=1.4, label=r"reference $\gamma_r$ (39)")
    axes[1].set_ylabel(r"$\gamma$ [deg]")
    axes[1].set_xlabel("time [s]")
    for ax, t in zip(axes, (r"(a) $V_r$", r"(b) $\gamma_r$")):
        ax.set_title(t, loc="left", fontsize=10)
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle(f"{name}: reference trajectories (cf. Figure 3)")
    figs["references"] = fig

    figs["tracking_errors"] = _panels(plt, result, [
        ("V_error", 1.0, r"$V - V_r$ [m/s]", "(a) velocity tracking error"),
        ("gamma_error", DEG_PER_RAD, r"$\gamma - \gamma_r$ [deg]", "(b) flight-path tracking error")],
        f"{name}: tracking errors, {tag} (cf. Figures 4 and 6)")
    p = result.options.params
    figs["controls"] = _panels(plt, result, [
        ("beta_c", 1.0, r"$\beta_c$ [-]", "(a) throttle command"),
        ("delta_e", DEG_PER_RAD, r"$\delta_e$ [deg]", "(b) elevator"),
        ("phi", DEG_PER_RAD, r"$\phi$ [deg]", "(c) nozzle"),
        ("kappa_f", 1.0, r"$\kappa_f$ (filtered) [-]", "(d) allocation share (36)")],
        f"{name}: control inputs, {tag} (cf. Figures 5 and 7a-b; dashed: limits)",
        limits={"beta_c": (p.throttle_min, p.throttle_max), "delta_e": (-p.elevator_limit, p.elevator_limit),
                "phi": (-p.nozzle_limit, p.nozzle_limit)})
    figs["states"] = _panels(plt, result, [
        ("q", DEG_PER_RAD, r"$q$ [deg/s]", "(a) pitch rate"), ("alpha", DEG_PER_RAD, r"$\alpha$ [deg]", "(b) angle of attack"),
        ("dynamic_pressure", 1e-3, r"$\bar{q}$ [kPa]", "(c) dynamic pressure"), ("h", 1e-3, r"$h$ [km]", "(d) altitude")],
        f"{name}: vehicle states, {tag} (cf. Figure 7c-f)")

    settings = result.options.uncertainty  # the run's parameter set and bounds (Table 1 for the paper's five)
    fig, axes = plt.subplots(len(settings.parameters), 1, figsize=(7, 8), sharex=True, constrained_layout=True,
                             squeeze=False)
    axes = axes[:, 0]
    for j, (ax, name_u, (lo, hi)) in enumerate(zip(axes, settings.parameters, settings.bounds)):
        ax.plot(result.uncertainty_t, result.uncertainty[:, j], lw=1.0, label="realization")
        ax.axhline(lo, color="r", ls=":", lw=0.8, label="3σ bound")
        ax.axhline(hi, color="r", ls=":", lw=0.8)
        ax.set_ylabel(_multiplier_label(name_u) + " [-]", fontsize=8)
        ax.set_title(f"({chr(ord('a') + j)})", loc="left", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    axes[0].legend(fontsize=7, loc="upper right")
    fig.suptitle(f"Table 1 multipliers, {tag} (dotted: 3σ bounds)")
    figs["uncertainty"] = fig
    return figs


def plot_scenario(result, out_dir) -> dict:
    """Write the :func:`scenario_figures` as PNG files (``<name>.png``) and return their paths.

    Parameters
    ----------
    result : ScenarioResult
        Output of :func:`sims.scenarios.simulate_scenario`.
    out_dir : path
        Output folder.
    """
    out = Path(out_dir)
    paths = {}
    for name, fig in scenario_figures(result).items():
        paths[f"{name}_png"] = save_figure(fig, out / f"{name}.png")
    return paths
