"""The margins of a controller's loops over a V-h grid (``hsv margins --grid``).

At each point of the envelope grid (:mod:`.envelope_grid`) the level trim, and at each trim the
loops of :func:`hsv_casadi.control.loop_analysis.sampled_loop` - the same function, with the same
arguments, as the single-point ``hsv margins`` (a test checks a grid point against it).  A point
without a trim is masked with the trim's reason, never given margins; a loop that is unstable
closed or not representable there keeps that status and no numbers.

Cost: one controller build and one Jacobian Function per process (both memoized), then per point a
trim, a plant linearization and, per loop, the frequency scan of :func:`loop_margins` (most of the
time, with the eigenvalue check of the delayed loop).  The points are shared out over ``workers``
processes (forked: each builds its Functions once).
"""
from __future__ import annotations

import csv
import io
import math
import os
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from hsv_casadi.core.errors import TrimInfeasibleError
from trim import trim

#: The margins kept per loop and point (:meth:`LoopMargins.to_dict` keys), in table order.
GRID_QUANTITIES = ("gain_margin_db", "phase_margin_deg", "disk_margin", "gain_crossover", "delay_margin",
                   "delay_periods", "delay_periods_checked")


@dataclass(frozen=True)
class MarginGrid:
    """Margins on a V-h grid.  ``trim_status[i, j]`` is ``"trimmed"`` or the trim's failure reason at
    ``(h[i], V[j])``; ``status[loop][i, j]`` the loop's status (``""`` where there is no trim) and
    ``values[loop][quantity][i, j]`` its numbers (NaN where it has none); ``notes[loop][i, j]`` what the
    single-point analysis notes there (an estimate held on its projection's edge, the unstable pole)."""

    controller: str
    V: np.ndarray
    h: np.ndarray
    loops: tuple
    break_at: dict
    trim_status: np.ndarray
    status: dict
    values: dict
    settings: dict
    notes: dict = field(default_factory=dict)

    def to_document(self) -> dict:
        """JSON-ready, each number as in the single-point ``margins.json`` (an infinite margin
        ``Infinity``, a crossover there is none of ``NaN``); a loop without margins (unstable closed,
        not representable) has None for each."""
        points = []
        for i, h in enumerate(self.h):
            for j, V in enumerate(self.V):
                point = {"V": float(V), "h": float(h), "trim": str(self.trim_status[i, j])}
                if point["trim"] == "trimmed":
                    point["loops"] = {name: self._loop_document(name, i, j) for name in self.loops}
                points.append(point)
        return {"controller": self.controller, "V": self.V.tolist(), "h": self.h.tolist(),
                "loops": [{"loop": n, "break_at": self.break_at[n]} for n in self.loops], **self.settings,
                "trimmed_points": int(np.sum(self.trim_status == "trimmed")), "points": points}

    def _loop_document(self, name: str, i: int, j: int) -> dict:
        status = str(self.status[name][i, j])
        doc = {"status": status, **{q: float(self.values[name][q][i, j]) if status == "ok" else None
                                    for q in GRID_QUANTITIES}}
        periods = doc["delay_periods"]
        doc["delay_periods"] = None if periods is None or math.isnan(periods) else int(periods)  # None: no crossover
        doc["delay_periods_checked"] = None if status != "ok" else bool(doc["delay_periods_checked"])
        doc["notes"] = list(self.notes[name][i, j] or ()) if name in self.notes else []
        return doc

    def to_csv(self) -> str:
        """One row per point and loop (an untrimmable point: one row, loop empty, status its trim reason)."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["V_mps", "h_m", "loop", "break_at", "status", *GRID_QUANTITIES])
        for i, h in enumerate(self.h):
            for j, V in enumerate(self.V):
                if self.trim_status[i, j] != "trimmed":
                    w.writerow([f"{V:g}", f"{h:g}", "", "", f"no trim: {self.trim_status[i, j]}",
                                *[""] * len(GRID_QUANTITIES)])
                    continue
                for name in self.loops:
                    vals = [self.values[name][q][i, j] for q in GRID_QUANTITIES]
                    w.writerow([f"{V:g}", f"{h:g}", name, self.break_at[name], self.status[name][i, j],
                                *["" if math.isnan(v) else repr(float(v)) for v in vals]])
        return buf.getvalue()


def _point(V: float, h: float, controller: str, loops: tuple, gamma: float, kappa: float, design, options: dict,
           trim_options: dict, estimates: str) -> tuple:
    """``(trim status, [loop dict or None])`` at one grid point: the trim's reason when there is none."""
    from .loop_analysis import sampled_loop  # noqa: PLC0415 - CasADi and the controllers: only once called

    try:
        point = trim(V, h, gamma, kappa, **trim_options)
    except TrimInfeasibleError as err:
        return err.reason, None
    rows = []
    for name in loops:
        r = sampled_loop(controller, point, name, design=design, estimates=estimates, **options)
        rows.append({"status": r.status, "margins": None if r.margins is None else r.margins.to_dict(),
                     "notes": tuple(r.notes)})
    return "trimmed", rows


