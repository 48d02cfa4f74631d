"""``hsv report`` and the result flags of ``hsv simulate`` (``--format netcdf``, ``--report``).

The page itself is :mod:`sims.report`; the labelled files :mod:`sims.results`.  Bad input (a folder
holding no results, a truncated or foreign campaign file, an output that cannot be written) is one
line and exit 2 through the command line's error boundary.
"""
from __future__ import annotations

import argparse
from pathlib import Path

FORMATS = ("npz", "netcdf")


def add_result_flags(p: argparse.ArgumentParser) -> None:
    """``--format`` and ``--report`` of ``hsv simulate``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The simulate parser.
    """
    p.add_argument("--format", choices=FORMATS, default="npz",
                   help="npz (default): the NumPy/JSON/CSV files; netcdf: also histories.nc, the labelled histories "
                        "(units, long names, the study; needs the analysis extra: pip install -e '.[analysis]')")
    p.add_argument("--report", action="store_true", help="also write report.html (as hsv report) at the end")


def extra_output_names(args) -> list:
    """The files ``--format netcdf`` / ``--report`` add to the output folder (checked before any work).

    A missing analysis extra for ``--format netcdf`` is refused here, before the flight.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed ``hsv simulate`` arguments.
    """
    names = []
    if getattr(args, "format", "npz") == "netcdf":
        from sims.results import NETCDF_FILE, _require
        _require("xarray", "h5netcdf", "h5py")
        names.append(NETCDF_FILE)
    if getattr(args, "report", False):
        names.append("report.html")
    return names


def write_extra_outputs(args, folder) -> dict:
    """Write ``histories.nc`` and ``report.html`` into the staging ``folder`` as asked; return their paths.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed ``hsv simulate`` arguments.
    folder : path
        The staging folder holding the run's files.
    """
    paths = {}
    if getattr(args, "format", "npz") == "netcdf":
        from sims.results import write_netcdf
        paths["netcdf"] = write_netcdf(folder)
    if getattr(args, "report", False):
        from sims.report import write_report
        paths["report"] = write_report(folder)
    return paths


def add_report_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``report`` subcommand; return its parser.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        From ``parser.add_subparsers()``.
    """
    p = subparsers.add_parser("report", help="one self-contained HTML page of a run or a campaign folder",
                              description="Write one self-contained HTML file (figures inline as SVG, no network) "
                              "of a run folder (hsv simulate) or a campaign folder (hsv montecarlo): the study, "
                              "versions and host, the summary, the figures, the worst and the failed runs.")
    p.add_argument("results_dir", metavar="RESULTS_DIR", help="a run or campaign folder (or a campaign.npz)")
    p.add_argument("--out", metavar="FILE", help="the HTML file (default RESULTS_DIR/report.html)")
    p.set_defaults(func=cmd_report)
    return p


def cmd_report(args) -> int:
    """Run ``hsv report``; return the exit code.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.
    """
    from sims.report import write_report

    path = write_report(args.results_dir, args.out)
    print(f"wrote {path} ({Path(path).stat().st_size / 1e3:.0f} kB)")
    return 0
