"""``hsv montecarlo``: the command-line glue of :mod:`sims.campaign` (flags, checks, printing, exit codes).

Exit codes: 0 every run passed, 1 the campaign ran (or loaded) but some runs failed (diverged,
invalid record, or above a ``--max-...`` threshold), 2 bad input, 130 interrupted (runs saved).
"""
from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
from pathlib import Path

from hsv_casadi.core.errors import UsageError
from hsv_casadi.core.options import ALLOCATORS, BACKENDS, EXECUTORS
from hsv_casadi.core.params import VehicleParams, parse_assignments, split_assignments
from hsv_casadi.core.uncertain import PAPER_PARAMETERS, n_corners
from hsv_casadi.core.validation import check_sampling

from .flags import add_choice, add_run_flags, add_vehicle_flags, parse_timescale
from .guards import check_duration_flag, check_run_size
from .study_args import DEFAULT_STUDY, add_study_flags, shipped_study_names, study_from_args

#: Threshold flags: (option, attribute, scalar name in sims.campaign.SCALARS).
THRESHOLD_FLAGS = (("--max-gamma-error-deg", "max_gamma_error_deg", "max_abs_gamma_error_deg"),
                   ("--max-V-error-mps", "max_V_error_mps", "max_abs_V_error_mps"))


def _parse_vehicle(pairs) -> tuple:
    """``--set`` pairs as sorted (name, value) vehicle overrides, checked like ``hsv simulate --set``."""
    params, _ = parse_assignments(pairs)
    default = VehicleParams()
    return tuple(sorted((f, getattr(params, f)) for f in vars(params) if getattr(params, f) != getattr(default, f)))


def _campaign_spec(args, mc):
    """The campaign of the command line: a study file (``--study``, or ``--scenario`` naming a file) with the
    flags applied, or a shipped study by name with the flags as the spec's overrides (its record names them)."""
    check_duration_flag(args.duration)
    shipped = args.study is None and (args.scenario is None or args.scenario in shipped_study_names())
    if shipped and not split_assignments(args.set)[1]:  # aero coefficients are study values
        return mc.CampaignSpec(scenario=args.scenario or DEFAULT_STUDY, runs=args.runs, seed=args.seed,
                               corners=args.corners, allocator=args.allocator, controller_kind=args.controller,
                               duration=args.duration, backend=args.backend, vehicle=_parse_vehicle(args.set),
                               start=args.start, uncertainty_timescale=parse_timescale(args.uncertainty_timescale))
    # --seed is the campaign's base seed here, not one realization's: the runs set their own.
    study = study_from_args(argparse.Namespace(**{**vars(args), "seed": None}))
    return mc.CampaignSpec(study=study, runs=args.runs, seed=args.seed, corners=args.corners)


def _thresholds(args) -> dict:
    th = {}
    for flag, attr, scalar in THRESHOLD_FLAGS:
        value = getattr(args, attr)
        if value is not None and not (math.isfinite(value) and value >= 0):
            raise UsageError(f"{flag} {value!r}: not a valid limit; valid range: a finite number >= 0")
        th[scalar] = value
    return th


