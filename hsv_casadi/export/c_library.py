"""``hsv export-c``: plant, controller and allocator as a standalone C99 library.

The C is what CasADi generates (:func:`hsv_casadi.core.codegen.generate_c`, the generator the compiled
backend uses too) from the very Functions the Python simulations run
(:func:`hsv_casadi.core.model.vehicle_model`, :func:`hsv_casadi.core.plant_step.plant_step_function`,
:func:`hsv_casadi.control.controller.build_controller`, :func:`hsv_casadi.control.controller.init_function`,
:func:`allocation.closed_form.closed_form_allocation_function`,
:func:`allocation.qp.exact_allocation_function`), plus a small hand-written API (``hsv_api.h``)
with fixed-size, caller-owned state and no ``malloc``, a ``Makefile``, a ``CMakeLists.txt``, an
example ``main.c`` that flies nominal ``paper-case2`` and prints CSV, and a README.

The hand-written files are templates in ``hsv_casadi/export/templates/*.in`` with ``@{name}``
placeholders, filled from the parameters in force, so the header and README state the limits the
generated code actually uses.  The folder is written by :mod:`hsv_casadi.core.output_folder`: staged
aside and moved into place only when everything succeeded, never overwriting a user's file.
"""
from __future__ import annotations

import dataclasses
import hashlib
import math
import re
import string
from importlib import resources
from typing import Optional

import casadi as ca

import hsv_casadi

from allocation.closed_form import closed_form_allocation_function
from allocation.qp import exact_allocation_function
from sims.scenarios import SCENARIOS  # the example's flight (main.c)
from trim import trim

from hsv_casadi.control.controller import AUX_NAMES, ControllerSettings, init_function
from hsv_casadi.core.options import check_choice
from hsv_casadi.core.registry import controller_entry, exportable_controller_names
from hsv_casadi.core.codegen import generate_c
from hsv_casadi.core.model import INPUT_NAMES, STATE_NAMES, vehicle_model
from hsv_casadi.core.output_folder import ExportReport, prepare_export, write_file
from hsv_casadi.core.params import AeroCoefficients, VehicleParams
from hsv_casadi.core.plant_step import plant_step_function
from hsv_casadi.core.uncertain import PAPER_PARAMETERS, check_parameter_set

EXAMPLE_DECIMATION = 50  # print every 50th step (20 Hz at 1 kHz)
EXAMPLE_SCENARIO = "paper-case2"

#: Generated files (CasADi source and header per group) and rendered templates, i.e. everything
#: an export writes besides its manifest.
GENERATED_GROUPS = ("hsv_plant", "hsv_controller", "hsv_allocation")
TEMPLATED_FILES = ("hsv_api.h", "hsv_api.c", "main.c", "Makefile", "CMakeLists.txt", "README.md")
EXPORT_FILES = tuple(sorted([f"{g}.{ext}" for g in GENERATED_GROUPS for ext in ("c", "h")] + list(TEMPLATED_FILES)))


class _CTemplate(string.Template):
    """``@{name}`` placeholders: C, make and CMake text never contain ``@{``, so nothing in them needs escaping."""

    pattern = r"@(?:(?P<escaped>(?!))|\{(?P<braced>[A-Za-z_][A-Za-z0-9_]*)\}|(?P<named>(?!))|(?P<invalid>(?!)))"


def template_text(name: str) -> str:
    """Raw text of the packaged template ``templates/<name>``."""
    return resources.files("hsv_casadi.export").joinpath("templates").joinpath(name).read_text()


def render(name: str, values: dict) -> str:
    """Template ``templates/<name>.in`` with its ``@{...}`` placeholders filled from ``values``.

    Every placeholder must have a value and every value a placeholder: a stale or misspelt name
    is an error here, not a silently unfilled hole in the exported C.
    """
    text = template_text(f"{name}.in")
    wanted = set(re.findall(r"@\{([A-Za-z_][A-Za-z0-9_]*)\}", text))
    if wanted != set(values):
        raise ValueError(f"template {name}.in: missing values {sorted(wanted - set(values))}, "
                         f"unused values {sorted(set(values) - wanted)}")
    return _CTemplate(text).substitute(values)


def tool_version() -> str:
    """Installed version of hsv-casadi (recorded in the manifest and the exported header)."""
    return hsv_casadi.__version__  # the package face knows the never-installed case


def _c_array(values) -> str:
    return "{" + ", ".join(f"{float(v):.17g}" for v in values) + "}"


def _c_double(v: float) -> str:
    """A C double literal that reads back to exactly ``v``; ``HUGE_VAL`` for a switched-off (infinite) limit."""
    return "HUGE_VAL" if math.isinf(v) else repr(float(v))


