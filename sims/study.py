"""Study files: one TOML file defines a study (vehicle, aero, scenario, controller, uncertainty, run).

A study is exactly what :func:`sims.scenarios.simulate_scenario` takes: a
:class:`~sims.scenarios.Scenario` and :class:`~sims.scenarios.SimulationOptions`.  The file's
sections mirror those dataclasses and use their field names (:data:`SECTIONS`), so the Python API
and the file cannot drift; values are in SI units and radians, as in the Python API; anything left
out takes the dataclass default.  Reading a file is :func:`hsv_casadi.core.tables.overlay` onto the
defaults, so every range and choice is checked by the dataclasses themselves, and an unknown section
or key is named with the nearest valid one.

The paper's two studies are shipped as study files (``sims/studies/*.toml``, :data:`SCENARIOS`
lists them); ``hsv study init`` writes a complete, commented file; every output folder gets the
resolved study as ``study.toml`` and its SHA-256 in ``metrics.json`` / the campaign file.
"""
from __future__ import annotations

import dataclasses
import hashlib
import os
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Mapping, Optional

from hsv_casadi.control.controller import ControllerSettings
from hsv_casadi.control.references import ReferenceScenario
from hsv_casadi.core.output_folder import OutputExistsError, write_file
from hsv_casadi.core.params import AeroCoefficients, VehicleParams
from hsv_casadi.core.registry import controller_entry
from hsv_casadi.core.tables import (StudyFileError, check_keys, construct, convert, dump, field_comment, overlay, suggest,
                                    to_table, value_text)
from hsv_casadi.core.validation import SamplingError, check_sampling

from .scenario_files import (SCENARIO_FIELDS, KappaSchedule, Scenario, blank_scenario, parse_study_text,
                             read_study_text, scenario_from_table, shipped_document, shipped_study_names)
from .scenarios import SimulationOptions, simulate_scenario
from .uncertainty import UncertaintySettings

#: The study every command runs when none is named.
DEFAULT_STUDY = "paper-case2"

#: Fields of :class:`SimulationOptions` per section (the other sections are whole dataclasses).
UNCERTAINTY_RUN_FIELDS = ("seed", "nominal", "uncertainty_corner", "uncertainty_interval")
SIMULATION_FIELDS = ("substeps", "log_interval", "chunk", "backend", "start")

#: Section -> what it mirrors (for help texts and the README's reference).
SECTIONS: dict[str, str] = {
    "scenario": "sims.scenarios.Scenario: name, description, duration (s), altitude (m); [scenario.reference] "
                "control.references.ReferenceScenario; [[scenario.runs]] sims.scenarios.KappaSchedule, one per run",
    "vehicle": "hsv_casadi.core.params.VehicleParams",
    "aero": "hsv_casadi.core.params.AeroCoefficients",
    "controller": "kind (SimulationOptions.controller_kind, a registered controller) and "
                  "control.controller.ControllerSettings; [controller.kind_settings] the kind's own settings",
    "uncertainty": "sims.uncertainty.UncertaintySettings and SimulationOptions' " + ", ".join(UNCERTAINTY_RUN_FIELDS),
    "simulation": "SimulationOptions' " + ", ".join(SIMULATION_FIELDS),
}


