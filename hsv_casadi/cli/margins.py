"""``hsv margins``: the loops of a controller at a trim, linearized by AD, and their margins (issue 22)."""
from __future__ import annotations

import json
import math
from contextlib import nullcontext

from hsv_casadi.core.errors import UsageError
from hsv_casadi.core.params import NOMINAL_ALTITUDE, NOMINAL_SPEED
from hsv_casadi.core.registry import controller_names, unknown_name_message

from hsv_casadi.core.output_folder import open_output
from hsv_casadi.control.envelope_grid import MAX_ENVELOPE_POINTS

from .boundary import EXIT_CHECK_FAILED, EXIT_OK
from .flags import add_force_flag, add_grid_flags
from .study_args import add_study_flags, study_from_args

#: ``--loop`` and ``--break-at`` choices, written out so that listing them imports no controller
#: (a test checks them against :data:`hsv_casadi.control.loop_analysis.LOOPS` and ``BREAK_POINTS``).
LOOP_NAMES = ("elevator", "nozzle", "throttle", "flight_path", "pitch")
BREAK_POINT_NAMES = ("beta_c", "delta_e", "phi", "theta_c")


def add_margins_parser(sub) -> None:
    p = sub.add_parser("margins", help="gain, phase, disk and time-delay margins of a controller's loops at a trim "
                       "(the generated step linearized by AD, sampled at the controller period)")
    add_study_flags(p, "the controller analysed (its kind, settings and vehicle)")
    p.add_argument("--controller", choices=controller_names(), default=None,
                   help="the controller (default: the study's)")
    p.add_argument("--V", type=float, default=None, help=f"trim speed, m/s (default {NOMINAL_SPEED})")
    p.add_argument("--h", type=float, default=None, help=f"trim altitude, m (default {NOMINAL_ALTITUDE:g})")
    p.add_argument("--gamma-deg", type=float, default=0.0, help="trim flight-path angle, deg (default 0)")
    p.add_argument("--kappa", type=float, default=0.0, help="nozzle share of the control moment, [0, 1] (default 0)")
    p.add_argument("--design-V", type=float, default=None,
                   help="baseline: speed of the trim its gains are designed at, m/s (default: --V; with --grid "
                        f"{NOMINAL_SPEED}, the fixed gains flown over the envelope)")
    p.add_argument("--design-h", type=float, default=None,
                   help="baseline: altitude of the trim its gains are designed at, m (default: --h; with --grid "
                        f"{NOMINAL_ALTITUDE:g})")
    p.add_argument("--loop", action="append", metavar="NAME",
                   help=f"a loop to analyse ({', '.join(LOOP_NAMES)}); may be repeated (default: every loop)")
    p.add_argument("--break-at", action="append", metavar="SIGNAL",
                   help=f"the loops broken at this signal ({', '.join(BREAK_POINT_NAMES)}); may be repeated")
    p.add_argument("--estimates", choices=("trim", "projected"), default="trim",
                   help="where the adaptive estimates rest: 'trim' (the controller's own initial state; an "
                        "estimate outside its projection's inner set is reported, not linearized) or 'projected' "
                        "(held on the projection's edge, as in flight; noted)")
    p.add_argument("--grid", action="store_true",
                   help="a switch (takes no value, unlike l1-check --grid TRIM_MAP): the margins at every level "
                        "trim of the V-h grid of --V-min/--V-max/--h-min/--h-max (l1-check's default grid; at most "
                        f"{MAX_ENVELOPE_POINTS} points) instead of one trim: a summary table; --out writes "
                        "margins_grid.json, margins_grid.csv and margins_grid.png (a heat map of each margin "
                        "over V and h per loop, untrimmable points masked)")
    add_grid_flags(p, "--grid")
    p.add_argument("--workers", type=int, default=None,
                   help="--grid: processes sharing the points (default: the cores available, at most 2)")
    p.add_argument("--out", metavar="DIR", help="also write margins.json, bode.png and nichols.png (margins "
                   "marked) in this folder")
    add_force_flag(p)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.set_defaults(func=cmd_margins)


#: The flags that only ``--grid`` reads: (flag, args attribute).
GRID_FLAGS = (("--V-min", "V_min"), ("--V-max", "V_max"), ("--h-min", "h_min"), ("--h-max", "h_max"),
              ("--workers", "workers"))


def _selected_loops(args) -> tuple:
    names = []
    for name in args.loop or ():
        if name not in LOOP_NAMES:
            raise UsageError(unknown_name_message("--loop", name, LOOP_NAMES))
        names.append(name)
    if args.break_at:
        from hsv_casadi.control.loop_analysis import LOOPS  # noqa: PLC0415

        for b in args.break_at:
            if b not in BREAK_POINT_NAMES:
                raise UsageError(unknown_name_message("--break-at", b, BREAK_POINT_NAMES))
            names += [s.name for s in LOOPS.values() if s.break_at == b]
    return tuple(dict.fromkeys(names)) or LOOP_NAMES


