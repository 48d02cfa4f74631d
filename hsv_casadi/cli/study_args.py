"""The study a command runs: ``--study FILE`` / ``--scenario NAME|FILE``, then the command's flags on top.

A flag overrides the file only when it is given: every flag that a study also sets defaults to
None here, and the defaults themselves are the dataclasses' (one place each).  The shipped study
names are listed from the package's data folder without importing ``sims`` (start-up time).
"""
from __future__ import annotations

import argparse
import dataclasses
import importlib.util
from pathlib import Path

from hsv_casadi.core.errors import UsageError
from hsv_casadi.core.params import split_assignments
from hsv_casadi.core.validation import SamplingError

#: The study every command runs when none is named (sims.study.DEFAULT_STUDY; a test keeps them equal).
DEFAULT_STUDY = "paper-case2"

#: Flags that set one key of a study section: (args attribute, section, key).
SECTION_FLAGS = (
    ("controller", "controller", "kind"),
    ("allocator", "controller", "allocator"),
    ("norm", "controller", "norm"),
    ("velocity_reference", "controller", "velocity_reference"),
    ("adaptation_input", "controller", "adaptation_input"),
    ("dt", "controller", "dt"),
    ("start", "simulation", "start"),
    ("substeps", "simulation", "substeps"),
    ("backend", "simulation", "backend"),
    ("duration", "scenario", "duration"),
)


def shipped_study_names() -> tuple[str, ...]:
    """Names of the shipped study files (``sims/studies/*.toml``), found without importing ``sims``."""
    spec = importlib.util.find_spec("sims")
    folder = Path(next(iter(spec.submodule_search_locations))) / "studies"
    return tuple(sorted(p.stem for p in folder.glob("*.toml")))


def add_study_flags(p: argparse.ArgumentParser, what: str = "the study to run") -> None:
    """``--study FILE`` and ``--scenario NAME|FILE`` (the same thing; one of them at most)."""
    names = ", ".join(shipped_study_names())
    p.add_argument("--study", metavar="FILE", help=f"{what}: a study file (TOML; `hsv study init` writes one); "
                   "the flags given override it")
    p.add_argument("--scenario", metavar="NAME|FILE", help=f"a shipped study ({names}; default {DEFAULT_STUDY}) "
                   "or a study file")


def add_vehicle_study_flag(p: argparse.ArgumentParser) -> None:
    """``--study FILE`` of the commands that only trim: the study's vehicle and aero (:func:`vehicle_from_args`)."""
    p.add_argument("--study", metavar="FILE", help="take the vehicle and aero constants of this study file "
                   "(--set overrides them)")


def study_from_args(args: argparse.Namespace):
    """The :class:`sims.study.Study` of ``--study``/``--scenario`` with the given flags applied.

    Raises
    ------
    UsageError
        ``--study`` and ``--scenario`` both given.
    sims.study.StudyFileError
        The file or a flag's value is not valid (one line naming the key, the value and the range).
    """
    from sims.study import Study, resolve_study  # noqa: PLC0415 - the simulation stack, for the commands that fly

    study_path, scenario = getattr(args, "study", None), getattr(args, "scenario", None)
    if study_path is not None and scenario is not None:
        raise UsageError("--study and --scenario name the same thing; give one of them")
    if study_path is not None:
        study = Study.load(study_path)
    else:
        study = resolve_study(scenario or DEFAULT_STUDY)
    return apply_flags(study, args)


def apply_flags(study, args: argparse.Namespace):
    """``study`` with the flags of ``args`` that were given (not None) applied on top."""
    from .flags import parse_timescale  # noqa: PLC0415 - sibling, imported with the command
    document: dict = {}
    timescale = parse_timescale(getattr(args, "uncertainty_timescale", None))
    if timescale is not None:
        document["uncertainty"] = {"correlation_time": timescale}
    for attribute, section, key in SECTION_FLAGS:
        value = getattr(args, attribute, None)
        if value is not None:
            document.setdefault(section, {})[key] = value
    vehicle, aero = split_assignments(getattr(args, "set", None))
    if vehicle:
        document["vehicle"] = vehicle
    if aero:
        document["aero"] = aero
    if document:
        try:
            study = study.overlay(document, "command line")
        except SamplingError as err:  # name the flags that made the run's sampling inexact
            given = [f"--{n} {getattr(args, n):g}" for n in ("duration", "dt") if getattr(args, n, None) is not None]
            if not given:
                raise
            raise UsageError(f"{' with '.join(given)}: {str(err).removeprefix('command line: ')}") from None
    # The choice of realization: the flag given wins over the file's whole choice.
    options = study.options
    if getattr(args, "nominal", False):
        options = dataclasses.replace(options, nominal=True, uncertainty_corner=None)
    elif getattr(args, "corner", None) is not None:
        options = dataclasses.replace(options, nominal=False, uncertainty_corner=args.corner)
    elif getattr(args, "seed", None) is not None:
        options = dataclasses.replace(options, nominal=False, uncertainty_corner=None, seed=args.seed)
    return dataclasses.replace(study, options=options) if options is not study.options else study


def vehicle_from_args(args: argparse.Namespace):
    """``(VehicleParams, AeroCoefficients, uncertain parameter names)`` of the study named by ``--study``
    (default: the paper's) with ``--set`` applied; the commands that only trim read no more of a study."""
    if getattr(args, "study", None) is None:
        from hsv_casadi.core.params import parse_assignments  # noqa: PLC0415
        from hsv_casadi.core.uncertain import PAPER_PARAMETERS  # noqa: PLC0415
        return (*parse_assignments(args.set), PAPER_PARAMETERS)
    study = study_from_args(argparse.Namespace(study=args.study, set=args.set))
    o = study.options
    return o.params, o.aero, o.uncertainty.parameters