@dataclass(frozen=True)
class Study:
    """A scenario and how to fly it: the whole input of one ``hsv simulate``.

    Attributes
    ----------
    scenario : Scenario
        Runs (kappa schedules), references, duration and altitude.
    options : SimulationOptions
        Vehicle, aero, controller, uncertainty and run options.
    """

    scenario: Scenario
    options: SimulationOptions = field(default_factory=SimulationOptions)

    def __post_init__(self) -> None:
        # A controller with settings of its own holds them explicitly (None and the defaults fly the same).
        cls = controller_entry(self.options.controller_kind).settings_class()
        if self.options.kind_settings is None and cls is not None:
            object.__setattr__(self, "options", dataclasses.replace(self.options, kind_settings=cls()))
        # A run exactly its duration, logged exactly at its interval (also what `hsv study check` promises).
        check_sampling(self.scenario.duration, self.options.controller.dt, self.options.log_interval)

    # -- reading -------------------------------------------------------------------------------
    @classmethod
    def load(cls, path) -> "Study":
        """Read a study file (see module docstring); :class:`StudyFileError` names what is wrong."""
        path = Path(path)
        return cls.from_text(read_study_text(path), str(path))

    @classmethod
    def from_text(cls, text: str, where: str = "study") -> "Study":
        """The study a TOML text defines, on the defaults (``where`` names it in messages)."""
        return cls.default().overlay(parse_study_text(text, where), where)

    @classmethod
    def default(cls) -> "Study":
        """The paper's ``paper-case2`` study (the default of every command, :data:`DEFAULT_STUDY`)."""
        return cls.from_scenario(DEFAULT_STUDY)

    @classmethod
    def from_scenario(cls, name: str) -> "Study":
        """The shipped study ``name`` (e.g. ``"paper-case2"``, :func:`~sims.scenario_files.shipped_study_names`)."""
        try:
            path, document = shipped_document(name)
        except KeyError:
            raise StudyFileError(f"no shipped study {name!r}{suggest(name, shipped_study_names())}; shipped: "
                                 f"{', '.join(shipped_study_names())}") from None
        return Study(blank_scenario(name)).overlay(document, str(path))

    def overlay(self, document: Mapping, where: str = "study") -> "Study":
        """This study with the sections of ``document`` (a parsed study file) applied onto it."""
        for name, body in document.items():
            if not isinstance(body, dict):
                raise StudyFileError(f"{where}: top-level key {name!r} must be a section ([{name}])"
                                     f"; valid sections: {', '.join(SECTIONS)}")
        check_keys(document, SECTIONS, f"{where}: section")
        o, scenario = self.options, self.scenario
        if "scenario" in document:
            scenario = scenario_from_table(scenario, document["scenario"], f"{where}: [scenario]")
        changes: dict[str, Any] = {}
        if "vehicle" in document:
            changes["params"] = overlay(o.params, document["vehicle"], f"{where}: [vehicle]")
        if "aero" in document:
            changes["aero"] = overlay(o.aero, document["aero"], f"{where}: [aero]")
        if "controller" in document:
            changes.update(_read_controller(o, document["controller"], f"{where}: [controller]"))
        if "uncertainty" in document:
            changes.update(_read_uncertainty(o, document["uncertainty"], f"{where}: [uncertainty]"))
        if "simulation" in document:
            body = document["simulation"]
            check_keys(body, SIMULATION_FIELDS, f"{where}: [simulation]")
            changes.update({k: convert(getattr(o, k), v, f"{where}: [simulation] {k}") for k, v in body.items()})
        options = construct(lambda: dataclasses.replace(o, **changes), where) if changes else o
        try:
            return Study(scenario, options)
        except SamplingError as err:  # the file's place, the type kept (the CLI names its flags)
            raise SamplingError(f"{where}: {err}") from None

    def replace(self, **sections: Mapping) -> "Study":
        """A copy with sections changed as a file would change them, e.g.
        ``study.replace(vehicle={"mass": 1.5e5}, controller={"kind": "baseline"})``."""
        return self.overlay(sections, "Study.replace")

    # -- writing -------------------------------------------------------------------------------
    def document(self) -> dict:
        """Every value of the study as nested dicts (the sections of its complete file)."""
        o, sc = self.options, self.scenario
        controller = {"kind": o.controller_kind, **to_table(o.controller)}
        if o.kind_settings is not None:
            controller["kind_settings"] = to_table(o.kind_settings)
        uncertainty = {**to_table(o.uncertainty), **{k: getattr(o, k) for k in UNCERTAINTY_RUN_FIELDS
                                                       if getattr(o, k) is not None}}
        return {
            "scenario": {**{k: getattr(sc, k) for k in SCENARIO_FIELDS}, "reference": to_table(sc.reference),
                         "runs": [to_table(r) for r in sc.runs]},
            "vehicle": to_table(o.params),
            "aero": to_table(o.aero),
            "controller": controller,
            "uncertainty": uncertainty,
            "simulation": {k: getattr(o, k) for k in SIMULATION_FIELDS},
        }

    def to_toml(self, comments: bool = True) -> str:
        """The complete study file: every value, each key with its unit, valid range and source."""
        header = (f"hsv-casadi study '{self.scenario.name}': {self.scenario.description}\n"
                  "SI units and radians. Every key is a field of the dataclass its section mirrors; a key left\n"
                  "out takes the default. Run it: hsv simulate --study THIS_FILE")
        return dump(self.document(), _comment if comments else None, header)

    def save(self, path) -> Path:
        """Write :meth:`to_toml` to ``path`` (a new file: an existing one, or a link, is refused).

        Raises
        ------
        hsv_casadi.core.output_folder.OutputExistsError
            ``path`` exists (a ``FileExistsError``).
        hsv_casadi.core.errors.OutputLocationError
            ``path`` cannot be written (naming it and the reason).
        """
        path = Path(path)
        if os.path.lexists(path):
            raise OutputExistsError(f"--out {path}: exists; a study file is written new, never over another")
        write_file(path, self.to_toml(), replace=False)
        return path

    @property
    def sha256(self) -> str:
        """SHA-256 of the complete file text (:meth:`to_toml`): the study's identity in result files."""
        return hashlib.sha256(self.to_toml().encode()).hexdigest()

    # -- running -------------------------------------------------------------------------------
    def simulate(self, progress: bool = False):
        """Fly every run of the study (:func:`sims.scenarios.simulate_scenario`).

        A campaign of the study: :func:`sims.campaign.study_campaign` (campaigns are a layer above studies).
        """
        return simulate_scenario(self.scenario, self.options, progress=progress)


