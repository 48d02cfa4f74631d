"""Bode and Nichols figures of the loops of :mod:`hsv_casadi.control.loop_analysis`, margins marked."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from hsv_casadi.core.figures import pyplot, save_figure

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
