"""Flags shared by several commands, defined once."""
from __future__ import annotations

import argparse
import math
from typing import Optional

from hsv_casadi.core.errors import UsageError
from hsv_casadi.core.options import STARTS, describe_choice
from hsv_casadi.core.registry import controller_names


def add_choice(p: argparse.ArgumentParser, flag: str, choices: tuple[str, ...], from_study: bool = False) -> None:
    """A choice flag whose values, default (the first) and help come from :mod:`hsv_casadi.core.options`.

    ``from_study``: the flag defaults to None and overrides the study's value only when given
    (:mod:`hsv_casadi.cli.study_args`); the study's own default is still the first choice.
    """
    p.add_argument(flag, choices=choices, default=None if from_study else choices[0],
                   help="; ".join(f"{c}: {describe_choice(c)}" + (" (default)" if i == 0 else "")
                                  for i, c in enumerate(choices)))


def add_vehicle_flags(p: argparse.ArgumentParser) -> None:
    """``--set NAME=VALUE`` (repeatable): override a vehicle or aero field, parsed by ``split_assignments``."""
    p.add_argument("--set", metavar="NAME=VALUE", action="append", default=[],
                   help="override a vehicle parameter or aerodynamic coefficient (SI units) by its field name, "
                        "e.g. --set nozzle_arm=20 --set lift_alpha=0.6")


def add_export_folder_flags(p: argparse.ArgumentParser) -> None:
    """``--out DIR`` and ``--force`` of the export commands (folder rules: :mod:`hsv_casadi.core.output_folder`)."""
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder: new, empty, or an earlier export (it holds hsv-export.json)")
    p.add_argument("--force", action="store_true",
                   help="also write into a non-empty folder that is not an export, and replace edited files of "
                        "an earlier export; files hsv did not write are never overwritten")


def add_force_flag(p: argparse.ArgumentParser) -> None:
    """``--force`` of a command writing an output folder (rules: :mod:`hsv_casadi.core.output_folder`)."""
    p.add_argument("--force", action="store_true",
                   help="also write into a non-empty folder that is not an hsv output, and replace edited files of "
                        "an earlier output; files hsv did not write are never overwritten")


def add_grid_flags(p: argparse.ArgumentParser, what: str) -> None:
    """``--V-min/--V-max/--h-min/--h-max``: corners of the envelope grid (defaults and steps: control/envelope_grid.py)."""
    from hsv_casadi.control.envelope_grid import (ENVELOPE_ALTITUDE_STEP, ENVELOPE_H_MAX, ENVELOPE_H_MIN,  # noqa: PLC0415
                                                  ENVELOPE_SPEED_STEP, ENVELOPE_V_MAX, ENVELOPE_V_MIN)

    for flag, side, default, unit, step in (
            ("--V-min", "lowest speed", ENVELOPE_V_MIN, "m/s", ENVELOPE_SPEED_STEP),
            ("--V-max", "highest speed", ENVELOPE_V_MAX, "m/s", ENVELOPE_SPEED_STEP),
            ("--h-min", "lowest altitude", ENVELOPE_H_MIN, "m", ENVELOPE_ALTITUDE_STEP),
            ("--h-max", "highest altitude", ENVELOPE_H_MAX, "m", ENVELOPE_ALTITUDE_STEP)):
        p.add_argument(flag, type=float, help=f"{what}: {side}, {unit} (default {default:g}; step {step:g} {unit}"
                       + ("; the throttle limit ends each column)" if flag == "--h-max" else ")"))


def add_run_flags(p: argparse.ArgumentParser, from_study: bool = True) -> None:
    """Flags of every command that flies the closed loop: the controller, the start and the uncertainty's time scale."""
    add_choice(p, "--controller", controller_names(), from_study)
    add_choice(p, "--start", STARTS, from_study)
    p.add_argument("--uncertainty-timescale", metavar="SECONDS|constant",
                   help="integral time scale of the Table 1 process, s in (0, 1e6], or 'constant' (default 10)")


def parse_timescale(text: Optional[str]) -> Optional[float]:
    """``--uncertainty-timescale``: seconds in (0, 1e6], or ``constant`` (math.inf); None keeps the default."""
    if text is None:
        return None
    if text.strip().lower() == "constant":
        return math.inf
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and 0 < value <= 1e6):
        raise UsageError(f"--uncertainty-timescale = {text!r} is not valid; give seconds in (0, 1e6] or 'constant'")
    return value
