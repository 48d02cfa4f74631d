"""The ``hsv`` command line.  Degrees appear only here (flags ending in ``-deg`` and printed tables)."""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from importlib import import_module
from typing import Optional, Sequence

import numpy as np

import hsv_casadi
from hsv_casadi.core.errors import UsageError
from hsv_casadi.core.options import (ADAPTATION_INPUTS, ALLOCATORS, BACKENDS, DESCRIPTIONS, NORMS,
                                     VELOCITY_REFERENCES)
from hsv_casadi.core.params import NOMINAL_ALTITUDE, NOMINAL_SPEED
from hsv_casadi.core.registry import controller_entry, controller_names, exportable_controller_names
from hsv_casadi.core.output_folder import open_output
from hsv_casadi.core.uncertain import PAPER_PARAMETERS, n_corners
from hsv_casadi.core.validation import SUBSTEPS_RANGE, check_flight_condition, check_output_file, check_sampling

from .boundary import EXIT_CHECK_FAILED, EXIT_OK, ArgumentParser, run_guarded
from .guards import (MAX_BENCH_CAMPAIGN_RUNS, MAX_BENCH_REPEATS, check_count, check_duration_flag, check_grid_size,
                     check_run_size, check_seed)
from .flags import add_choice, add_export_folder_flags, add_force_flag, add_grid_flags, add_run_flags, add_vehicle_flags
from .margins import add_margins_parser
from .montecarlo import add_montecarlo_parser
from .study_cmd import add_study_parser
from .report import add_report_parser, add_result_flags, extra_output_names, write_extra_outputs
from .study_args import add_study_flags, add_vehicle_study_flag, study_from_args, vehicle_from_args

NOMINAL_V, NOMINAL_H = NOMINAL_SPEED, NOMINAL_ALTITUDE  # m/s, m: the paper's trim (core/params.py)
LINEARIZATION_SUFFIXES = (".npz", ".mat", ".json")  # what LinearModel.save writes


def _add_trim_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--V", type=float, default=NOMINAL_V, help=f"speed, m/s (default {NOMINAL_V})")
    p.add_argument("--h", type=float, default=NOMINAL_H, help=f"altitude, m (default {NOMINAL_H:g})")
    p.add_argument("--gamma-deg", type=float, default=0.0, help="flight-path angle, deg (default 0)")
    p.add_argument("--kappa", type=float, default=0.0, help="nozzle share of the control moment, [0, 1] (default 0)")
    fix = p.add_mutually_exclusive_group()
    fix.add_argument("--fix-elevator", type=float, metavar="RAD", help="hold the elevator at this deflection, rad")
    fix.add_argument("--fix-nozzle", type=float, metavar="RAD", help="hold the nozzle at this deflection, rad")
    p.add_argument("--uncertainty", type=float, nargs="+", metavar="EPS",
                   help=f"the {len(PAPER_PARAMETERS)} Table 1 multipliers in the order of eq. (42), "
                        f"{', '.join(PAPER_PARAMETERS)} (default: all 1)")
    add_vehicle_study_flag(p)
    add_vehicle_flags(p)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")


def _trim_from_args(args):
    from trim import trim
    params, aero, parameters = vehicle_from_args(args)
    if args.uncertainty is not None and len(args.uncertainty) != len(parameters):
        raise UsageError(f"--uncertainty expects {len(parameters)} multipliers ({', '.join(parameters)}), "
                         f"got {len(args.uncertainty)}")
    return trim(args.V, args.h, math.radians(args.gamma_deg), args.kappa, fix_elevator=args.fix_elevator,
                fix_nozzle=args.fix_nozzle, uncertainty=args.uncertainty, params=params, aero=aero,
                parameters=parameters), params, aero, parameters


def _angle(x: float) -> str:
    return f"{x: .6e} rad  ({math.degrees(x): .5f} deg)"


