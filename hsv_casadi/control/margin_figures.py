"""Bode and Nichols figures of the loops of :mod:`hsv_casadi.control.loop_analysis`, margins marked."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from hsv_casadi.core.figures import pyplot, save_figure

from .envelope_grid import ENVELOPE_ALTITUDE_STEP, ENVELOPE_SPEED_STEP
from .loop_margins import frequency_response

#: The files :func:`plot_margins` writes.
MARGIN_FIGURES = ("bode.png", "nichols.png")


def _response(loop):
    w = np.logspace(-3, math.log10(math.pi / loop.dt), 1500)[:-1]
    L = frequency_response(loop.A, loop.B, loop.C, 0.0, w, loop.dt)
    with np.errstate(divide="ignore"):
        return w, 20 * np.log10(np.abs(L)), np.degrees(np.unwrap(np.angle(L)))


def plot_margins(loops, out, title: str = "") -> dict:
    """``bode.png`` and ``nichols.png`` in ``out`` for the loops with margins; ``{name: path}``.

    Bode: |L| (dB) and arg L (deg) against omega, the gain crossover and the phase margin (a bar
    from -180 deg), the phase crossover and the gain margin (a bar from 0 dB).  Nichols: |L| (dB)
    against arg L with the critical points (-180 deg + k 360 deg, 0 dB).  The sampled loops'
    responses end at the Nyquist frequency pi/dt.
    """
    plt = pyplot()
    out = Path(out)
    shown = [lp for lp in loops if lp.margins is not None]
    fig, (mag_ax, ph_ax) = plt.subplots(2, 1, sharex=True, figsize=(8, 6.5))
    nfig, n_ax = plt.subplots(figsize=(7, 5.5))
    for k, lp in enumerate(shown):
        color = f"C{k}"
        m = lp.margins
        w, mag, ph = _response(lp)
        label = f"{lp.loop.name} ({lp.loop.break_at})"
        mag_ax.semilogx(w, mag, color=color, label=label)
        ph_ax.semilogx(w, ph, color=color)
        n_ax.plot(ph, mag, color=color, label=label)
        if math.isfinite(m.gain_crossover):
            near = float(np.interp(math.log(m.gain_crossover), np.log(w), ph))
            exact = math.degrees(float(np.angle(frequency_response(lp.A, lp.B, lp.C, 0.0, m.gain_crossover,
                                                                   lp.dt)[0])))
            p = exact + 360.0 * round((near - exact) / 360.0)  # the exact phase on the drawn branch
            crit = p - math.degrees(m.phase_margin)  # the -180 deg line of this margin
            ph_ax.plot([m.gain_crossover] * 2, [crit, p], color=color, lw=2.5, alpha=0.6)
            ph_ax.annotate(f"PM {math.degrees(m.phase_margin):.1f}°", (m.gain_crossover, p), color=color, fontsize=8,
                           xytext=(4, 4), textcoords="offset points")
            n_ax.plot([crit, p], [0, 0], color=color, lw=2.5, alpha=0.6)
            n_ax.plot([crit], [0], "k+", ms=10)
        if math.isfinite(m.phase_crossover):
            g = -m.gain_margin_db
            mag_ax.plot([m.phase_crossover] * 2, [0, g], color=color, lw=2.5, alpha=0.6)
            mag_ax.annotate(f"GM {m.gain_margin_db:+.1f} dB", (m.phase_crossover, g), color=color, fontsize=8,
                            xytext=(4, -10), textcoords="offset points")
    mag_ax.axhline(0, color="k", lw=0.6)
    for a in (ph_ax,):
        lo, hi = a.get_ylim()
        for v in np.arange(-180 - 360 * math.ceil((hi + 180) / 360 + 1), hi + 360, 360):
            if lo <= v <= hi:
                a.axhline(v, color="k", lw=0.6, ls="--")
    mag_ax.set_ylabel(r"$|L|$ [dB]")
    ph_ax.set_ylabel(r"$\arg L$ [deg]")
    ph_ax.set_xlabel(r"$\omega$ [rad/s]")
    mag_ax.set_title(f"(a) Bode, {title}" if title else "(a) Bode")
    ph_ax.set_title("(b) phase, margins marked")
    mag_ax.legend(fontsize=8, loc="best")
    for a in (mag_ax, ph_ax):
        a.grid(True, which="both", alpha=0.3)
    n_ax.set_xlabel(r"$\arg L$ [deg]")
    n_ax.set_ylabel(r"$|L|$ [dB]")
    n_ax.set_title(f"Nichols, {title}" if title else "Nichols")
    n_ax.set_ylim(-60, 60)
    n_ax.grid(True, alpha=0.3)
    n_ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    nfig.tight_layout()
    return {"bode": save_figure(fig, out / "bode.png"), "nichols": save_figure(nfig, out / "nichols.png")}


#: The margins :func:`plot_margin_grid` draws, one row each: (quantity, label, colour map).
GRID_PANELS = (("gain_margin_db", "GM [dB]", "viridis"), ("phase_margin_deg", "PM [deg]", "viridis"),
               ("disk_margin", r"disk margin $\alpha$", "viridis"), ("delay_margin", "time-delay margin [s]", "viridis"))


def plot_margin_grid(grid, path, title: str = "") -> Path:
    """Heat maps of each margin (rows) of each loop (columns) over (V, h); returns the path.

    A cell is one trim of the grid.  Masked: no trim (grey, hatched ``//``), the loop unstable closed
    (red, ``xx``), not representable there (light grey, ``..``), and no crossover, an infinite margin
    (white, ``++``).  Each panel has its own colour scale (the loops' margins differ by orders of
    magnitude: one scale per row would flatten all but the largest).
    """
    from matplotlib.patches import Patch  # noqa: PLC0415

    plt = pyplot()
    rows, cols = len(GRID_PANELS), len(grid.loops)
    fig, axes = plt.subplots(rows, cols, figsize=(2.9 * cols + 1.2, 2.5 * rows + 1.0), sharex=True, sharey=True,
                             squeeze=False, constrained_layout=True)
    V, h = grid.V, grid.h / 1e3
    dV = (V[1] - V[0]) if V.size > 1 else ENVELOPE_SPEED_STEP
    dh = (h[1] - h[0]) if h.size > 1 else ENVELOPE_ALTITUDE_STEP / 1e3
    edges_V = np.r_[V - dV / 2, V[-1] + dV / 2]
    edges_h = np.r_[h - dh / 2, h[-1] + dh / 2]
    trimmed = grid.trim_status == "trimmed"
    masks = (("no trim", ~trimmed, "0.55", "//"),
             ("unstable closed", None, "tab:red", "xx"),
             ("not representable", None, "0.85", ".."),
             ("no crossover (inf)", None, "white", "++"))
    letter = iter("abcdefghijklmnopqrstuvwxyz")
    for r, (q, label, cmap) in enumerate(GRID_PANELS):
        data = [np.asarray(grid.values[n][q], float) for n in grid.loops]
        for c, name in enumerate(grid.loops):
            ax = axes[r, c]
            st = grid.status[name]
            finite = data[c][np.isfinite(data[c])]
            lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
            hi = hi if hi > lo else lo + max(abs(lo) * 1e-3, 1e-9)
            z = np.ma.masked_invalid(data[c])
            mesh = ax.pcolormesh(edges_V, edges_h, z, cmap=cmap, vmin=lo, vmax=hi, shading="flat")
            cells = {"no trim": ~trimmed, "unstable closed": trimmed & (st == "unstable"),
                     "not representable": trimmed & (st != "ok") & (st != "unstable"),
                     "no crossover (inf)": trimmed & (st == "ok") & np.isinf(data[c])}
            for mask_name, _, color, hatch in masks:
                sel = cells[mask_name]
                for i, j in zip(*np.nonzero(sel)):
                    ax.add_patch(plt.Rectangle((edges_V[j], edges_h[i]), dV, dh, facecolor=color, edgecolor="0.3",
                                               hatch=hatch, lw=0.0))
            ax.set_title(f"({next(letter)}) {name}: {label}", loc="left", fontsize=8)
            if r == rows - 1:
                ax.set_xlabel(r"$V$ [m/s]")
            if c == 0:
                ax.set_ylabel(r"$h$ [km]")
            ax.tick_params(labelsize=7)
            if finite.size:
                fig.colorbar(mesh, ax=ax, pad=0.02).ax.tick_params(labelsize=6)
    handles = [Patch(facecolor=color, edgecolor="0.3", hatch=hatch, label=name) for name, _, color, hatch in masks]
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    return save_figure(fig, Path(path))
