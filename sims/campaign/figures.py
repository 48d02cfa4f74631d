"""Figures of a campaign: the tracking-error envelope over time and the histograms of the peak errors."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from hsv_casadi.core.figures import save_figure
from hsv_casadi.core.output_folder import make_folder

from .spec import ENVELOPE_WINDOW_S, PAPER_GAMMA_PCT
from .storage import Campaign


def _plt():
    # Lazy for start-up time only: a campaign run with --no-plots never pays for matplotlib.
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _groups(campaign: Campaign):
    corner = campaign.is_corner
    ok = campaign.is_ok
    for label, mask in (("random realizations", ~corner), ("Table 1 corners", corner)):
        yield label, mask & ok, int(mask.sum())


def campaign_figures(campaign: Campaign) -> dict:
    """Figures of a campaign: ``envelope`` (median and 5–95 % band over time) and ``error_histograms``.

    Parameters
    ----------
    campaign : Campaign
        From :func:`~sims.campaign.storage.load_campaign` (or :attr:`CampaignOutcome.campaign`).
    """
    plt = _plt()
    spec = campaign.spec
    title = f"{spec.scenario}: {spec.runs} random realizations" + (f" + {spec.n_corners} Table 1 corners" if spec.corners else "")
    figs = {}
    t = np.asarray(campaign.t, dtype=float)
    te = np.r_[t, t[-1] + ENVELOPE_WINDOW_S] if t.size else t
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True, constrained_layout=True)
    panels = ((campaign.abs_V_error_mps, r"$|V - V_r|$ [m/s]", "(a) velocity tracking error"),
              (campaign.abs_gamma_error_deg, r"$|\gamma - \gamma_r|$ [deg]", "(b) flight-path tracking error"))
    colors = ("C0", "C1")
    for ax, (env, ylabel, tag) in zip(axes, panels):
        for (label, mask, n_all), color in zip(_groups(campaign), colors):
            if not mask.any():
                continue
            e = np.asarray(env, dtype=float)[mask]
            lo, med, hi = (np.r_[v, v[-1]] for v in np.nanpercentile(e, [5, 50, 95], axis=0))
            ax.fill_between(te, lo, hi, step="post", color=color, alpha=0.25, lw=0,
                            label=f"{label}: 5–95 % ({int(mask.sum())} runs)")
            ax.plot(te, med, drawstyle="steps-post", color=color, lw=1.2, label=f"{label}: median")
        ax.set_ylabel(ylabel)
        ax.set_title(tag, loc="left", fontsize=10)
        if not np.isfinite(np.asarray(env, dtype=float)).any():  # say so rather than draw an empty panel
            ax.text(0.5, 0.5, "no finite sample in any run (every run's error is NaN)", transform=ax.transAxes,
                    ha="center", va="center", color="C3")
        if ax.get_lines():
            ax.set_yscale("log")  # the errors span orders of magnitude between steps and across runs
            top = float(np.nanmax(np.asarray(env, dtype=float)[campaign.is_ok]))
            if np.isfinite(top) and top > 0:
                ax.set_ylim(bottom=max(ax.get_ylim()[0], 1e-5 * top))  # converged corners reach 1e-10
        ax.grid(alpha=0.3)
    largest = max((abs(x) for x in spec.scenario_object().reference.gamma_step_sizes), default=0.0)
    if largest > 0:  # the paper's claim, read as gamma_error_pct_of_step reads it
        axes[1].axhline(PAPER_GAMMA_PCT / 100 * math.degrees(largest), color="C3", ls="--", lw=1.0,
                        label=f"paper: {PAPER_GAMMA_PCT:g} % of the largest step ({math.degrees(largest):g}°)")
        axes[1].legend(fontsize=7, loc="upper left")
    axes[-1].set_xlabel("time [s]")
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=7, loc="upper left", ncol=2)
    fig.suptitle(f"{title}\ntracking-error envelope (maxima over 1-s windows)", fontsize=11)
    figs["envelope"] = fig

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for ax, (name, xlabel) in zip(axes, (("max_abs_gamma_error_deg", r"max $|\gamma - \gamma_r|$ [deg]"),
                                         ("max_abs_V_error_mps", r"max $|V - V_r|$ [m/s]"))):
        values = campaign.scalar(name)
        finite = values[np.isfinite(values)]
        if finite.size:
            bins = min(30, max(5, int(math.sqrt(finite.size)) * 2))
            wide = finite.min() > 0 and finite.max() > 30 * finite.min()  # e.g. corners far out: log bins
            edges = (np.geomspace(finite.min(), finite.max(), bins + 1) if wide
                     else np.histogram_bin_edges(finite, bins=bins))
            if wide:
                ax.set_xscale("log")
            for (label, mask, n_all), color in zip(_groups(campaign), colors):
                if mask.any():
                    ax.hist(values[mask], bins=edges, color=color, alpha=0.6, label=f"{label} ({int(mask.sum())})")
            ax.legend(fontsize=8)
        else:
            ax.text(0.5, 0.5, "no run finished", transform=ax.transAxes, ha="center")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("runs [-]")
        ax.grid(alpha=0.3)
    n_div = campaign.aggregates["diverged"]["count"]
    n_invalid = campaign.aggregates["invalid"]["count"]
    hidden = ", ".join(f"{n} {what} runs" for n, what in ((n_div, "diverged"), (n_invalid, "invalid")) if n)
    fig.suptitle(f"{title}: peak tracking errors" + (f" ({hidden} not shown)" if hidden else ""), fontsize=11)
    figs["error_histograms"] = fig
    return figs


def plot_campaign(loaded: Campaign, out_dir) -> dict:
    """Write the :func:`campaign_figures` as ``<name>.png`` in ``out_dir``; return ``{name_png: path}``.

    Parameters
    ----------
    loaded : Campaign
        From :func:`~sims.campaign.storage.load_campaign`.
    out_dir : path
        Output folder (created).
    """
    out = Path(out_dir)
    make_folder(out)
    paths = {}
    for name, fig in campaign_figures(loaded).items():
        paths[f"{name}_png"] = save_figure(fig, out / f"{name}.png", dpi=110)  # atomic, never through a link
    return paths