def cmd_trim(args) -> int:
    point, _, _, _ = _trim_from_args(args)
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
    from hsv_casadi.core.linearize import linearize_trim
    from hsv_casadi.core.model import vehicle_model
    for path in args.out or ():
        check_output_file(path, "--out", LINEARIZATION_SUFFIXES)
    point, params, aero, parameters = _trim_from_args(args)
    lin = linearize_trim(point, vehicle_model(params, aero, parameters))
    for path in args.out or ():
        lin.save(path)
    if args.json:
        print(json.dumps(lin.to_dict()))
        return 0
    print(f"Linearization at V = {point.V:g} m/s, h = {point.h:g} m, gamma = {math.degrees(point.gamma):g} deg, "
          f"mode {point.mode}, kappa = {point.kappa:g}")
    for label, M, rows, cols in (("A", lin.A, lin.state_names, lin.state_names),
                                 ("B", lin.B, lin.state_names, lin.input_names),
                                 ("C", lin.C, lin.output_names, lin.state_names),
                                 ("D", lin.D, lin.output_names, lin.input_names)):
        print(f"\n{label} (rows {', '.join(rows)}; columns {', '.join(cols)}):")
        print(np.array2string(M, precision=4, max_line_width=160, suppress_small=False))  # a row per line
    print("\nOutputs (y = C dx + D du, deviations about the trim):")
    print("  " + ", ".join(f"{n} [{u}]" for n, u in zip(lin.output_names, lin.output_units)))
    print("\nModes:")
    print(f"  {'mode':<13} {'eigenvalue [1/s]':>28} {'wn [rad/s]':>11} {'zeta':>8} {'t_double [s]':>13}")
    for m in lin.modes:
        ev = f"{m.eigenvalue.real:+.5g}" + (f" ± {abs(m.eigenvalue.imag):.5g}j" if m.eigenvalue.imag else "")
        td = f"{m.time_to_double:.4g}" if m.time_to_double else ("neutral" if m.neutral else "-")
        print(f"  {m.name:<13} {ev:>28} {m.natural_frequency:>11.4g} {m.damping:>8.4f} {td:>13}")
    for path in args.out or ():
        print(f"saved {path}")
    return 0


#: The files of each command's output folder, checked against the folder before any work.
SIMULATE_FILES = ("metrics.json", "histories.npz", "uncertainty.csv", "study.toml")
SIMULATE_FIGURES = ("references", "tracking_errors", "controls", "states", "uncertainty")
TRIM_MAP_FILES = ["trim_map.npz", "trim_map.json", "trim_map.png"]
COMPARE_FILES = ["comparison.json", "open_loop.json", "open_loop.png", "closed_loop.png"]


def _manifest(command: str, **extra) -> dict:
    """What an output folder's manifest records besides its files (not the version: importlib.metadata costs
    ~30 ms of start-up; metrics.json and study.toml say what was run)."""
    return {"tool": "hsv-casadi", "command": command, **extra}


def cmd_trim_map(args) -> int:
    from trim.trim_map import plot_trim_map, trim_map
    from hsv_casadi.core.progress import text_progress
    params, aero, _ = vehicle_from_args(args)
    check_grid_size(args.nV, args.nh, args.allow_large)
    for lo, hi in ((args.V_min, args.h_min), (args.V_max, args.h_max)):
        check_flight_condition(lo, hi, math.radians(args.gamma_deg))
    with open_output(args.out, TRIM_MAP_FILES, args.force, "trim-map") as stage:
        V = np.linspace(args.V_min, args.V_max, args.nV)
        h = np.linspace(args.h_min, args.h_max, args.nh)
        tmap = trim_map(V, h, math.radians(args.gamma_deg), args.kappa, params=params, aero=aero,
                        progress=None if args.quiet else text_progress("trim map"))
        paths = tmap.save(stage.path)
        paths["png"] = plot_trim_map(tmap, stage.path)
        stage.commit(_manifest("trim-map"))
    paths = {k: stage.final(v) for k, v in paths.items()}
    summary = {**tmap.summary(), "files": {k: str(v) for k, v in paths.items()}}
    if args.json:
        print(json.dumps(summary))
    else:
        counts = ", ".join(f"{k}: {v}" for k, v in summary["status_counts"].items() if v)
        print(f"{summary['points']} points ({counts})")
        for p in paths.values():
            print(f"wrote {p}")
    return 0


