"""The ``hsv`` command line.  Degrees appear only here (flags ending in ``-deg`` and printed tables)."""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from .errors import HsvError
from .params import VehicleParams, field_names

NOMINAL_V = 4590.28  # m/s, paper Section 2 / 4.1 trim condition
NOMINAL_H = 33528.0  # m


class CliError(Exception):
    """A usage error reported as one line with exit code 2."""


def _parse_set(pairs: Sequence[str]) -> VehicleParams:
    changes = {}
    for pair in pairs or ():
        name, sep, value = pair.partition("=")
        if not sep:
            raise CliError(f"--set expects NAME=VALUE, got {pair!r}")
        if name not in field_names(VehicleParams):
            raise CliError(f"--set: unknown vehicle parameter {name!r}; valid names: "
                           f"{', '.join(field_names(VehicleParams))}")
        try:
            changes[name] = float(value)
        except ValueError:
            raise CliError(f"--set {name}: value {value!r} is not a number") from None
    return VehicleParams().replace(**changes)


def _add_vehicle_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", metavar="NAME=VALUE", action="append", default=[],
                   help="override a vehicle parameter (SI units) by its field name, e.g. --set nozzle_arm=20")


def _add_trim_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--V", type=float, default=NOMINAL_V, help=f"speed, m/s (default {NOMINAL_V})")
    p.add_argument("--h", type=float, default=NOMINAL_H, help=f"altitude, m (default {NOMINAL_H:g})")
    p.add_argument("--gamma-deg", type=float, default=0.0, help="flight-path angle, deg (default 0)")
    p.add_argument("--kappa", type=float, default=0.0, help="nozzle share of the control moment, [0, 1] (default 0)")
    fix = p.add_mutually_exclusive_group()
    fix.add_argument("--fix-elevator", type=float, metavar="RAD", help="hold the elevator at this deflection, rad")
    fix.add_argument("--fix-nozzle", type=float, metavar="RAD", help="hold the nozzle at this deflection, rad")
    p.add_argument("--uncertainty", type=float, nargs=5, metavar="EPS",
                   help="Table 1 multipliers in the order of eq. (42) (default: all 1)")
    _add_vehicle_flags(p)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")


def _trim_from_args(args):
    from trim import trim
    params = _parse_set(args.set)
    return trim(args.V, args.h, math.radians(args.gamma_deg), args.kappa, fix_elevator=args.fix_elevator,
                fix_nozzle=args.fix_nozzle, uncertainty=args.uncertainty, params=params), params


def _angle(x: float) -> str:
    return f"{x: .6e} rad  ({math.degrees(x): .5f} deg)"


def cmd_trim(args) -> int:
    point, _ = _trim_from_args(args)
    if args.json:
        d = point.to_dict()
        keys = ("alpha", "beta", "delta_e", "phi", "theta", "dynamic_pressure", "thrust", "residual")
        out = {k: d[k] for k in keys}
        out.update({k: d[k] for k in d if k not in keys})
        print(json.dumps(out))
        return 0
    rows = [("V", f"{point.V:.2f} m/s"), ("h", f"{point.h:.1f} m"), ("gamma", _angle(point.gamma)),
            ("mode", point.mode + ("" if point.mode != "kappa" else f" (kappa = {point.kappa:g})")),
            ("alpha", _angle(point.alpha)), ("beta (throttle)", f"{point.beta:.6f}"),
            ("delta_e (elevator)", _angle(point.delta_e)), ("phi (nozzle)", _angle(point.phi)),
            ("theta (pitch)", _angle(point.theta)), ("nozzle share of dM", f"{point.kappa:.4f}"),
            ("dynamic pressure", f"{point.dynamic_pressure:.1f} Pa"), ("thrust", f"{point.thrust:.1f} N"),
            ("lift", f"{point.lift:.1f} N"), ("drag", f"{point.drag:.1f} N"),
            ("control moment dM", f"{point.control_moment:.1f} N m"),
            ("relative residual", f"{point.residual:.2e}  (Newton iterations: {point.iterations})")]
    w = max(len(r[0]) for r in rows)
    print("Trim of the winged-cone vehicle")
    for name, value in rows:
        print(f"  {name:<{w}}  {value}")
    return 0