_JOB: dict = {}  # the arguments of a forked worker's points (set before the fork, read in the child)


def _job_point(index: tuple) -> tuple:
    V, h = index
    return _point(V, h, **_JOB)


def margins_grid(controller: str, speeds, altitudes, loops: tuple, gamma: float = 0.0, kappa: float = 0.0,
                 design=None, estimates: str = "trim", workers: int = 1, settings=None, params=None, aero=None,
                 kind_settings=None, parameters=None) -> MarginGrid:
    """The margins of ``loops`` of ``controller`` at every level trim of ``speeds`` x ``altitudes``.

    Parameters
    ----------
    controller : str
        A registered controller name.
    speeds, altitudes : sequence of float
        Grid axes, m/s and m (:func:`hsv_casadi.control.envelope_grid.grid_axes`).
    loops : tuple of str
        Names of :data:`hsv_casadi.control.loop_analysis.LOOPS`.
    gamma, kappa : float
        Trim flight-path angle (rad) and nozzle share at every point.
    design : trim.TrimPoint, optional
        Where a controller that needs a trim (the baseline) is designed; each point's own trim if None.
    estimates : str
        ``"trim"`` or ``"projected"`` (:func:`hsv_casadi.control.loop_analysis.rest_linearization`).
    workers : int
        Processes sharing the points (1: this one).
    settings, params, aero, kind_settings, parameters :
        The controller and vehicle, as for :func:`sampled_loop`.
    """
    from .loop_analysis import LOOPS  # noqa: PLC0415

    V, h = np.asarray(speeds, float), np.asarray(altitudes, float)
    # Only the settings given: the others keep sampled_loop's and trim's own defaults.
    options = {k: v for k, v in (("settings", settings), ("params", params), ("aero", aero),
                                 ("kind_settings", kind_settings), ("parameters", parameters)) if v is not None}
    trim_options = {k: v for k, v in options.items() if k in ("params", "aero", "parameters")}
    job = dict(controller=controller, loops=tuple(loops), gamma=float(gamma), kappa=float(kappa), design=design,
               options=options, trim_options=trim_options, estimates=estimates)
    index = [(float(v), float(a)) for a in h for v in V]
    if workers > 1 and len(index) > 1:
        results = _forked(job, index, workers)
    else:
        results = [_point(v, a, **job) for v, a in index]
    trim_status = np.array([r[0] for r in results], dtype=object).reshape(h.size, V.size)
    status = {n: np.full((h.size, V.size), "", dtype=object) for n in loops}
    values = {n: {q: np.full((h.size, V.size), np.nan) for q in GRID_QUANTITIES} for n in loops}
    notes = {n: np.empty((h.size, V.size), dtype=object) for n in loops}  # None where there is no trim
    for k, (_, rows) in enumerate(results):
        i, j = divmod(k, V.size)
        for name, row in zip(loops, rows or ()):
            status[name][i, j] = row["status"]
            notes[name][i, j] = row["notes"]
            m = row["margins"]
            for q in GRID_QUANTITIES:
                if m is not None and m.get(q) is not None:
                    values[name][q][i, j] = float(m[q])
    return MarginGrid(controller, V, h, tuple(loops), {n: LOOPS[n].break_at for n in loops}, trim_status, status,
                      values, {"gamma": float(gamma), "kappa": float(kappa), "estimates": estimates,
                               "design": None if design is None else {"V": float(design.V), "h": float(design.h)}},
                      notes)


def _forked(job: dict, index: list, workers: int) -> list:
    """:func:`_point` over ``index`` in ``workers`` forked processes, in order."""
    import multiprocessing  # noqa: PLC0415

    _JOB.clear()
    _JOB.update(job)
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(min(workers, len(index))) as pool:
        return pool.map(_job_point, index, chunksize=1)


def default_workers(limit: Optional[int] = None) -> int:
    """Processes for a grid: the cores this process may use (``limit`` at most)."""
    n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(n, limit or n))


__all__ = ["GRID_QUANTITIES", "MarginGrid", "default_workers", "margins_grid"]