def cmd_simulate(args) -> int:
    from sims.scenarios import save_results, simulate_scenario

    if args.seed is not None:
        check_seed(args.seed)
    if args.substeps is not None and not (SUBSTEPS_RANGE[0] <= args.substeps <= SUBSTEPS_RANGE[1]):
        raise UsageError(f"--substeps must be in [{SUBSTEPS_RANGE[0]}, {SUBSTEPS_RANGE[1]}], got {args.substeps}")
    check_duration_flag(args.duration)
    study = study_from_args(args)
    scenario, options = study.scenario, study.options
    settings = options.controller
    check_run_size(scenario.duration, settings.dt, options.substeps, args.allow_long)
    check_sampling(scenario.duration, settings.dt, options.log_interval)
    delay = {"input_delay": args.input_delay} if args.input_delay else {}  # none: the simulate call as before
    if delay:  # refused in one line before any work
        import_module("hsv_casadi.control.input_delay").delay_periods(args.input_delay, settings.dt)
    names = list(SIMULATE_FILES) + ([] if args.no_plots else [f"{n}.png" for n in SIMULATE_FIGURES])
    names += extra_output_names(args)  # histories.nc (--format netcdf), report.html (--report): checked first
    with open_output(args.out if args.out is not None else f"results/{scenario.name}", names, args.force,
                     "simulate") as stage:
        from trim import memoized_trim
        if options.backend == "compiled":
            from hsv_casadi.core.codegen import check_cache_folder
            check_cache_folder()
        for schedule in scenario.runs:  # a vehicle that cannot trim is refused here, in one line, before any work
            memoized_trim(scenario.reference.V0, scenario.altitude, scenario.reference.gamma0, schedule.initial,
                          params=options.params, aero=options.aero)
        which = ("nominal" if options.nominal else f"corner {options.uncertainty_corner}"
                 if options.uncertainty_corner is not None else f"seed {options.seed}")
        print(f"hsv simulate: {scenario.name} ({scenario.description}), {which}, dt = {settings.dt:g} s, controller "
              f"{options.controller_kind}, allocator {settings.allocator}, backend: {options.backend} "
              f"({DESCRIPTIONS[options.backend]})", file=sys.stderr)
        result = simulate_scenario(scenario, options, progress=not args.quiet, **delay)
        paths = save_results(result, stage.path, study_text=study.to_toml())
        if not args.no_plots:
            from sims.plots import plot_scenario
            paths.update(plot_scenario(result, stage.path))
        paths.update(write_extra_outputs(args, stage.path))
        stage.commit(_manifest("simulate", scenario=scenario.name, **{k + "_s": v for k, v in delay.items()}))
    paths = {k: stage.final(v) for k, v in paths.items()}
    diverged = sum(m["status"] != "ok" for m in result.metrics)
    if diverged:
        print(f"hsv simulate: {diverged} of {len(result.metrics)} runs diverged (exit code 1)", file=sys.stderr)
    if args.json:
        print(json.dumps(result.to_json()))
        return EXIT_CHECK_FAILED if diverged else EXIT_OK
    print(f"backend: {options.backend} ({DESCRIPTIONS[options.backend]})")
    head = f"  {'run':<36} {'max|V-Vr| m/s':>14} {'max|g-gr| deg':>14} {'% of step':>9} {'rms V':>8} " \
           f"{'rms g deg':>10} {'sat (thr/elev/noz)':>19} {'wall s':>7}"
    print(head)
    for m in result.metrics:
        sat = f"{m['saturated_throttle_samples']}/{m['saturated_elevator_samples']}/{m['saturated_nozzle_samples']}"
        print(f"  {m['label']:<36} {m['max_abs_V_error_mps']:>14.4g} {m['max_abs_gamma_error_deg']:>14.4g} "
              f"{m['gamma_error_pct_of_step']:>9.3g} {m['rms_V_error_mps']:>8.3g} {m['rms_gamma_error_deg']:>10.3g} "
              f"{sat:>19} {m['wall_time_s']:>7.2f}")
    from sims.step_metrics import summary_lines  # noqa: PLC0415
    for line in summary_lines(result.metrics):
        print(line)
    for m in result.metrics:
        if m["status"] != "ok":
            print(f"  DIVERGED ({m['label']}): {m['diverged']}")
    for p in paths.values():
        print(f"wrote {p}")
    return EXIT_CHECK_FAILED if diverged else EXIT_OK


#: ``hsv l1-check`` flags that a controller's check takes as keyword arguments: (flag, args attribute).
CHECK_FLAGS = (("--L-chi", "L_chi"), ("--V-min", "V_min"), ("--V-max", "V_max"), ("--h-min", "h_min"),
               ("--h-max", "h_max"), ("--grid", "grid"), ("--corners", "corners"), ("--plot", "plot"))


