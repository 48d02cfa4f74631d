"""``hsv margins --grid``: the margins of a controller's loops at every level trim of the envelope grid."""
from __future__ import annotations

import json
import math
import time
from contextlib import nullcontext

import numpy as np

from hsv_casadi.control.envelope_grid import (ENVELOPE_H_MAX, ENVELOPE_H_MIN, ENVELOPE_V_MAX, ENVELOPE_V_MIN,
                                              MAX_ENVELOPE_POINTS, grid_axes)
from hsv_casadi.core.errors import InputRangeError, UsageError
from hsv_casadi.core.output_folder import open_output
from hsv_casadi.core.params import NOMINAL_ALTITUDE, NOMINAL_SPEED
from hsv_casadi.core.registry import controller_entry

from .boundary import EXIT_CHECK_FAILED, EXIT_OK
from .guards import check_count
from .study_args import study_from_args

#: The files ``--grid --out`` writes.
GRID_FILES = ("margins_grid.json", "margins_grid.csv", "margins_grid.png")
#: Processes a grid uses by default (the cores available, at most this many) and the most it accepts.
DEFAULT_GRID_WORKERS, MAX_GRID_WORKERS = 2, 32


def _or(value, default):
    return default if value is None else value


def cmd_margins_grid(args, loops: tuple) -> int:
    """The grid's summary table (or ``--json``), and with ``--out`` its JSON, CSV and heat maps."""
    from trim import trim  # noqa: PLC0415
    from hsv_casadi.control.margin_grid import default_workers, margins_grid  # noqa: PLC0415

    single = [f for f, a in (("--V", "V"), ("--h", "h")) if getattr(args, a) is not None]
    if single:
        raise UsageError(f"{', '.join(single)}: one trim's flags; --grid spans --V-min/--V-max/--h-min/--h-max")
    speeds, altitudes = grid_axes(_or(args.V_min, ENVELOPE_V_MIN), _or(args.V_max, ENVELOPE_V_MAX),
                                  _or(args.h_min, ENVELOPE_H_MIN), _or(args.h_max, ENVELOPE_H_MAX),
                                  max_points=MAX_ENVELOPE_POINTS)
    workers = (default_workers(DEFAULT_GRID_WORKERS) if args.workers is None
               else check_count("workers", args.workers, 1, MAX_GRID_WORKERS))
    study = study_from_args(args)
    o = study.options
    kind = o.controller_kind
    gamma = math.radians(args.gamma_deg)
    design = None
    if controller_entry(kind).needs_trim:  # fixed gains designed at one trim, flown over the grid
        design = trim(_or(args.design_V, NOMINAL_SPEED), _or(args.design_h, NOMINAL_ALTITUDE), 0.0, args.kappa,
                      params=o.params, aero=o.aero, parameters=o.uncertainty.parameters)
    names = list(GRID_FILES)
    start = time.perf_counter()
    with (open_output(args.out, names, args.force, "margins") if args.out is not None else nullcontext()) as stage:
        grid = margins_grid(kind, speeds, altitudes, loops, gamma, args.kappa, design=design,
                            estimates=args.estimates, workers=workers, settings=o.controller, params=o.params,
                            aero=o.aero, kind_settings=o.kind_settings, parameters=o.uncertainty.parameters)
        if not np.any(grid.trim_status == "trimmed"):  # nothing measured: not a passed check
            raise InputRangeError(f"--grid: no level trim on the grid (V {speeds[0]:g}-{speeds[-1]:g} m/s, h "
                                  f"{altitudes[0]:g}-{altitudes[-1]:g} m): every point is beyond the throttle "
                                  "limit or does not trim")
        document = grid.to_document()
        document["wall_time_s"] = time.perf_counter() - start
        document["workers"] = workers
        if stage is not None:
            from hsv_casadi.control.margin_figures import plot_margin_grid  # noqa: PLC0415 - matplotlib only here
            from hsv_casadi.core.output_folder import write_file  # noqa: PLC0415

            write_file(stage.path / "margins_grid.json", json.dumps(document, indent=1).encode())
            write_file(stage.path / "margins_grid.csv", grid.to_csv().encode())
            plot_margin_grid(grid, stage.path / "margins_grid.png", _title(grid, o.controller.dt))
            stage.commit({"tool": "hsv-casadi", "command": "margins --grid"})
    unstable = sorted({n for n in loops if np.any(grid.status[n] == "unstable")})
    if args.json:
        print(json.dumps(document))
    else:
        _print_summary(grid, document, o.controller.dt)
        if stage is not None:
            for n in names:
                print(f"wrote {stage.final(stage.path / n)}")
    return EXIT_CHECK_FAILED if unstable else EXIT_OK


def _title(grid, dt: float) -> str:
    design = grid.settings["design"]
    return (f"{grid.controller}: loop margins over the level trims (sampled at {dt * 1e3:g} ms"
            + ("" if design is None else f"; gains designed at {design['V']:g} m/s, {design['h'] / 1e3:g} km") + ")")


def _span(a: np.ndarray, grid, spec: str) -> str:
    """``min .. max`` of the finite values, the minimum's (V, h); ``-`` if none."""
    finite = np.isfinite(a)
    if not finite.any():
        return "inf" if np.any(np.isinf(a)) else "-"
    i, j = np.unravel_index(np.argmin(np.where(finite, a, np.inf)), a.shape)
    return (f"{format(np.min(a[finite]), spec)}..{format(np.max(a[finite]), spec)}"
            f"{'+inf' if np.any(np.isinf(a)) else ''} (min at {grid.V[j]:g} m/s, {grid.h[i] / 1e3:g} km)")


def _print_summary(grid, document: dict, dt: float) -> None:
    trimmed = grid.trim_status == "trimmed"
    print(f"{_title(grid, dt)}\n  grid: V {grid.V[0]:g}-{grid.V[-1]:g} m/s ({grid.V.size}), h {grid.h[0]:g}-"
          f"{grid.h[-1]:g} m ({grid.h.size}); {int(trimmed.sum())} of {trimmed.size} points trimmed "
          f"({document['wall_time_s']:.1f} s, {document['workers']} process(es))")
    for name in grid.loops:
        st = grid.status[name][trimmed]
        counts = {s: int(np.sum(st == s)) for s in ("ok", "unstable")}
        other = int(st.size - sum(counts.values()))
        v = grid.values[name]
        print(f"  {name} ({grid.break_at[name]}): ok at {counts['ok']}, unstable at {counts['unstable']}, "
              f"not representable at {other}")
        if counts["ok"]:
            print(f"    GM [dB] {_span(v['gain_margin_db'], grid, '+.2f')}; PM [deg] "
                  f"{_span(v['phase_margin_deg'], grid, '.1f')}")
            print(f"    disk {_span(v['disk_margin'], grid, '.3f')}; TDM [s] {_span(v['delay_margin'], grid, '.4g')}")


__all__ = ["GRID_FILES", "cmd_margins_grid"]