def reference_markdown() -> str:
    """The study file's reference (every section and key, its default, unit, range and source) as Markdown.

    Generated from the dataclasses (the README's "Study file reference" is this text; a test keeps it current).
    """
    rows = ["| key | default | unit · valid range · source |", "|---|---|---|"]

    def walk(path: tuple, body: dict) -> None:
        for key, value in body.items():
            if isinstance(value, dict):
                walk(path + (key,), value)
            elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
                walk(path + (key,), value[0])
            else:
                note = (_comment(path, key) or "").replace("|", "\\|")
                text = value_text(value)
                if len(text) > 60:
                    text = text[:57] + "..."
                rows.append(f"| `{'.'.join(path + (key,))}` | `{text}` | {note} |")

    for section, body in Study.default().document().items():
        walk((section,), body)
    sections = "\n".join(f"- `[{name}]`: {what}" for name, what in SECTIONS.items())
    return sections + "\n\n" + "\n".join(rows) + "\n"


def _comment(path: tuple, key: str) -> Optional[str]:
    """Unit, valid range and source of a key, from the field it mirrors."""
    section = path[0]
    cls = _section_class(path)
    note = field_comment(cls, key) if cls is not None and key in {f.name for f in dataclasses.fields(cls)} else None
    if note is not None or (cls is not None and path != ("uncertainty",)):
        return note
    if section == "controller" and key == "kind":
        from hsv_casadi.core.registry import controller_names  # noqa: PLC0415 - the registry is a leaf module
        return "one of " + ", ".join(controller_names()) + " (the controller registry, hsv_casadi/core/registry.py)"
    if section == "uncertainty":
        return {"seed": "seed of the random realization (an integer >= 0)",
                "nominal": "all multipliers at 1 instead of the random process",
                "uncertainty_corner": "a constant corner of the bounds box instead of the random process",
                "uncertainty_interval": "s; the realization's sample grid (linear interpolation between)"}.get(key)
    if section == "simulation":
        return {"substeps": "RK4 steps of the plant per controller period, [1, 100]",
                "log_interval": "s between recorded samples (the statistics use every step)",
                "chunk": "controller periods per compiled chunk (no effect on results)",
                "backend": "compiled (generated C) or vm (CasADi's virtual machine)",
                "start": "nominal-trim or uncertain-trim"}.get(key)
    if section == "scenario":
        return {"name": "names the default output folder and the result files",
                "duration": "s", "altitude": "m; the trim altitude every run starts at"}.get(key)
    return None