def cmd_l1_check(args) -> int:
    import inspect

    study = study_from_args(args)
    kind = study.options.controller_kind
    check = controller_entry(kind).check_function()
    if check is None:
        raise UsageError(f"--controller {kind}: this controller has no L1 check of its own (controllers with one: "
                         f"{', '.join(n for n in controller_names() if controller_entry(n).check)})")
    accepted = inspect.signature(check).parameters
    given = {attr: getattr(args, attr) for _, attr in CHECK_FLAGS if getattr(args, attr) is not None}
    foreign = [flag for flag, attr in CHECK_FLAGS if attr in given and attr not in accepted]
    if foreign:
        raise UsageError(f"{', '.join(foreign)}: not a setting of the {kind} controller's check (it takes "
                         f"{', '.join(f for f, a in CHECK_FLAGS if a in accepted) or 'no flags'})")
    o = study.options
    context = {"settings": o.controller, "params": o.params, "aero": o.aero, "kind_settings": o.kind_settings}
    result = check(**given, **{k: v for k, v in context.items() if k in accepted})
    if args.json:
        print(json.dumps(result["document"]))
    else:
        print("\n".join(result["lines"]))
    return EXIT_OK if result["passed"] else EXIT_CHECK_FAILED


def _print_export_report(report, out) -> None:
    """Exactly what an export did to its folder (written, removed, left alone)."""
    for f in report.written:
        print(f"wrote {f}")
    for f in report.removed:
        print(f"removed {f} (written by an earlier export, no longer part of it)")
    if report.kept:
        print(f"left {len(report.kept)} other file(s) in {out} untouched")


def cmd_export_c(args) -> int:
    from hsv_casadi.export import export_c
    study = study_from_args(args)
    o = study.options
    report = export_c(args.out, settings=o.controller, params=o.params, aero=o.aero, force=args.force,
                      controller=o.controller_kind, kind_settings=o.kind_settings, scenario=study.scenario,
                      study_text=study.to_toml(), parameters=o.uncertainty.parameters)
    _print_export_report(report, args.out)
    print(f"build: make -C {args.out}  (or cmake -S {args.out} -B {args.out}/build)")
    return 0


def cmd_export_fmu(args) -> int:
    from hsv_casadi.export.fmu import export_fmus, fmpy_command

    if args.seed is not None:
        check_seed(args.seed)
    check_duration_flag(args.duration)
    study = study_from_args(args)
    scenario, options = study.scenario, study.options
    report = export_fmus(args.out, scenario, options, force=args.force, study_text=study.to_toml())
    _print_export_report(report, args.out)
    print(f"run: {fmpy_command(args.out, scenario)}")
    return 0


def cmd_bench(args) -> int:
    from hsv_casadi.bench.benchmark import print_report, run_benchmark, save_report
    check_count("repeats", args.repeats, 1, MAX_BENCH_REPEATS)
    check_count("campaign-runs", args.campaign_runs, 0, MAX_BENCH_CAMPAIGN_RUNS)
    check_count("campaign-workers", args.campaign_workers, 1, 1024)
    check_count("python-reference-s", args.python_reference_s, 0, 800)
    check_count("acceptance-rounds", args.acceptance_rounds, 0, 20)
    check_output_file(args.out)
    report = run_benchmark(repeats=args.repeats, process=not args.no_process, campaign_runs=args.campaign_runs,
                           campaign_workers=args.campaign_workers, python_reference_s=args.python_reference_s,
                           callgrind=not args.no_callgrind, acceptance_rounds=args.acceptance_rounds)
    print_report(report)
    print(f"wrote {save_report(report, args.out)}")
    return 0


