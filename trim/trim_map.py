"""Warm-started trim sweeps and V-h trim maps (``hsv trim-map``)."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Optional, Sequence

import numpy as np

from hsv_casadi.core.errors import InputRangeError, TrimInfeasibleError
from hsv_casadi.core.figures import pyplot, save_figure
from hsv_casadi.core.output_folder import new_file, write_file
from hsv_casadi.core.params import AeroCoefficients, VehicleParams

from .solver import TrimPoint, trim

#: Status codes of a trim-map point: 0 is trimmed, the others are the failure reasons.
STATUS_NAMES: tuple[str, ...] = ("trimmed",) + TrimInfeasibleError.REASONS
MAP_QUANTITIES: tuple[str, ...] = ("alpha", "beta", "delta_e", "phi", "theta", "dynamic_pressure", "thrust", "residual")


def trim_sweep(conditions: Iterable[tuple[float, float]], gamma: float = 0.0, kappa: float = 0.0, *,
               params: Optional[VehicleParams] = None, aero: Optional[AeroCoefficients] = None,
               uncertainty: Optional[Sequence[float]] = None
               ) -> list[TrimPoint | TrimInfeasibleError]:
    """Trim along a path of (V, h) conditions, each warm-started from the last success.

    Parameters
    ----------
    conditions : iterable of (float, float)
        (V [m/s], h [m]) pairs, in sweep order.
    gamma : float
        Flight-path angle, rad.
    kappa : float
        Nozzle share of the control moment, [0, 1].
    params, aero, uncertainty :
        As for :func:`trim.trim`.

    Returns
    -------
    list
        One entry per condition: the :class:`TrimPoint`, or the
        :class:`TrimInfeasibleError` that explains why that point has no trim.
    """
    results: list[TrimPoint | TrimInfeasibleError] = []
    warm = None
    for V, h in conditions:
        try:
            point = trim(V, h, gamma, kappa, params=params, aero=aero, uncertainty=uncertainty, initial_guess=warm)
        except TrimInfeasibleError as err:
            results.append(err)
            continue
        results.append(point)
        warm = point.unknowns
    return results


@dataclass(frozen=True)
class TrimMap:
    """Trim quantities on a V-h grid; arrays have shape (len(h), len(V)), NaN where untrimmable."""

    V: np.ndarray
    h: np.ndarray
    gamma: float
    kappa: float
    status: np.ndarray  # int codes into STATUS_NAMES
    values: dict
    messages: dict  # (i_h, i_V) -> failure message

    def summary(self) -> dict:
        counts = {name: int(np.sum(self.status == k)) for k, name in enumerate(STATUS_NAMES)}
        return {"points": int(self.status.size), "status_counts": counts}

    def save(self, out_dir) -> dict[str, Path]:
        """Write ``trim_map.npz`` and ``trim_map.json``; return the paths."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        npz = out / "trim_map.npz"
        with new_file(npz) as f:
            np.savez(f, V=self.V, h=self.h, gamma=self.gamma, kappa=self.kappa, status=self.status,
                     status_names=np.array(STATUS_NAMES), **self.values)
        js = out / "trim_map.json"
        doc = {"V": self.V.tolist(), "h": self.h.tolist(), "gamma": self.gamma, "kappa": self.kappa,
               "status_names": list(STATUS_NAMES), "status": self.status.tolist(),
               "values": {k: [[None if math.isnan(v) else v for v in row] for row in a.tolist()]
                          for k, a in self.values.items()},
               "failures": [{"V": float(self.V[j]), "h": float(self.h[i]), "reason": STATUS_NAMES[self.status[i, j]],
                             "message": msg} for (i, j), msg in sorted(self.messages.items())],
               **self.summary()}
        write_file(js, json.dumps(doc, indent=1))
        return {"npz": npz, "json": js}


def trim_map(V: Sequence[float], h: Sequence[float], gamma: float = 0.0, kappa: float = 0.0, *,
             params: Optional[VehicleParams] = None, aero: Optional[AeroCoefficients] = None,
             progress: Optional[Callable[[int, int], None]] = None) -> TrimMap:
    """Trim every point of a V-h grid at fixed flight-path angle and kappa.

    Rows are swept in a serpentine so each point is warm-started from its
    neighbour; the first point of a row starts from the end of the row below
    when that point trimmed.

    Parameters
    ----------
    V, h : sequence of float
        Grid axes, m/s and m.
    gamma : float
        Flight-path angle, rad.
    kappa : float
        Nozzle share of the control moment, [0, 1].
    params, aero : optional
        Vehicle constants (defaults of :mod:`hsv_casadi.core.params`).
    progress : callable(done, total), optional
        Called after every point (e.g. ``hsv_casadi.core.progress.text_progress(label)``).
    """
    V = np.asarray(V, dtype=float)
    h = np.asarray(h, dtype=float)
    status = np.zeros((h.size, V.size), dtype=int)
    values = {k: np.full((h.size, V.size), np.nan) for k in MAP_QUANTITIES}
    messages: dict = {}
    previous_row_start = None
    done = 0
    for i, hi in enumerate(h):
        cols = range(V.size) if i % 2 == 0 else range(V.size - 1, -1, -1)
        warm = previous_row_start
        for n, j in enumerate(cols):
            try:
                point = trim(V[j], hi, gamma, kappa, params=params, aero=aero, initial_guess=warm)
            except TrimInfeasibleError as err:
                status[i, j] = STATUS_NAMES.index(err.reason)
                messages[(i, j)] = str(err)
            else:
                warm = point.unknowns
                for k in MAP_QUANTITIES:
                    values[k][i, j] = getattr(point, k)
                if n == V.size - 1:
                    previous_row_start = warm
            done += 1
            if progress:
                progress(done, status.size)
    return TrimMap(V, h, float(gamma), float(kappa), status, values, messages)