@lru_cache(maxsize=None)
def _section_class(path: tuple):
    """The dataclass whose fields the table at ``path`` holds (None for the mixed sections)."""
    classes = {("vehicle",): VehicleParams, ("aero",): AeroCoefficients, ("scenario", "reference"): ReferenceScenario,
               ("scenario", "runs"): KappaSchedule, ("uncertainty",): UncertaintySettings,
               ("controller",): ControllerSettings}
    if path in classes:
        return classes[path]
    if path[0] == "controller":
        obj = ControllerSettings()
        for name in path[1:]:
            if name == "kind_settings" or not hasattr(obj, name):
                return None
            obj = getattr(obj, name)
        return type(obj)
    return None


def _read_controller(o: SimulationOptions, body: Mapping, where: str) -> dict:
    kind = body.get("kind", o.controller_kind)
    if not isinstance(kind, str):
        raise StudyFileError(f"{where} kind: expected a string, got {kind!r}")
    entry = construct(lambda: controller_entry(kind, "kind"), where)
    settings_body = {k: v for k, v in body.items() if k not in ("kind", "kind_settings")}
    out = {"controller_kind": kind, "controller": overlay(o.controller, settings_body, where)}
    cls = entry.settings_class()
    kept = o.kind_settings if kind == o.controller_kind else None
    if "kind_settings" in body:
        if cls is None:
            raise StudyFileError(f"{where} kind_settings: controller {kind!r} has no settings of its own")
        if not isinstance(body["kind_settings"], dict):
            raise StudyFileError(f"{where} kind_settings: expected a table ([controller.kind_settings])")
        out["kind_settings"] = overlay(kept or cls(), body["kind_settings"], f"{where} kind_settings")
    else:
        out["kind_settings"] = kept
    return out


def _read_uncertainty(o: SimulationOptions, body: Mapping, where: str) -> dict:
    settings_fields = [f.name for f in dataclasses.fields(UncertaintySettings)]
    check_keys(body, settings_fields + list(UNCERTAINTY_RUN_FIELDS), where)
    out: dict[str, Any] = {}
    settings_body = {k: v for k, v in body.items() if k in settings_fields}
    if settings_body:
        base = o.uncertainty
        if "parameters" in settings_body and "bounds" not in settings_body:  # the new set's own bounds
            base = construct(lambda: UncertaintySettings(
                parameters=convert(o.uncertainty.parameters, settings_body["parameters"], f"{where} parameters"),
                **{f: getattr(o.uncertainty, f) for f in settings_fields if f not in ("parameters", "bounds")}), where)
        out["uncertainty"] = overlay(base, settings_body, where)
    for k in UNCERTAINTY_RUN_FIELDS:
        if k in body:
            template = getattr(o, k)
            out[k] = convert(0 if k == "uncertainty_corner" and template is None else template, body[k], f"{where} {k}")
    if out.get("nominal") and "uncertainty_corner" not in body:
        out["uncertainty_corner"] = None  # the file asks for the nominal run: no corner from the base
    if out.get("uncertainty_corner") is not None and "nominal" not in body:
        out["nominal"] = False
    return out


def resolve_study(name_or_path: str) -> Study:
    """A shipped study by name, or a study file by path; one line naming the shipped ones otherwise."""
    if name_or_path in shipped_study_names():
        return Study.from_scenario(name_or_path)
    path = Path(name_or_path)
    if path.suffix == ".toml" or os.sep in name_or_path or path.exists():
        return Study.load(path)
    raise StudyFileError(f"scenario {name_or_path!r} is neither a shipped study{suggest(name_or_path, shipped_study_names())}"
                         f" nor a study file; shipped: {', '.join(shipped_study_names())}, or give the path of a .toml file")