def cmd_compare_allocation(args) -> int:
    from sims.compare_allocation import run_comparison
    if not 0 < args.elevator_limit_deg <= 20:
        raise UsageError(f"--elevator-limit-deg must be in (0, 20] deg, got {args.elevator_limit_deg:g}")
    check_duration_flag(args.duration)
    check_seed(args.seed)
    # The study supplies references, vehicle and controller settings; the comparison sets the rest.
    study = study_from_args(argparse.Namespace(study=args.study, controller=args.controller))
    duration = study.scenario.duration if args.duration is None else args.duration
    check_run_size(duration, study.options.controller.dt, study.options.substeps, args.allow_long)
    check_sampling(duration, study.options.controller.dt, study.options.log_interval)
    with open_output(args.out, COMPARE_FILES, args.force, "compare-allocation") as stage:
        res = run_comparison(stage.path, args.elevator_limit_deg, args.seed, duration, progress=not args.quiet,
                             controller=study.options.controller_kind, base_scenario=study.scenario,
                             base_options=study.options)
        stage.commit(_manifest("compare-allocation"))
    res["paths"] = {k: stage.final(v) for k, v in res["paths"].items()}
    doc = res["document"]
    if args.json:
        print(json.dumps(doc))
        return 0
    print(f"Closed loop: {doc['description']}, seed {doc['seed']}")
    print(f"  {'allocator':<12} {'status':<9} {'max|V-Vr|':>10} {'rms V':>8} {'max|g-gr|':>10} {'rms g':>8} "
          f"{'max|dM err|':>12} {'rms dM err':>11} {'elev sat s':>10} {'noz sat s':>9}")
    for m in doc["runs"]:
        print(f"  {m['allocator']:<12} {m['status']:<9} {m['max_abs_V_error_mps']:>10.4g} {m['rms_V_error_mps']:>8.3g} "
              f"{m['max_abs_gamma_error_deg']:>10.4g} {m['rms_gamma_error_deg']:>8.3g} "
              f"{m['max_abs_moment_error_Nm']:>12.4g} {m['rms_moment_error_Nm']:>11.4g} "
              f"{m['saturated_elevator_time_s']:>10.1f} {m['saturated_nozzle_time_s']:>9.1f}")
        if m["status"] != "ok":
            print(f"    {m['diverged']}")
    chk = doc["runs"][1]["osqp_cross_check"]
    print(f"  OSQP on the QP run's {chk['problems']} recorded problems: max |d delta_e| = "
          f"{chk['max_abs_delta_e_difference_rad']:.2e} rad, max |d phi| = {chk['max_abs_phi_difference_rad']:.2e} rad, "
          f"{chk['osqp_fallbacks']} fallbacks")
    print("Open loop (kappa = 0.3): share of the reachable demand each allocator meets")
    for c in doc["open_loop_summary"]:
        print(f"  h = {c['altitude_m'] / 1e3:4.0f} km, q_bar = {c['dynamic_pressure_Pa'] / 1e3:6.1f} kPa: closed form "
              f"{100 * c['reachable_fraction_closed_form']:5.1f} %, QP {100 * c['reachable_fraction_qp']:5.1f} %")
    for p in res["paths"].values():
        print(f"wrote {p}")
    return 0