def plot_trim_map(tmap: TrimMap, out_dir) -> Path:
    """Plot contours of alpha, beta, delta_e and phi (degrees), marking untrimmable points by reason.

    Parameters
    ----------
    tmap : TrimMap
        Result of :func:`trim_map`.
    out_dir : path
        Folder for ``trim_map.png``.
    """
    plt = pyplot()

    panels = [("alpha", "angle of attack α [deg]", True), ("beta", "throttle β [-]", False),
              ("delta_e", "elevator δe [deg]", True), ("phi", "nozzle φ [deg]", True)]
    fig, axes = plt.subplots(2, 2, figsize=(12, 9), sharex=True, sharey=True, constrained_layout=True)
    Vg, Hg = np.meshgrid(tmap.V, tmap.h / 1000.0)
    markers = {"throttle": ("x", "tab:red"), "elevator_limit": ("s", "tab:orange"),
               "nozzle_limit": ("^", "tab:purple"), "nozzle_authority": ("v", "tab:brown"),
               "no_convergence": ("o", "black")}
    for ax, (key, label, degrees) in zip(axes.flat, panels):
        z = tmap.values[key] * (180 / math.pi if degrees else 1.0)
        if np.isfinite(z).sum() >= 4 and np.nanmax(z) > np.nanmin(z):
            cs = ax.contourf(Vg, Hg, z, levels=14, cmap="viridis")
            ax.contour(Vg, Hg, z, levels=cs.levels, colors="k", linewidths=0.3)
            fig.colorbar(cs, ax=ax, label=label)
        elif np.isfinite(z).any():  # constant field (e.g. phi at kappa = 0)
            ax.scatter(Vg[np.isfinite(z)], Hg[np.isfinite(z)], c="tab:green", s=8,
                       label=f"{label.split(' [')[0]} = {np.nanmean(z):.3g}")
        for reason, (mk, color) in markers.items():
            sel = tmap.status == STATUS_NAMES.index(reason)
            if sel.any():
                ax.scatter(Vg[sel], Hg[sel], marker=mk, c=color, s=22, label=f"no trim: {reason}")
        ax.set_title(label)
        ax.set_xlabel("speed V [m/s]")
        ax.set_ylabel("altitude h [km]")
    handles = {}
    for ax in axes.flat:
        for hd, lb in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lb, hd)
    if handles:
        fig.legend(list(handles.values()), list(handles.keys()), loc="outside lower center",
                   ncol=min(len(handles), 4), fontsize=9)
    fig.suptitle(f"Trim map at γ = {math.degrees(tmap.gamma):g}°, κ = {tmap.kappa:g}  "
                 f"({int(np.sum(tmap.status == 0))}/{tmap.status.size} points trimmed)")
    return save_figure(fig, Path(out_dir) / "trim_map.png", dpi=120)


def read_trim_map_points(path) -> dict:
    """The trimmable points of a trim map written by :meth:`TrimMap.save` (``trim_map.json`` or its folder).

    Returns
    -------
    dict
        ``points`` (list of (V [m/s], h [m]) with status "trimmed"), ``gamma`` (rad) and ``kappa``.

    Raises
    ------
    InputRangeError
        One line naming the file: missing, not a trim map, or without a trimmable point.
    """
    p = Path(path)
    if p.is_dir():
        p = p / "trim_map.json"
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
        V, h, status = doc["V"], doc["h"], doc["status"]
        trimmed = list(doc["status_names"]).index("trimmed")  # the file's own codes
        points = [(float(V[j]), float(h[i])) for i in range(len(h)) for j in range(len(V)) if status[i][j] == trimmed]
        gamma, kappa = float(doc["gamma"]), float(doc["kappa"])
    except OSError as err:
        raise InputRangeError(f"--grid {path}: cannot read the trim map ({err.strerror or err})") from None
    except (ValueError, KeyError, TypeError, IndexError) as err:
        raise InputRangeError(f"--grid {path}: not a trim map of hsv trim-map (trim_map.json: {err!r})") from None
    if not points:
        raise InputRangeError(f"--grid {path}: the trim map has no trimmable point")
    return {"points": points, "gamma": gamma, "kappa": kappa}