def cmd_linearize(args) -> int:
    from .linearize import linearize_trim
    from .model import vehicle_model
    point, params = _trim_from_args(args)
    lin = linearize_trim(point, vehicle_model(params))
    for path in args.out or ():
        lin.save(path)
    if args.json:
        print(json.dumps(lin.to_dict()))
        return 0
    np.set_printoptions(precision=4, linewidth=160, suppress=False)
    print(f"Linearization at V = {point.V:g} m/s, h = {point.h:g} m, gamma = {math.degrees(point.gamma):g} deg, "
          f"mode {point.mode}, kappa = {point.kappa:g}")
    for label, M, rows, cols in (("A", lin.A, lin.state_names, lin.state_names),
                                 ("B", lin.B, lin.state_names, lin.input_names),
                                 ("C", lin.C, lin.output_names, lin.state_names)):
        print(f"\n{label} (rows {', '.join(rows)}; columns {', '.join(cols)}):")
        print(M)
    print("\nModes:")
    print(f"  {'mode':<13} {'eigenvalue [1/s]':>28} {'wn [rad/s]':>11} {'zeta':>8} {'t_double [s]':>13}")
    for m in lin.modes:
        ev = f"{m.eigenvalue.real:+.5g}" + (f" ± {abs(m.eigenvalue.imag):.5g}j" if m.eigenvalue.imag else "")
        td = f"{m.time_to_double:.4g}" if m.time_to_double else ("neutral" if m.neutral else "-")
        print(f"  {m.name:<13} {ev:>28} {m.natural_frequency:>11.4g} {m.damping:>8.4f} {td:>13}")
    for path in args.out or ():
        print(f"saved {path}")
    return 0


def cmd_trim_map(args) -> int:
    from trim.trim_map import plot_trim_map, text_progress, trim_map
    params = _parse_set(args.set)
    for name in ("nV", "nh"):
        if getattr(args, name) < 2:
            raise CliError(f"--{name} must be >= 2, got {getattr(args, name)}")
    V = np.linspace(args.V_min, args.V_max, args.nV)
    h = np.linspace(args.h_min, args.h_max, args.nh)
    tmap = trim_map(V, h, math.radians(args.gamma_deg), args.kappa, params=params,
                    progress=None if args.quiet else text_progress)
    paths = tmap.save(args.out)
    paths["png"] = plot_trim_map(tmap, args.out)
    summary = {**tmap.summary(), "files": {k: str(v) for k, v in paths.items()}}
    if args.json:
        print(json.dumps(summary))
    else:
        counts = ", ".join(f"{k}: {v}" for k, v in summary["status_counts"].items() if v)
        print(f"{summary['points']} points ({counts})")
        for p in paths.values():
            print(f"wrote {p}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hsv", description="Winged-cone hypersonic vehicle: trim, linearization "
                                     "and flight-control design on CasADi.")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("trim", help="trim at a flight condition")
    _add_trim_flags(p)
    p.set_defaults(func=cmd_trim)

    p = sub.add_parser("linearize", help="trim, then linearize and list the modes")
    _add_trim_flags(p)
    p.add_argument("--out", action="append", metavar="FILE",
                   help="save A, B, C, D (.npz, .mat or .json by extension); may be repeated")
    p.set_defaults(func=cmd_linearize)

    p = sub.add_parser("trim-map", help="trim over a V-h grid and plot contours")
    p.add_argument("--out", default="results/trim-map", metavar="DIR", help="output folder")
    p.add_argument("--V-min", type=float, default=2000.0, help="m/s (default 2000)")
    p.add_argument("--V-max", type=float, default=7000.0, help="m/s (default 7000)")
    p.add_argument("--nV", type=int, default=26, help="grid points in V (default 26)")
    p.add_argument("--h-min", type=float, default=20000.0, help="m (default 20000)")
    p.add_argument("--h-max", type=float, default=60000.0, help="m (default 60000)")
    p.add_argument("--nh", type=int, default=21, help="grid points in h (default 21)")
    p.add_argument("--gamma-deg", type=float, default=0.0, help="flight-path angle, deg (default 0)")
    p.add_argument("--kappa", type=float, default=0.0, help="nozzle share, [0, 1] (default 0)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    _add_vehicle_flags(p)
    p.set_defaults(func=cmd_trim_map)
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (CliError, HsvError, ValueError, KeyError, OSError) as err:
        msg = err.args[0] if isinstance(err, KeyError) and err.args else err
        print(f"hsv {args.command}: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