class _VersionAction(argparse.Action):
    """``--version``: argparse's version action, reading the version only when asked (importlib.metadata
    costs ~30 ms of every command's start-up)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS,
                 help="show program's version number and exit"):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"hsv-casadi {hsv_casadi.__version__}")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="hsv", description="Winged-cone hypersonic vehicle: trim, linearization "
                            "and flight-control design on CasADi.", epilog="Exit codes: 0 success, 1 the command ran "
                            "and its check failed (L1 condition (18), a diverged run), 2 bad input or environment, "
                            "3 internal error, 130 interrupted.")
    parser.add_argument("--debug", action="store_true", help="show the full traceback of an internal error")
    parser.add_argument("--version", action=_VersionAction)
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
    p.add_argument("--allow-large", action="store_true", help="allow more than 40,000 grid points")
    add_force_flag(p)
    p.add_argument("--gamma-deg", type=float, default=0.0, help="flight-path angle, deg (default 0)")
    p.add_argument("--kappa", type=float, default=0.0, help="nozzle share, [0, 1] (default 0)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    add_vehicle_study_flag(p)
    add_vehicle_flags(p)
    p.set_defaults(func=cmd_trim_map)

    p = sub.add_parser("simulate", help="fly a study: the paper's Section 4 studies or your own study file",
                       description="Fly every run of a study. Flags given override the study's values.")
    add_study_flags(p)
    p.add_argument("--seed", type=int, help="seed of the Table 1 uncertainty realization (default: the study's, 1)")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--nominal", action="store_true", help="all uncertainty multipliers at 1")
    which.add_argument("--corner", type=int, metavar="K", help=f"constant Table 1 corner K in [0, 2^n - 1] = "
                       f"[0, {n_corners(PAPER_PARAMETERS) - 1}] (n = {len(PAPER_PARAMETERS)} multipliers of the paper's "
                       "set; a study's own set has its own n) instead of the "
                       "random process (order of itertools.product over the bounds, first multiplier slowest)")
    add_choice(p, "--allocator", ALLOCATORS, from_study=True)
    add_run_flags(p)
    p.add_argument("--duration", type=float, help="simulated time, s (default: the study's; the paper's 800 s)")
    p.add_argument("--dt", type=float, help="controller period and integration step, s (default: the study's, 1e-3)")
    p.add_argument("--substeps", type=int, help="RK4 steps of the plant per controller period, [1, 100] "
                   "(default: the study's, 1)")
    p.add_argument("--allow-long", action="store_true",
                   help="allow runs above 2e7 integration steps (duration / dt x substeps)")
    p.add_argument("--input-delay", type=float, default=0.0, metavar="SECONDS", help="delay on the commands, whole periods")
    add_choice(p, "--norm", NORMS, from_study=True)
    add_choice(p, "--velocity-reference", VELOCITY_REFERENCES, from_study=True)
    add_choice(p, "--adaptation-input", ADAPTATION_INPUTS, from_study=True)
    add_choice(p, "--backend", BACKENDS, from_study=True)
    p.add_argument("--out", metavar="DIR", help="output folder (default results/NAME, NAME the study's scenario name)")
    add_force_flag(p)
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print metrics.json to stdout")
    add_vehicle_flags(p)
    add_result_flags(p)  # --format, --report
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("export-c", help="write plant, controller and allocator as a standalone C99 library")
    add_export_folder_flags(p)
    add_study_flags(p, "vehicle, aero, controller settings and the example's flight")
    add_choice(p, "--controller", exportable_controller_names(), from_study=True)
    add_vehicle_flags(p)
    p.set_defaults(func=cmd_export_c)

    p = sub.add_parser("export-fmu", help="write plant, controller and closed loop as FMI 2.0 co-simulation FMUs")
    add_export_folder_flags(p)
    add_study_flags(p, "initial trim, command file, stop time, vehicle and controller")
    p.add_argument("--nominal", action="store_true", help="all uncertainty multipliers at 1 in the command file")
    p.add_argument("--seed", type=int, help="seed of the multipliers in the command file (default: the study's, 1)")
    add_choice(p, "--controller", controller_names(), from_study=True)
    p.add_argument("--duration", type=float, help="length of the command file and stop time, s (default: the "
                   "scenario's 800 s)")
    add_vehicle_flags(p)
    p.set_defaults(func=cmd_export_fmu)

    p = sub.add_parser("bench", help="time the paper-case2 closed loop on each backend")
    p.add_argument("--repeats", type=int, default=3, help="timed runs per configuration (default 3)")
    p.add_argument("--no-process", action="store_true", help="skip the whole-process timing of hsv simulate")
    p.add_argument("--campaign-runs", type=int, default=0, metavar="N",
                   help="also time an N-run Monte Carlo campaign and extrapolate to 1000 runs (default: skip)")
    p.add_argument("--campaign-workers", type=int, default=2, metavar="N", help="workers of that campaign (default 2)")
    p.add_argument("--python-reference-s", type=float, default=2.0, metavar="S",
                   help="simulated seconds of the three plain-loop references (hand-written NumPy; the step's "
                        "operation list on NumPy scalars and on Python floats), scaled to 800 s (default 2; 0 skips)")
    p.add_argument("--no-callgrind", action="store_true", help="skip the valgrind instruction count")
    p.add_argument("--acceptance-rounds", type=int, default=0, metavar="K",
                   help="also measure the acceptance speed-up ratios interleaved (reference, target, reference) in K "
                        "rounds, with the campaign if --campaign-runs > 0 (default 0: skip)")
    p.add_argument("--out", default="results/bench.json", metavar="FILE", help="JSON report")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("compare-allocation", help="closed-form kappa split vs constrained QP, open and closed loop")
    p.add_argument("--out", default="results/compare-allocation", metavar="DIR", help="output folder")
    add_force_flag(p)
    p.add_argument("--elevator-limit-deg", type=float, default=0.5,
                   help="thermally reduced elevator limit, deg (default 0.5)")
    p.add_argument("--seed", type=int, default=1, help="uncertainty seed of both closed-loop runs (default 1)")
    p.add_argument("--duration", type=float, help="closed-loop simulated time, s (default: the study's, 800)")
    p.add_argument("--allow-long", action="store_true", help="allow runs above 2e7 integration steps")
    p.add_argument("--study", metavar="FILE", help="the study whose references, vehicle and controller settings "
                   "the comparison starts from (default paper-case2)")
    add_choice(p, "--controller", controller_names(), from_study=True)
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--json", action="store_true", help="print comparison.json to stdout")
    p.set_defaults(func=cmd_compare_allocation)

    p = sub.add_parser("l1-check", help="check a controller's L1 condition (18) (and, for l1-scheduled, its "
                       "projection bounds and closed loop over a V-h grid)")
    p.add_argument("--L-chi", type=float, help="l1: L_chi to check (default: the chi_hat projection bound)")
    add_study_flags(p, "the controller checked (its kind, settings and vehicle)")
    p.add_argument("--controller", choices=controller_names(), default=None,
                   help="the controller whose own check runs (its registry entry names it): l1: the pitch loop's "
                        "(18) (default); l1-scheduled: (18) of the pitch and flight-path loops, the projection "
                        "bounds and the stability of the sampled closed loop of every loop at every trim of a V-h "
                        "grid; a controller without a check is refused (exit 2); "
                        "exit 1 if the check fails")
    add_grid_flags(p, "l1-scheduled V-h grid")
    p.add_argument("--grid", metavar="TRIM_MAP", help="l1-scheduled: check the trimmable points of a trim map "
                   "(trim_map.json of hsv trim-map, or its folder) instead of the V-h grid of --V-min/--V-max/--h-min/--h-max, "
                   "with every Table 1 corner (here --grid takes a file; hsv margins --grid is a switch over the "
                   "V-h grid)")
    p.add_argument("--corners", action="store_true", default=None, help="l1-scheduled: also check every Table 1 "
                   "corner (the uncertain vehicle trimmed at it) at every point of the V-h grid")
    p.add_argument("--plot", metavar="FILE.png", help="l1-scheduled: also draw the scheduled quantities over q_bar")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_l1_check)

    add_margins_parser(sub)
    add_montecarlo_parser(sub)
    add_report_parser(sub)
    add_study_parser(sub)
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the ``hsv`` command line (``argv`` defaults to ``sys.argv[1:]``); return the exit code.

    Every failure goes through one boundary (:mod:`hsv_casadi.cli.boundary`): bad input or
    environment is one line on stderr and exit 2; a failed check (the L1 condition, a diverged run)
    exits 1; Ctrl-C exits 130; an internal error is one line, its traceback written to a file.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    _printable_on_any_console()
    parser = build_parser()

    def parse():
        args = parser.parse_args(argv)
        args.command_line = ["hsv", *argv]  # as typed: what a resume hint repeats
        return args

    return run_guarded(parse, debug="--debug" in argv)


def _printable_on_any_console() -> None:
    """A console that cannot encode a character (``PYTHONIOENCODING=ascii``, an old locale) shows it as
    ``\\uXXXX`` instead of losing the whole output to an encoding error (γ, δ, κ are in the tables)."""
    for stream in (sys.stdout, sys.stderr):
        reconfigure = getattr(stream, "reconfigure", None)
        if reconfigure is not None and getattr(stream, "errors", None) == "strict":
            try:
                reconfigure(errors="backslashreplace")
            except (ValueError, OSError):  # a closed or detached stream: nothing to print on
                pass


def entry() -> None:
    """The ``hsv`` script and ``python -m hsv_casadi``: :func:`main`, then exit with its code.

    The interpreter's finalization (freeing every module's objects, CasADi's graphs among them)
    takes 60-90 ms of a 0.5-s ``hsv simulate``.  When the command has returned and nothing is left
    that finalization would serve - no thread but this one, no ``atexit`` handler (``weakref.finalize``,
    ``multiprocessing``, ``logging`` and thread pools all register one), every file closed by the
    command - the process ends with ``os._exit`` after flushing stdout and stderr; otherwise it
    exits normally.  :func:`main` itself always returns (for tests and callers).
    """
    code = main()
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except (OSError, ValueError):  # a closed pipe or stream: nothing more can be said on it
        pass
    if _nothing_left_to_finalize():
        os._exit(code)
    sys.exit(code)


def _nothing_left_to_finalize() -> bool:
    import atexit  # noqa: PLC0415 - the exit path only
    import threading  # noqa: PLC0415
    count = getattr(atexit, "_ncallbacks", None)  # CPython; elsewhere always exit normally
    return (count is not None and count() == 0 and threading.active_count() == 1
            and not getattr(threading, "_threading_atexits", ()))