def add_montecarlo_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``montecarlo`` subcommand to an ``argparse`` subparsers object; return its parser.

    The parser's default ``func`` is :func:`cmd_montecarlo`.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        From ``parser.add_subparsers()``.
    """
    p = subparsers.add_parser("montecarlo", help="Monte Carlo robustness campaign over the Table 1 uncertainty",
                              description="Run N seeded realizations of the Table 1 uncertainty (seeds S..S+N-1) and "
                              f"optionally the {n_corners(PAPER_PARAMETERS)} box corners; resume an interrupted "
                              "campaign by rerunning the command. "
                              "Exit code 0: every run passed; 1: some runs failed (diverged, invalid, or above a "
                              "threshold); 2: bad input.")
    add_study_flags(p, "the study every run flies (seed or corner set per run)")
    p.add_argument("--runs", type=int, default=100,
                   help="random realizations N (default 100; refused above sims.campaign.MAX_RUNS unless --allow-large)")
    p.add_argument("--allow-large", action="store_true", help="allow a campaign above the run-count ceiling")
    p.add_argument("--allow-long", action="store_true", help="allow runs above 2e7 integration steps each")
    p.add_argument("--seed", type=int, default=1, help="base seed S: realization i uses seed S+i (default 1)")
    p.add_argument("--corners", action="store_true", help=f"also run the 2^n constant corners of the uncertainty box "
                   f"({n_corners(PAPER_PARAMETERS)} for the paper's Table 1 set)")
    add_choice(p, "--allocator", ALLOCATORS, from_study=True)
    add_run_flags(p)  # --controller, --start, --uncertainty-timescale
    p.add_argument("--workers", type=int, help="worker processes of the local pool or local dask cluster "
                   "(default: CPU count; 1 = in-process)")
    add_choice(p, "--executor", EXECUTORS)
    p.add_argument("--scheduler", metavar="ADDRESS", help="dask scheduler address tcp://host:port or host:port "
                   "(--executor dask; default: start a local cluster)")
    p.add_argument("--batch", type=int, metavar="N", help="runs per executor task (default: about four tasks "
                   "per worker, at most 16); the campaign file is the same for any value")
    p.add_argument("--duration", type=float, help="simulated time per run, s (default: the scenario's)")
    add_choice(p, "--backend", BACKENDS, from_study=True)
    add_vehicle_flags(p)
    p.add_argument("--max-gamma-error-deg", type=float, metavar="X",
                   help="mark runs with max |γ−γ_r| > X deg as failing (X finite, >= 0)")
    p.add_argument("--max-V-error-mps", type=float, metavar="X",
                   help="mark runs with max |V−V_r| > X m/s as failing (X finite, >= 0)")
    p.add_argument("--out", metavar="DIR", help="campaign folder (default results/montecarlo-SCENARIO; "
                   "with --load: the file's folder)")
    p.add_argument("--load", metavar="FILE", help="reload a campaign.npz: print its summary and redraw the figures")
    p.add_argument("--table", action="store_true", help="with --load: also write the campaign table (runs.csv, "
                   "runs.schema.json, runs.parquet with the analysis extra) into the file's folder or --out "
                   "(a campaign run always writes it)")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--report", action="store_true", help="also write report.html (as hsv report) into the folder")
    p.add_argument("--json", action="store_true", help="print the aggregate JSON instead of the summary")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_montecarlo)
    return p


def cmd_montecarlo(args) -> int:
    """Run ``hsv montecarlo`` from parsed ``args`` (see :func:`add_montecarlo_parser`); return the exit code.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.
    """
    # Imported when the command runs, for start-up time: the simulation stack (CasADi, SciPy) costs
    # seconds, and registering this parser must not charge them to every other subcommand.
    from sims import campaign as mc

    if args.load:
        campaign = mc.load_campaign(args.load)
        out = Path(args.out) if args.out is not None else campaign.path.parent
        if not args.no_plots or args.out is not None or args.table:
            mc.check_writable(args.out if args.out is not None else out, subfolder="")
        files = {"campaign": campaign.path}
        if args.table:  # the wall times of the campaign's own timing.json, beside the file
            files.update(mc.write_table(campaign, out, mc.read_timing(campaign.path.parent)))
    else:
        if args.table:
            raise UsageError("--table goes with --load (a campaign run always writes its table)")
        th = _thresholds(args)
        spec = _campaign_spec(args, mc)
        mc.check_run_count(spec, args.allow_large)
        run_options = spec.options("seed", spec.seed)
        check_run_size(spec.effective_duration, run_options.controller.dt, 1, args.allow_long)
        check_sampling(spec.effective_duration, run_options.controller.dt, run_options.log_interval)
        mc.check_executor(args.executor, args.workers, args.scheduler)
        if args.batch is not None and args.batch < 1:
            raise mc.CampaignError(f"--batch must be an integer >= 1, got {args.batch}")
        out = mc.check_writable(args.out if args.out is not None else f"results/montecarlo-{spec.scenario}")
        if spec.backend == "compiled":
            from hsv_casadi.core.codegen import check_cache_folder
            check_cache_folder()
        if not args.quiet:
            where = ("local pool" if args.executor == "local" else
                     f"dask {args.scheduler}" if args.scheduler else "local dask cluster")
            print(f"hsv montecarlo: {spec.n_runs} runs of {spec.scenario} into {out} ({where})", file=sys.stderr)
        try:
            outcome = mc.run_campaign(spec, out, executor=args.executor, workers=args.workers,
                                      scheduler=args.scheduler, thresholds=th, progress=not args.quiet, plots=False,
                                      allow_large=args.allow_large, batch=args.batch)
        except NotImplementedError as err:
            raise mc.CampaignError(str(err)) from None
        except (KeyboardInterrupt, mc.WorkerLostError) as err:
            done = sum(1 for rid in spec.run_ids() if mc.run_path(out, rid).exists())
            if sys.stderr.isatty():
                print(file=sys.stderr)  # end the progress bar's line
            what = "interrupted" if isinstance(err, KeyboardInterrupt) else f"error: {err}"
            print(f"hsv montecarlo: {what}; {done} of {spec.n_runs} runs saved in {out / 'runs'}; resume with: "
                  f"{_resume_command(args)}", file=sys.stderr)
            return 130 if isinstance(err, KeyboardInterrupt) else 2
        campaign = outcome.campaign
        files = {"campaign": outcome.path, "timing": outcome.timing_path, **outcome.table}
    if not args.no_plots:
        files.update(mc.plot_campaign(campaign, out))
    if args.report:
        from sims.report import write_report
        if args.load:
            mc.check_writable(out, subfolder="")
        files["report"] = write_report(campaign.path.parent, Path(out) / "report.html")
    if args.json:
        print(json.dumps({**campaign.aggregates, "files": {k: str(v) for k, v in files.items()}}))
    else:
        print(mc.format_summary(campaign))
        for p in files.values():
            print(f"wrote {p}" if not args.load or p != campaign.path else f"loaded {p}")
    return 1 if campaign.n_failed else 0


def _resume_command(args) -> str:
    """The command as typed (every run already saved is reused when it runs again), printable on any console."""
    from sims.campaign.aggregate import printable
    words = getattr(args, "command_line", None) or ["hsv", "montecarlo", "..."]
    return printable(shlex.join(words))
