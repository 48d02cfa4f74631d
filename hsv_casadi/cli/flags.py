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
