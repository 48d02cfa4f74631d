"""Figures in the manner of the paper's Figures 3-7 (degrees and km on the axes, SI elsewhere)."""
from __future__ import annotations

import math
from pathlib import Path


from hsv_casadi.core.figures import pyplot as _plt
from hsv_casadi.core.figures import save_figure
from hsv_casadi.core.units import to_deg




DEG_PER_RAD = float(to_deg(1.0))  # plotting scale factor


def _panels(plt, result, spec, title):
    n = len(spec)
    cols = 2 if n > 3 else 1
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(7 * cols, 2.6 * rows), sharex=True, squeeze=False,
                             constrained_layout=True)
    for ax, (key, scale, ylabel, tag) in zip(axes.flat, spec):
        for sched, run in zip(result.schedules, result.runs):
            ax.plot(run.history["t"], run.history[key] * scale, lw=1.2, label=sched.label)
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
    axes[0].plot(h["t"], h["V_r"], lw=1.4, label="reference V_r (38)")
    axes[0].set_ylabel("V [m/s]")
    axes[1].plot(h["t"], h["gamma_c"] * DEG_PER_RAD, "k--", lw=0.8, label="command")
    axes[1].plot(h["t"], h["gamma_r"] * DEG_PER_RAD, lw=1.4, label="reference γ_r (39)")
    axes[1].set_ylabel("γ [deg]")
    axes[1].set_xlabel("time [s]")
    for ax, t in zip(axes, ("(a) V_r", "(b) γ_r")):
        ax.set_title(t, loc="left", fontsize=10)
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle(f"{name}: reference trajectories (cf. Figure 3)")
    figs["references"] = fig

    figs["tracking_errors"] = _panels(plt, result, [
        ("V_error", 1.0, "V − V_r [m/s]", "(a) velocity tracking error"),
        ("gamma_error", DEG_PER_RAD, "γ − γ_r [deg]", "(b) flight-path tracking error")],
        f"{name}: tracking errors, {tag} (cf. Figures 4 and 6)")
    figs["controls"] = _panels(plt, result, [
        ("beta_c", 1.0, "β_c [-]", "(a) throttle command"), ("delta_e", DEG_PER_RAD, "δ_e [deg]", "(b) elevator"),
        ("phi", DEG_PER_RAD, "φ [deg]", "(c) nozzle"), ("kappa_f", 1.0, "κ filtered [-]", "(d) allocation share (36)")],
        f"{name}: control inputs, {tag} (cf. Figures 5 and 7a-b)")
    figs["states"] = _panels(plt, result, [
        ("q", DEG_PER_RAD, "q [deg/s]", "(c) pitch rate"), ("alpha", DEG_PER_RAD, "α [deg]", "(d) angle of attack"),
        ("dynamic_pressure", 1e-3, "q̄ [kPa]", "(e) dynamic pressure"), ("h", 1e-3, "h [km]", "(f) altitude")],
        f"{name}: vehicle states, {tag} (cf. Figure 7c-f)")

    settings = result.options.uncertainty  # the run's parameter set and bounds (Table 1 for the paper's five)
    fig, axes = plt.subplots(len(settings.parameters), 1, figsize=(7, 8), sharex=True, constrained_layout=True,
                             squeeze=False)
    axes = axes[:, 0]
    for j, (ax, name_u, (lo, hi)) in enumerate(zip(axes, settings.parameters, settings.bounds)):
        ax.plot(result.uncertainty_t, result.uncertainty[:, j], lw=1.0, label="realization")
        ax.axhline(lo, color="r", ls=":", lw=0.8, label="3σ bound")
        ax.axhline(hi, color="r", ls=":", lw=0.8)
        ax.set_ylabel(name_u.replace("eps_", "ε ") + " [-]", fontsize=8)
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