def _deg(v: float) -> str:
    return "inf" if math.isinf(v) else f"{math.degrees(v):.4g}"


def limit_values(settings: ControllerSettings, params: VehicleParams) -> dict:
    """The limits in force, as the template values of the header and README."""
    qp = settings.qp
    values = {"dt": repr(settings.dt), "throttle_min": _c_double(params.throttle_min),
              "throttle_max": _c_double(params.throttle_max)}
    for name, value in (("elevator_limit", params.elevator_limit), ("nozzle_limit", params.nozzle_limit),
                        ("elevator_rate_limit", qp.elevator_rate_limit), ("nozzle_rate_limit", qp.nozzle_rate_limit)):
        values[name] = repr(float(value))
        values[f"{name}_deg"] = _deg(value)
    values["elevator_rate_limit_c"] = _c_double(qp.elevator_rate_limit)
    values["nozzle_rate_limit_c"] = _c_double(qp.nozzle_rate_limit)
    qp_de = params.elevator_limit if qp.elevator_limit is None else min(qp.elevator_limit, params.elevator_limit)
    qp_phi = params.nozzle_limit if qp.nozzle_limit is None else min(qp.nozzle_limit, params.nozzle_limit)
    values["qp_position_limits"] = f"+-{_deg(qp_de)} deg / +-{_deg(qp_phi)} deg ({qp_de!r} / {qp_phi!r} rad)"
    return values


def export_c(out_dir, settings: ControllerSettings = ControllerSettings(), params: VehicleParams = VehicleParams(),
             aero: AeroCoefficients = AeroCoefficients(), force: bool = False, controller: str = "l1",
             kind_settings=None, scenario=None, study_text: Optional[str] = None,
             parameters: tuple = PAPER_PARAMETERS) -> ExportReport:
    """Write the standalone C library and example to ``out_dir``; return what was written.

    The target is checked first (:func:`hsv_casadi.core.output_folder.prepare_export`), everything is
    generated into a staging folder beside it, and only a complete export is moved into place:
    a failure (e.g. no trim with the given parameters) leaves ``out_dir`` as it was.

    Parameters
    ----------
    out_dir : path
        Output folder: new, empty, or a previous export of this tool.
    settings : ControllerSettings
        Controller (its ``dt`` is the sample period baked into the plant step; its ``qp`` the
        rate limits of ``hsv_allocate_qp``).
    params, aero :
        Vehicle constants.
    force : bool
        Also write into a non-empty folder that is not an export, and replace edited files of a
        previous export; files hsv did not write are never overwritten.
    controller : str
        A registered controller that builds without a trim (:func:`~hsv_casadi.core.registry.exportable_controller_names`:
        ``"l1"``, ``"l1-scheduled"``); the C API calls any of them ``l1_controller_step`` / ``l1_controller_init``.
    kind_settings : optional
        The controller's own settings (its registry entry's settings class; None: the defaults).
    scenario : sims.scenarios.Scenario, optional
        The flight of the example ``main.c`` (its first run's kappa schedule; default ``paper-case2``).
    study_text : str, optional
        The resolved study file of the export (``hsv export-c --study``): recorded in the manifest with
        its SHA-256 (provenance).
    parameters : sequence of str
        The plant's uncertain parameters (registry names, :mod:`hsv_casadi.core.uncertain`; default the
        paper's five): ``p`` of ``hsv_plant_dynamics`` / ``hsv_plant_step`` holds ``HSV_NP`` of them, in order.

    Raises
    ------
    hsv_casadi.core.output_folder.ExportTargetError
        The folder cannot take the export without destroying something (nothing was written).
    """
    check_choice("controller", controller, exportable_controller_names())  # the baseline is designed at a trim
    parameters = check_parameter_set(parameters)
    with prepare_export(out_dir, list(EXPORT_FILES), force, command="export-c") as stage:
        manifest = _write_export(stage.path, settings, params, aero, controller, kind_settings,
                                 SCENARIOS[EXAMPLE_SCENARIO] if scenario is None else scenario, parameters)
        return stage.commit({**manifest, **study_provenance(study_text)})


def study_provenance(study_text: Optional[str]) -> dict:
    """The manifest keys that record the study an export was made from (none without one)."""
    if study_text is None:
        return {}
    return {"study_sha256": hashlib.sha256(study_text.encode()).hexdigest(), "study": study_text}