def _fmt(v: float, spec: str) -> str:
    return "inf" if v == math.inf else ("-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec))


def cmd_margins(args) -> int:
    loops = _selected_loops(args)
    grid_flags = [f for f, a in GRID_FLAGS if getattr(args, a) is not None]
    if args.grid:
        from .margins_grid import cmd_margins_grid  # noqa: PLC0415

        return cmd_margins_grid(args, loops)
    if grid_flags:
        raise UsageError(f"{', '.join(grid_flags)}: grid flags, given without --grid")
    names = ["margins.json", "bode.png", "nichols.png"]
    with (open_output(args.out, names, args.force, "margins") if args.out is not None else nullcontext()) as stage:
        results, document, header = _analyse(args, loops)
        if stage is not None:
            from hsv_casadi.control.margin_figures import plot_margins  # noqa: PLC0415 - matplotlib only here
            from hsv_casadi.core.output_folder import write_file  # noqa: PLC0415

            write_file(stage.path / "margins.json", json.dumps(document, indent=1).encode())
            plot_margins(results, stage.path, f"{document['controller']} at {document['V']:g} m/s, "
                         f"{document['h'] / 1e3:g} km")
            stage.commit({"tool": "hsv-casadi", "command": "margins"})
    written = [] if stage is None else [stage.final(stage.path / n) for n in names]
    unstable = [r.loop.name for r in results if r.status == "unstable"]
    if args.json:
        print(json.dumps(document))
        return EXIT_CHECK_FAILED if unstable else EXIT_OK
    print(header)
    print(f"  {'loop':<12} {'break at':<8} {'GM [dB]':>8} {'PM [deg]':>9} {'disk':>6} {'w_c [rad/s]':>11} "
          f"{'TDM [s]':>8} {'periods':>8}  status")
    for r in results:
        m = r.margins
        if m is None:
            print(f"  {r.loop.name:<12} {r.loop.break_at:<8} {'-':>8} {'-':>9} {'-':>6} {'-':>11} {'-':>8} {'-':>8}  "
                  f"{r.status}")
            continue
        periods = "-" if m.delay_periods is None else f"{m.delay_periods}{'' if m.delay_periods_checked else '*'}"
        print(f"  {r.loop.name:<12} {r.loop.break_at:<8} {_fmt(m.gain_margin_db, '+8.2f'):>8} "
              f"{_fmt(math.degrees(m.phase_margin), '9.2f'):>9} {_fmt(m.disk_margin, '6.3f'):>6} "
              f"{_fmt(m.gain_crossover, '11.4g'):>11} {_fmt(m.delay_margin, '8.4g'):>8} {periods:>8}  {r.status}")
    for r in results:
        for note in r.notes:
            print(f"  {r.loop.name}: {note}")
    print("  GM below 0 dB: a gain-reduction margin (the open loop is unstable); disk: balanced disk margin alpha; "
          "TDM: PM / w_c over every crossover; periods: the largest whole number of controller periods of delay "
          "(* the Nyquist count, above the eigenvalue-checked 500)")
    for path in written:
        print(f"wrote {path}")
    return EXIT_CHECK_FAILED if unstable else EXIT_OK


def _analyse(args, loops: tuple) -> tuple:
    """``(loops, JSON document, table header)`` of the controller and trim the flags name."""
    from trim import trim  # noqa: PLC0415
    from hsv_casadi.control.loop_analysis import sampled_loop  # noqa: PLC0415

    study = study_from_args(args)
    o = study.options
    parameters = o.uncertainty.parameters
    V = NOMINAL_SPEED if args.V is None else args.V  # None only tells a single point from --grid
    h = NOMINAL_ALTITUDE if args.h is None else args.h
    point = trim(V, h, math.radians(args.gamma_deg), args.kappa, params=o.params, aero=o.aero,
                 parameters=parameters)
    design = None
    if args.design_V is not None or args.design_h is not None:
        design = trim(args.design_V if args.design_V is not None else V,
                      args.design_h if args.design_h is not None else h, 0.0, args.kappa, params=o.params,
                      aero=o.aero, parameters=parameters)
    kind = o.controller_kind
    results = [sampled_loop(kind, point, name, design=design, settings=o.controller, params=o.params, aero=o.aero,
                            kind_settings=o.kind_settings, parameters=parameters, estimates=args.estimates)
               for name in loops]
    document = {"controller": kind, "V": point.V, "h": point.h, "gamma": point.gamma, "kappa": point.kappa,
                "design": None if design is None else {"V": design.V, "h": design.h}, "estimates": args.estimates,
                "loops": [r.to_dict() for r in results]}
    header = (f"Loops of {kind} at V = {point.V:g} m/s, h = {point.h:g} m, gamma = {args.gamma_deg:g} deg, "
              f"kappa = {point.kappa:g} (sampled at {o.controller.dt * 1e3:g} ms; L from the step's Jacobian)"
              + ("" if design is None else f"; gains designed at V = {design.V:g} m/s, h = {design.h:g} m"))
    return results, document, header


__all__ = ["add_margins_parser", "cmd_margins"]
