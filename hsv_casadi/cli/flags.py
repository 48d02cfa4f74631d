"""Flags shared by several commands, defined once."""
from __future__ import annotations

import argparse

from hsv_casadi.core.options import DESCRIPTIONS


def add_choice(p: argparse.ArgumentParser, flag: str, choices: tuple[str, ...]) -> None:
    """A choice flag whose values, default (the first) and help come from :mod:`hsv_casadi.core.options`."""
    p.add_argument(flag, choices=choices, default=choices[0],
                   help="; ".join(f"{c}: {DESCRIPTIONS[c]}" + (" (default)" if i == 0 else "") for i, c in enumerate(choices)))


def add_vehicle_flags(p: argparse.ArgumentParser) -> None:
    """``--set NAME=VALUE`` (repeatable): override a ``VehicleParams`` field, parsed by ``parse_assignments``."""
    p.add_argument("--set", metavar="NAME=VALUE", action="append", default=[],
                   help="override a vehicle parameter (SI units) by its field name, e.g. --set nozzle_arm=20")


def add_export_folder_flags(p: argparse.ArgumentParser) -> None:
    """``--out DIR`` and ``--force`` of the export commands (folder rules: :mod:`hsv_casadi.core.output_folder`)."""
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder: new, empty, or an earlier export (it holds hsv-export.json)")
    p.add_argument("--force", action="store_true",
                   help="also write into a non-empty folder that is not an export, and replace edited files of "
                        "an earlier export; files hsv did not write are never overwritten")
