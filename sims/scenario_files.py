"""Scenarios (a study's flight: kappa schedules, references, duration, altitude) and the shipped study files.

The paper's two studies are files of the package (``sims/studies/paper-case1.toml``,
``paper-case2.toml``); :data:`SCENARIOS` reads their ``[scenario]`` sections on first use, and
:func:`scenario_from_table` is the one reader of a ``[scenario]`` section (``sims.study`` reads
whole study files with it).

* ``paper-case1`` (Section 4.2): four constant allocation settings kappa = 0, 0.3, 0.6, 1 (the
  paper plots four settings without listing them; this choice spans elevator-only to
  nozzle-only).
* ``paper-case2`` (Section 4.3): kappa = 0.2, stepping by +0.6 at 280 s and -0.3 at 550 s.

Both start from the nominal trim (core/params.NOMINAL_SPEED, NOMINAL_ALTITUDE) and track the
Section 4.1 steps (the defaults of control.references.ReferenceScenario).
"""
from __future__ import annotations

import dataclasses
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from hsv_casadi.control.references import ReferenceScenario, step_sum
from hsv_casadi.core.errors import InputRangeError
from hsv_casadi.core.params import NOMINAL_ALTITUDE
from hsv_casadi.core.tables import StudyFileError, check_keys, construct, convert, overlay
from hsv_casadi.core.output_folder import check_path_text
from hsv_casadi.core.validation import ALTITUDE_RANGE, DURATION_RANGE, check_scalar

_SCENARIO_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10 (pyproject installs tomli there)
    import tomli as tomllib

#: Largest study file read, bytes (a study is a few kB; anything larger is not one).
MAX_STUDY_BYTES = 1 << 20
#: The plain fields of a ``[scenario]`` section (beside ``[scenario.reference]`` and ``[[scenario.runs]]``).
SCENARIO_FIELDS = ("name", "description", "duration", "altitude")


@dataclass(frozen=True)
class KappaSchedule:
    """Commanded nozzle share: ``initial``, plus ``step_sizes[i]`` from ``step_times[i]`` (s) on.

    The command is filtered by (36)-(37) inside the controller.
    """

    initial: float
    step_times: tuple = ()
    step_sizes: tuple = ()

    def __post_init__(self) -> None:
        if len(self.step_times) != len(self.step_sizes):
            raise InputRangeError("kappa step_times and step_sizes must have the same length")
        levels = np.cumsum((self.initial,) + tuple(self.step_sizes))
        if not np.all((levels >= 0) & (levels <= 1)):
            raise InputRangeError(f"kappa schedule levels {levels.tolist()} must stay in [0, 1]")

    def value(self, t) -> np.ndarray:
        """Commanded kappa at times ``t`` (s), vectorized."""
        return step_sum(t, self.initial, self.step_times, self.step_sizes)

    @property
    def label(self) -> str:
        if not self.step_times:
            return f"κ = {self.initial:g}"
        levels = np.cumsum((self.initial,) + tuple(self.step_sizes))
        return "κ: " + f"{levels[0]:g}" + "".join(f" → {lv:g} @{t:g} s" for lv, t in zip(levels[1:], self.step_times))


@dataclass(frozen=True)
class Scenario:
    """A simulation study: the runs (one per kappa schedule), duration and references."""

    name: str
    description: str
    runs: tuple
    duration: float = 800.0
    reference: ReferenceScenario = field(default_factory=ReferenceScenario)
    altitude: float = NOMINAL_ALTITUDE  # m

    def __post_init__(self) -> None:
        # The name names the default output folder (results/NAME) and the FMU command files.
        if not isinstance(self.name, str) or not _SCENARIO_NAME.fullmatch(self.name):
            raise InputRangeError(f"scenario name {self.name!r} is not valid: 1 to 64 letters, digits, '.', '_' or "
                                  "'-', starting with a letter or digit")
        if not isinstance(self.description, str):
            raise InputRangeError(f"scenario description must be text, got {self.description!r}")
        runs = tuple(self.runs) if isinstance(self.runs, (list, tuple)) else self.runs
        if not isinstance(runs, tuple) or not runs or not all(isinstance(r, KappaSchedule) for r in runs):
            raise InputRangeError("scenario runs must be one or more KappaSchedule (a kappa schedule per run)")
        object.__setattr__(self, "runs", runs)
        if not (isinstance(self.duration, (int, float)) and DURATION_RANGE[0] < self.duration <= DURATION_RANGE[1]):
            raise InputRangeError(f"scenario duration = {self.duration!r} s is outside the valid range "
                                  f"({DURATION_RANGE[0]:g}, {DURATION_RANGE[1]:g}] s")
        check_scalar("scenario altitude", self.altitude, *ALTITUDE_RANGE, "m")