def _renamed(fn: ca.Function, name: str) -> ca.Function:
    """The same SX Function under another name (the C API calls ``l1_controller_step`` / ``_init``)."""
    args = fn.sx_in()
    return ca.Function(name, args, fn.call(args), fn.name_in(), fn.name_out())


def _write_export(out, settings: ControllerSettings, params: VehicleParams, aero: AeroCoefficients,
                  controller: str, kind_settings, scenario, parameters: tuple = PAPER_PARAMETERS) -> dict:
    sched = scenario.runs[0]
    ref = scenario.reference
    # Trim first: it is the cheap step that fails for impossible parameters.
    point = trim(ref.V0, scenario.altitude, ref.gamma0, sched.initial, params=params, aero=aero)
    ctrl = controller_entry(controller).build_function()(settings, params, aero, point=None, kind_settings=kind_settings)
    # Every controller's C entry points carry the paper controller's names (one C API).
    ctrl_functions = [f if f.name() == name else _renamed(f, name)
                      for f, name in ((ctrl.step, "l1_controller_step"), (init_function(ctrl), "l1_controller_init"))]
    model = vehicle_model(params, aero, parameters)
    groups = {"hsv_plant": [model.dynamics, plant_step_function(params, aero, settings.dt, 1, parameters)],
              "hsv_controller": ctrl_functions,
              "hsv_allocation": [closed_form_allocation_function(params),
                                 exact_allocation_function(params, settings.qp)]}
    preamble = template_text("generated_preamble.in")
    for name, functions in groups.items():
        code = generate_c(name, functions, with_header=True)
        write_file(out / f"{name}.c", preamble + code.source)
        write_file(out / f"{name}.h", code.header)

    limits = limit_values(settings, params)
    common = {"nc": str(ctrl.n_state), "naux": str(len(AUX_NAMES)), "states": ", ".join(STATE_NAMES),
              "tool_version": tool_version(), "np": str(len(parameters)),
              "uncertainty_kind": "Table 1 multipliers" if parameters == PAPER_PARAMETERS else "uncertainty multipliers"}
    header = {**common, **limits, "inputs": ", ".join(INPUT_NAMES), "uncertainty": ", ".join(parameters),
              "aux": "\n".join(f" *   [{i:2d}] {n}" for i, n in enumerate(AUX_NAMES))}
    example = {"scenario": scenario.name, "p_nominal": ", ".join(["1.0"] * len(parameters)), "V0": repr(ref.V0), "altitude": f"{scenario.altitude:g}",
               "x0": _c_array(point.x), "u0": _c_array(point.u), "kappa0": repr(sched.initial),
               "gamma0": repr(ref.gamma0), "n_steps": str(int(round(scenario.duration / settings.dt))),
               "dec": str(EXAMPLE_DECIMATION), "V_times": _c_array(ref.V_step_times),
               "V_sizes": _c_array(ref.V_step_sizes), "nV": str(len(ref.V_step_times)),
               "g_times": _c_array(ref.gamma_step_times), "g_sizes": _c_array(ref.gamma_step_sizes),
               "ng": str(len(ref.gamma_step_times)), "k_times": _c_array(sched.step_times),
               "k_sizes": _c_array(sched.step_sizes), "nk": str(len(sched.step_times))}
    readme = {**common, **{k: v for k, v in limits.items() if not k.endswith("_c") and k != "qp_position_limits"},
              "rate": str(round(1 / settings.dt)), "scenario": scenario.name, "duration": f"{scenario.duration:g}",
              "dec": str(EXAMPLE_DECIMATION)}
    texts = {"hsv_api.h": render("hsv_api.h", header), "hsv_api.c": render("hsv_api.c", {}),
             "main.c": render("main.c", example), "Makefile": render("Makefile", {}),
             "CMakeLists.txt": render("CMakeLists.txt", {}), "README.md": render("README.md", readme)}
    for name, text in texts.items():
        write_file(out / name, text)
    # The parameter set is recorded when it is not the paper's (whose manifests stay as they were).
    extra = {} if parameters == PAPER_PARAMETERS else {"uncertain_parameters": list(parameters)}
    return {"tool": "hsv-casadi", "version": tool_version(), "command": "export-c", "controller_kind": controller,
            **extra, "vehicle_params": dataclasses.asdict(params), "aero": dataclasses.asdict(aero),
            "controller": {"dt": settings.dt, "norm": settings.norm, "velocity_reference": settings.velocity_reference,
                           "adaptation_input": settings.adaptation_input, "allocator": settings.allocator,
                           "elevator_rate_limit": settings.qp.elevator_rate_limit,
                           "nozzle_rate_limit": settings.qp.nozzle_rate_limit}}