def scenario_from_table(base: Scenario, body: Mapping, where: str) -> Scenario:
    """``base`` with the keys of a ``[scenario]`` section applied (unknown keys named with the nearest valid one)."""
    if not isinstance(body, dict):
        raise StudyFileError(f"{where}: expected a section [scenario]")
    check_keys(body, SCENARIO_FIELDS + ("reference", "runs"), where)
    changes = {k: convert(getattr(base, k), v, f"{where} {k}") for k, v in body.items() if k in SCENARIO_FIELDS}
    if "reference" in body:
        changes["reference"] = convert(base.reference, body["reference"], f"{where} reference")
    if "runs" in body:
        runs = body["runs"]
        if not isinstance(runs, list) or not runs or not all(isinstance(r, dict) for r in runs):
            raise StudyFileError(f"{where} runs: expected one or more [[scenario.runs]] tables (a kappa schedule each)")
        changes["runs"] = tuple(overlay(KappaSchedule(0.0), r, f"{where} runs[{i}]") for i, r in enumerate(runs))
    return construct(lambda: dataclasses.replace(base, **changes), where)


def read_study_text(path: Path) -> str:
    """The text of a study file; one-line :class:`StudyFileError` for a missing, huge or non-UTF-8 file."""
    path = Path(check_path_text(path, "study file"))
    try:
        if not path.is_file():
            raise StudyFileError(f"study file {str(path)!r} " + ("is not a regular file" if path.exists()
                                                                 else "does not exist"))
        size = os.stat(path).st_size
        if size > MAX_STUDY_BYTES:
            raise StudyFileError(f"study file {str(path)!r} is {size} bytes; a study file is at most "
                                 f"{MAX_STUDY_BYTES} bytes (1 MiB)")
        with open(path, "rb") as f:
            data = f.read(MAX_STUDY_BYTES + 1)
    except OSError as err:
        raise StudyFileError(f"study file {str(path)!r} cannot be read: {err.strerror or err}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise StudyFileError(f"study file {str(path)!r} is not UTF-8 text (byte {err.start}); a study file is "
                             "TOML") from None


def parse_study_text(text: str, where: str) -> dict:
    """The parsed TOML document; a syntax error is one :class:`StudyFileError` line."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise StudyFileError(f"{where}: not a TOML file ({err})") from None


def shipped_study_dir() -> Path:
    """The folder of the shipped study files (package data of ``sims``)."""
    return Path(__file__).resolve().parent / "studies"


def study_names_in(folder: Path) -> tuple:
    """Names (file stems) of the ``*.toml`` files in ``folder``, sorted."""
    return tuple(sorted(p.stem for p in Path(folder).glob("*.toml")))


def shipped_study_names() -> tuple:
    """Names of the shipped studies (``sims/studies/NAME.toml``), sorted."""
    return study_names_in(shipped_study_dir())


def shipped_study_path(name: str) -> Path:
    """The file of the shipped study ``name``; :class:`KeyError` if there is none."""
    if name not in shipped_study_names():
        raise KeyError(name)
    return shipped_study_dir() / f"{name}.toml"


def shipped_document(name: str) -> tuple:
    """``(path, parsed document)`` of the shipped study ``name``; :class:`KeyError` if there is none."""
    path = shipped_study_path(name)
    return path, parse_study_text(read_study_text(path), str(path))


def blank_scenario(name: str) -> Scenario:
    """The scenario a shipped study file is read onto (its file gives the description and the runs)."""
    return Scenario(name, "", (KappaSchedule(0.0),))


class _ShippedScenarios(Mapping):
    """``{name: Scenario}`` of the shipped study files, each ``[scenario]`` read on first use."""

    def __init__(self) -> None:
        self._loaded: dict = {}

    def __getitem__(self, name: str) -> Scenario:
        if name not in self._loaded:
            path, document = shipped_document(name)
            self._loaded[name] = scenario_from_table(blank_scenario(name), document.get("scenario", {}),
                                                     f"{path}: [scenario]")
        return self._loaded[name]

    def __iter__(self):
        return iter(shipped_study_names())

    def __len__(self) -> int:
        return len(shipped_study_names())

    def __repr__(self) -> str:
        return f"SCENARIOS({', '.join(self)})"


#: The shipped scenarios by name (``paper-case1``, ``paper-case2``), read from their study files.
SCENARIOS: Mapping = _ShippedScenarios()
