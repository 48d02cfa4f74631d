"""``hsv export-fmu``: plant, controller and closed loop as FMI 2.0 co-simulation FMUs.

Each FMU is two CasADi Functions generated to C and one hand-written FMI wrapper
(``fmu_templates/hsv_fmi2_cs.c``, the same for all three), compiled at export time for this
platform (``binaries/linux64/<modelIdentifier>.so``) and shipped with its sources:

* ``hsv_fmu_init(q) -> s0``: the internal state from the parameters ``q``;
* ``hsv_fmu_step(s, v) -> (s_next, y)``: one controller period (``dt``) with the parameters and
  inputs ``v`` held, and the outputs ``y`` of the sample at ``s``.

They are built from the Functions the simulations and ``export-c`` run:
:func:`hsv_casadi.core.plant_step.plant_step_function` (RK4 over one period), the controller's ``step``
and ``init`` (:func:`hsv_casadi.control.controller.build_controller` or the baseline) and
:func:`hsv_casadi.control.closed_loop_function.closed_loop_function`, so the closed-loop FMU steps exactly
as ``hsv simulate`` does.  The multipliers are those of the run's parameter set
(``options.uncertainty.parameters``, the paper's five by default).  ``<scenario>_inputs.csv`` holds the scenario's commands (and Table 1
multipliers) in FMPy's input-file format: steps as repeated time rows at the controller sample
that first sees them, the multipliers on their 0.1-s grid (FMPy interpolates linearly, as the
simulation does).
"""
from __future__ import annotations

import dataclasses
import hashlib
import importlib.metadata
import math
import os
import platform
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from string import Template
from typing import Optional
from xml.sax.saxutils import escape

import casadi as ca
import numpy as np

from hsv_casadi.control.closed_loop_function import closed_loop_function
from hsv_casadi.control.controller import AUX_NAMES, Controller
from hsv_casadi.control.references import command_steps
from hsv_casadi.core.codegen import CompilationError, generate_c, run_compiler
from hsv_casadi.core.errors import UsageError
from hsv_casadi.core.model import NX, STATE_NAMES, vehicle_model
from hsv_casadi.core.output_folder import ExportReport, new_file, prepare_export, write_file
from hsv_casadi.core.plant_step import plant_step_function
from hsv_casadi.core.registry import controller_entry, controller_names
from hsv_casadi.core.uncertain import PAPER_PARAMETERS, UNCERTAIN_PARAMETERS
from sims.bookkeeping import OUTPUT_NAMES
from sims.scenarios import Scenario, SimulationOptions, controller_for, uncertainty_realization
from trim import trim

from .c_library import study_provenance, template_text

TEMPLATES = Path(__file__).with_name("fmu_templates")
WRAPPER_SOURCE = "hsv_fmi2_cs.c"
FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
FMU_NAMES = ("hsv_plant", "hsv_controller", "hsv_closed_loop")
#: Compiler flags of the FMU binaries; hidden visibility exports only the fmi2* entry points.
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall")
#: Fixed zip entry date: the same export gives the same archive bytes.
ZIP_DATE = (2020, 1, 1, 0, 0, 0)

#: Units by name -> SI base-unit exponents (and a display unit), for <UnitDefinitions>.
UNITS = {
    "m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "1/s": {"s": -1}, "Pa": {"kg": 1, "m": -1, "s": -2},
    "N": {"kg": 1, "m": 1, "s": -2}, "rad": {"rad": 1}, "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
}
_DISPLAY = {"rad": ("deg", 180.0 / math.pi), "rad/s": ("deg/s", 180.0 / math.pi)}
#: Units of the plant state, in the order of STATE_NAMES (None: dimensionless).
STATE_UNITS = ("m/s", "m", "rad", "rad", "rad/s", None, "1/s")
_STATE_TEXT = ("speed", "altitude", "angle of attack", "flight-path angle", "pitch rate",
               "throttle setting (engine state)", "throttle rate")


@dataclass(frozen=True)
class Variable:
    """One FMI variable (every variable is a Real)."""

    name: str
    causality: str  # "parameter", "input" or "output"
    variability: str  # "fixed", "tunable", "continuous" or "discrete"
    unit: Optional[str]
    description: str
    start: Optional[float] = None  # required for parameters and inputs; none for (calculated) outputs


@dataclass(frozen=True, eq=False)
class FmuModel:
    """What one FMU holds: its variables (value reference = position in parameters + inputs + outputs)
    and the two Functions the wrapper calls."""

    identifier: str
    description: str
    parameters: tuple
    inputs: tuple
    outputs: tuple
    init: ca.Function  # q[len(parameters)] -> s0
    step: ca.Function  # (s, v[len(parameters) + len(inputs)]) -> (s_next, y[len(outputs)])

    @property
    def variables(self) -> tuple:
        return self.parameters + self.inputs + self.outputs


def _trim_parameters(point, kappa0: float, V0: float, gamma0: float) -> tuple:
    """The 13 parameters a controller starts from: trim state, trim input, kappa0 and the initial commands."""
    x = [Variable(f"{n}_0", "parameter", "fixed", u, f"initial {d} (trim)", float(v))
         for n, u, d, v in zip(STATE_NAMES, STATE_UNITS, _STATE_TEXT, point.x)]
    u = [Variable(f"{n}_0", "parameter", "fixed", unit, f"trim {d}", float(v)) for n, unit, d, v in
         zip(("beta_c", "delta_e", "phi"), (None, "rad", "rad"),
             ("throttle command", "elevator deflection", "nozzle deflection"), point.u)]
    rest = [Variable("kappa_0", "parameter", "fixed", None, "initial nozzle share (kappa filter at rest)", kappa0),
            Variable("V_cmd_0", "parameter", "fixed", "m/s", "initial speed command (reference filter at rest)", V0),
            Variable("gamma_cmd_0", "parameter", "fixed", "rad",
                     "initial flight-path command (reference filter at rest)", gamma0)]
    return tuple(x + u + rest)


def _command_inputs(V0: float, gamma0: float, kappa0: float) -> tuple:
    # Discrete: the commands are piecewise constant, and FMPy then holds each CSV value exactly
    # (its linear interpolation of a constant segment can be off by one ulp).
    return (Variable("V_cmd", "input", "discrete", "m/s", "commanded speed, sampled every controller period", V0),
            Variable("gamma_cmd", "input", "discrete", "rad", "commanded flight-path angle", gamma0),
            Variable("kappa_cmd", "input", "discrete", None, "commanded nozzle share in [0, 1] (filtered by (36)-(37))",
                     kappa0))


def _controller_init(ctrl: Controller, q):
    return ctrl.init(q[0:NX], q[NX:NX + 3], q[NX + 3], q[NX + 4], q[NX + 5])


def plant_fmu(options: SimulationOptions, point) -> FmuModel:
    """``hsv_plant``: eqs. (1)-(5) integrated by RK4 over each controller period, inputs held.

    Parameters
    ----------
    options : SimulationOptions
        Vehicle (``params``, ``aero``), period (``controller.dt``) and RK4 ``substeps``.
    point : trim.TrimPoint
        Start values of the initial state and of the inputs.
    """
    params, aero, dt = options.params, options.aero, options.controller.dt
    parameters = options.uncertainty.parameters
    model = vehicle_model(params, aero, parameters)
    rk4 = plant_step_function(params, aero, dt, options.substeps, parameters)
    eps = tuple(Variable(n, "parameter", "tunable", None, _multiplier_text(n), 1.0) for n in parameters)
    x0 = tuple(Variable(f"{n}_0", "parameter", "fixed", u, f"initial {d}", float(v))
               for n, u, d, v in zip(STATE_NAMES, STATE_UNITS, _STATE_TEXT, point.x))
    inputs = tuple(Variable(n, "input", "continuous", u, d, float(v)) for n, u, d, v in
                   zip(("beta_c", "delta_e", "phi"), (None, "rad", "rad"),
                       ("throttle command", "elevator deflection", "nozzle deflection"), point.u))
    outputs = tuple(Variable(n, "output", "continuous", u, d) for n, u, d in
                    zip(STATE_NAMES, STATE_UNITS, _STATE_TEXT)) + (
        Variable("theta", "output", "continuous", "rad", "pitch angle alpha + gamma"),
        Variable("dynamic_pressure", "output", "continuous", "Pa", "dynamic pressure"),
        Variable("thrust", "output", "continuous", "N", "thrust"))
    npar = len(eps) + len(x0)
    q = ca.SX.sym("q", npar)
    init = ca.Function("hsv_fmu_init", [q], [q[len(eps):npar]], ["q"], ["s0"])
    s, v = ca.SX.sym("s", NX), ca.SX.sym("v", npar + len(inputs))
    p, u = v[0:len(eps)], v[npar:npar + 3]
    forces = model.forces(x=s, u=u, p=p)
    y = ca.vertcat(s, s[2] + s[3], forces["dynamic_pressure"], forces["thrust"])
    step = ca.Function("hsv_fmu_step", [s, v], [rk4(s, u, p), y], ["s", "v"], ["s_next", "y"])
    return FmuModel("hsv_plant", "Winged-cone hypersonic vehicle, longitudinal dynamics (eqs. (1)-(5))",
                    eps + x0, inputs, outputs, init, step)


def _kind_text(kind: str) -> str:
    """How the FMU descriptions name a controller (its registry label)."""
    entry = controller_entry(kind) if kind in controller_names() else None
    return kind if entry is None else entry.label or entry.name


def _multiplier_text(name: str) -> str:
    """Description of a multiplier's FMU variable."""
    if name in PAPER_PARAMETERS:
        return "Table 1 uncertainty multiplier (1 = nominal)"
    return f"{UNCERTAIN_PARAMETERS[name].description} (1 = nominal; beyond the paper's Table 1)"



_CONTROLLER_OUTPUTS = (
    ("beta_c", None, "throttle command"), ("delta_e", "rad", "elevator command"),
    ("phi", "rad", "nozzle deflection command"), ("V_r", "m/s", "speed reference (38)"),
    ("gamma_r", "rad", "flight-path reference (39)"), ("theta_c", "rad", "pitch command of the flight-path loop"),
    ("delta_M_c", "rad/s2", "pitch-acceleration command of the pitch loop"),
    ("kappa_f", None, "filtered nozzle share (36)-(37)"))


def controller_fmu(options: SimulationOptions, point, ctrl: Controller, kappa0: float, V0: float,
                   gamma0: float) -> FmuModel:
    """``hsv_controller``: the sampled-data controller; measured V, h, alpha, gamma, q and the commands in.

    Parameters
    ----------
    options : SimulationOptions
        Unused beyond the controller it built (kept for a uniform signature).
    point : trim.TrimPoint
        The trim the controller starts at rest on (start values of the parameters).
    ctrl : Controller
        The L1 or baseline controller (its ``step`` and ``init``).
    kappa0, V0, gamma0 : float
        Initial nozzle share, speed command (m/s) and flight-path command (rad).
    """
    # The step must not read the engine states it is not given (beta, beta_dot).
    xs = ca.SX.sym("x", NX)
    outs = ctrl.step(ca.SX.sym("c", ctrl.n_state), xs, 0.0, 0.0, 0.0)
    if any(ca.depends_on(o, xs[i]) for o in outs for i in (5, 6)):
        raise RuntimeError("the controller reads beta or beta_dot; hsv_controller.fmu would need them as inputs")
    params = _trim_parameters(point, kappa0, V0, gamma0)
    measured = tuple(Variable(n, "input", "continuous", u, f"measured {d}", float(v)) for n, u, d, v in
                     zip(STATE_NAMES[:5], STATE_UNITS[:5], _STATE_TEXT[:5], point.x[:5]))
    inputs = measured + _command_inputs(V0, gamma0, kappa0)
    outputs = tuple(Variable(n, "output", "discrete", u, d) for n, u, d in _CONTROLLER_OUTPUTS)
    npar = len(params)
    q = ca.SX.sym("q", npar)
    init = ca.Function("hsv_fmu_init", [q], [_controller_init(ctrl, q)], ["q"], ["s0"])
    s, v = ca.SX.sym("s", ctrl.n_state), ca.SX.sym("v", npar + len(inputs))
    x = ca.vertcat(v[npar:npar + 5], 0.0, 0.0)
    c_next, u, aux = ctrl.step(s, x, v[npar + 5], v[npar + 6], v[npar + 7])
    y = ca.vertcat(u, *[aux[AUX_NAMES.index(n)] for n, _, _ in _CONTROLLER_OUTPUTS[3:]])
    step = ca.Function("hsv_fmu_step", [s, v], [c_next, y], ["s", "v"], ["s_next", "y"])
    kind = _kind_text(ctrl.kind)
    return FmuModel("hsv_controller", f"hsv-casadi {kind} controller, sampled every {ctrl.settings.dt:g} s",
                    params, inputs, outputs, init, step)


_CLOSED_LOOP_OUTPUTS = (
    ("V", "m/s", "speed"), ("gamma", "rad", "flight-path angle"), ("V_r", "m/s", "speed reference (38)"),
    ("gamma_r", "rad", "flight-path reference (39)"), ("alpha", "rad", "angle of attack"), ("h", "m", "altitude"),
    ("q", "rad/s", "pitch rate"), ("theta", "rad", "pitch angle"), ("beta", None, "throttle setting (engine state)"),
    ("beta_c", None, "throttle command"), ("delta_e", "rad", "elevator command"),
    ("phi", "rad", "nozzle deflection command"), ("dynamic_pressure", "Pa", "dynamic pressure"),
    ("thrust", "N", "thrust"), ("kappa_f", None, "filtered nozzle share (36)-(37)"),
    ("V_error", "m/s", "V - V_r"), ("gamma_error", "rad", "gamma - gamma_r"),
    ("max_abs_V_error", "m/s", "max |V - V_r| over the controller samples of the periods done (hsv simulate's "
     "max_abs_V_error_mps)"),
    ("max_abs_gamma_error", "rad", "max |gamma - gamma_r| over the controller samples of the periods done"))


def closed_loop_fmu(options: SimulationOptions, point, ctrl: Controller, kappa0: float, V0: float,
                    gamma0: float) -> FmuModel:
    """``hsv_closed_loop``: plant and controller as ``hsv simulate`` steps them; commands and multipliers in.

    Parameters
    ----------
    options : SimulationOptions
        RK4 ``substeps`` of the plant.
    point : trim.TrimPoint
        Initial trim (start values of the parameters).
    ctrl : Controller
        The L1 or baseline controller.
    kappa0, V0, gamma0 : float
        Initial nozzle share, speed command (m/s) and flight-path command (rad).
    """
    params = _trim_parameters(point, kappa0, V0, gamma0)
    parameters = options.uncertainty.parameters
    eps = tuple(Variable(n, "input", "continuous", None, _multiplier_text(n), 1.0) for n in parameters)
    inputs = _command_inputs(V0, gamma0, kappa0) + eps
    outputs = tuple(Variable(n, "output", "continuous", u, d) for n, u, d in _CLOSED_LOOP_OUTPUTS)
    npar = len(params)
    q = ca.SX.sym("q", npar)
    # State: plant, controller, then the running maxima of the tracking errors (so that any output
    # interval reports the metric over every controller sample, as hsv simulate does).
    nX = NX + ctrl.n_state
    init = ca.Function("hsv_fmu_init", [q], [ca.vertcat(q[0:NX], _controller_init(ctrl, q), 0.0, 0.0)], ["q"],
                       ["s0"])
    s = ca.SX.sym("s", nX + 2)
    v = ca.SX.sym("v", npar + len(inputs))
    X_next, out = closed_loop_function(ctrl, options.substeps, parameters)(s[:nX], v[npar:])
    V_err = s[0] - out[OUTPUT_NAMES.index("V_r")]
    gamma_err = s[3] - out[OUTPUT_NAMES.index("gamma_r")]
    s_next = ca.vertcat(X_next, ca.fmax(s[nX], ca.fabs(V_err)), ca.fmax(s[nX + 1], ca.fabs(gamma_err)))

    def sig(name):
        if name in STATE_NAMES:
            return s[STATE_NAMES.index(name)]
        if name == "theta":
            return s[2] + s[3]
        if name.endswith("_error"):
            return {"V_error": V_err, "gamma_error": gamma_err, "max_abs_V_error": s[nX],
                    "max_abs_gamma_error": s[nX + 1]}[name]
        return out[OUTPUT_NAMES.index(name)]

    y = ca.vertcat(*[sig(n) for n, _, _ in _CLOSED_LOOP_OUTPUTS])
    step = ca.Function("hsv_fmu_step", [s, v], [s_next, y], ["s", "v"], ["s_next", "y"])
    kind = _kind_text(ctrl.kind)
    return FmuModel("hsv_closed_loop", f"hsv-casadi closed loop: winged-cone plant and {kind} controller, "
                    f"sampled every {ctrl.settings.dt:g} s", params, inputs, outputs, init, step)


# ---------------------------------------------------------------- files


def _fmt(x: float) -> str:
    return repr(float(x))


def _variables_xml(model: FmuModel) -> str:
    rows = []
    for vr, var in enumerate(model.variables):
        initial = ' initial="exact"' if var.causality == "parameter" else ""
        attrs = (f' unit="{var.unit}"' if var.unit else "") + (f' start="{_fmt(var.start)}"' if var.start is not None
                                                               else "")
        rows.append(f'    <ScalarVariable name="{var.name}" valueReference="{vr}" description="{escape(var.description)}"'
                    f' causality="{var.causality}" variability="{var.variability}"{initial}>\n'
                    f'      <Real{attrs}/>\n    </ScalarVariable>')
    return "\n".join(rows)


def _units_xml(model: FmuModel) -> str:
    used = sorted({v.unit for v in model.variables if v.unit})
    rows = []
    for name in used:
        base = " ".join(f'{k}="{e}"' for k, e in UNITS[name].items())
        display = _DISPLAY.get(name)
        inner = f"<BaseUnit {base}/>" + (f'<DisplayUnit name="{display[0]}" factor="{display[1]!r}"/>' if display else "")
        rows.append(f'    <Unit name="{name}">{inner}</Unit>')
    return "\n".join(rows)


def model_description(model: FmuModel, guid: str, stop_time: float, dt: float) -> str:
    """The modelDescription.xml of ``model`` (outputs are 1-based indices in <ModelStructure>).

    Parameters
    ----------
    model : FmuModel
        Variables and identifier.
    guid : str
        The GUID the binary checks at fmi2Instantiate.
    stop_time, dt : float
        DefaultExperiment stop time and step size (the controller period), s.
    """
    n_known = len(model.parameters) + len(model.inputs)
    outputs = "\n".join(f'      <Unknown index="{n_known + i + 1}"/>' for i in range(len(model.outputs)))
    sources = "\n".join(f'      <File name="{n}"/>' for n in (WRAPPER_SOURCE, "hsv_fmu_generated.c"))
    try:
        version = importlib.metadata.version("hsv-casadi")
    except importlib.metadata.PackageNotFoundError:
        version = "unknown"
    return Template((TEMPLATES / "modelDescription.xml").read_text()).substitute(
        model_name=model.identifier, guid=guid, description=escape(model.description), version=version,
        casadi_version=ca.__version__, model_identifier=model.identifier, source_files=sources,
        units=_units_xml(model), stop_time=_fmt(stop_time), step_size=_fmt(dt), variables=_variables_xml(model),
        outputs=outputs)


def _vars_header(model: FmuModel, guid: str, dt: float) -> str:
    starts = [v.start if v.start is not None else 0.0 for v in model.variables]
    tunable = [1 if v.variability == "tunable" else 0 for v in model.parameters]
    names = "\n".join(f" *   {vr:3d} {v.causality:9s} {v.name}" for vr, v in enumerate(model.variables))
    return f"""/* Variables of {model.identifier}, written by hsv export-fmu; do not edit.  Value references:
{names}
 */
#ifndef HSV_FMU_VARS_H
#define HSV_FMU_VARS_H
#define HSV_MODEL_IDENTIFIER "{model.identifier}"
#define HSV_GUID "{guid}"
#define HSV_DT {_fmt(dt)} /* s: the controller period; doStep advances whole periods */
#define HSV_NPAR {len(model.parameters)}
#define HSV_NIN {len(model.inputs)}
#define HSV_NOUT {len(model.outputs)}
#define HSV_NR (HSV_NPAR + HSV_NIN + HSV_NOUT)
#define HSV_NS {model.step.size1_in(0)} /* internal state */
static const double HSV_START[HSV_NR] = {{{", ".join(_fmt(x) for x in starts)}}};
static const unsigned char HSV_TUNABLE[HSV_NPAR + 1] = {{{", ".join(map(str, tunable + [0]))}}};
#endif
"""


def _generated_sources(model: FmuModel) -> dict:
    """The FMU's CasADi C, from the one generator the compiled backend and export-c use, with their preamble."""
    code = generate_c("hsv_fmu_generated", [model.init, model.step], with_header=True)
    return {"hsv_fmu_generated.c": template_text("generated_preamble.in") + code.source,
            "hsv_fmu_generated.h": code.header}


def platform_folder() -> str:
    """The FMI 2.0 binaries folder of this machine; only 64-bit Linux is built for."""
    if platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64"):
        raise CompilationError(f"export-fmu builds binaries for linux64 only; this machine is "
                               f"{platform.system()} {platform.machine()}")
    return "linux64"


def build_fmu(model: FmuModel, path: Path, stop_time: float, dt: float, compiler: Optional[str] = None) -> Path:
    """Generate, compile and zip ``model`` into the FMU file ``path``; return ``path``.

    Parameters
    ----------
    model : FmuModel
        What to build.
    path : Path
        The .fmu file (written aside, then renamed).
    stop_time, dt : float
        DefaultExperiment stop time and the controller period, s.
    compiler : str, optional
        C compiler (default ``$CC`` or ``gcc``).
    """
    generated = _generated_sources(model)
    wrapper = (TEMPLATES / WRAPPER_SOURCE).read_text()
    draft = model_description(model, "", stop_time, dt)
    digest = hashlib.sha256("\0".join([draft, wrapper, *generated.values()]).encode()).hexdigest()
    guid = "{" + "-".join((digest[:8], digest[8:12], digest[12:16], digest[16:20], digest[20:32])) + "}"
    sources = {WRAPPER_SOURCE: wrapper, "hsv_fmu_vars.h": _vars_header(model, guid, dt), **generated,
               **{h: (TEMPLATES / "fmi2" / h).read_text() for h in FMI_HEADERS}}
    cc = compiler or os.environ.get("CC", "gcc")
    folder = platform_folder()
    with tempfile.TemporaryDirectory() as tmp:
        for name, text in sources.items():
            (Path(tmp) / name).write_text(text)
        lib = Path(tmp) / f"{model.identifier}.so"
        run_compiler([cc, *CFLAGS, "-I", tmp, WRAPPER_SOURCE, "hsv_fmu_generated.c", "-o", str(lib), "-lm"],
                     model.identifier, cwd=Path(tmp))
        entries = {"modelDescription.xml": model_description(model, guid, stop_time, dt).encode(),
                   f"binaries/{folder}/{model.identifier}.so": lib.read_bytes(),
                   **{f"sources/{n}": t.encode() for n, t in sorted(sources.items())}}
    with new_file(path) as f, zipfile.ZipFile(f, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in entries.items():
            info = zipfile.ZipInfo(name, ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o755 if name.endswith(".so") else 0o644) << 16
            z.writestr(info, data)
    return path


def command_table(scenario: Scenario, options: SimulationOptions, run: int = 0):
    """(names, rows) of the closed-loop FMU's inputs over the run, in FMPy's input-file layout.

    A command step appears as two rows at the time of the first controller sample that sees it
    (FMPy takes the value after the event there, and holds it between rows); the multipliers
    appear on their own grid, where FMPy's linear interpolation equals the simulation's.

    Parameters
    ----------
    scenario : Scenario
        Commands and duration.
    options : SimulationOptions
        ``nominal``, ``seed`` and uncertainty statistics of the multipliers; the controller period.
    run : int
        Which kappa schedule of the scenario.
    """
    dt = options.controller.dt
    n = int(round(scenario.duration / dt))
    schedule = scenario.runs[run]
    t = np.arange(n + 1) * dt  # the samples, as the simulation computes them
    V_c, gamma_c = command_steps(t, scenario.reference)
    cmd = np.vstack([V_c, gamma_c, schedule.value(t)])
    t_u, p_u = uncertainty_realization(scenario.duration, options)
    events = set((np.flatnonzero(np.any(np.diff(cmd, axis=1) != 0, axis=0)) + 1).tolist())
    times = [(t[k], k) for k in sorted(events | {0, n})]
    if not options.nominal:
        grid = t_u[t_u < t[n]]
        taken = {float(x) for x, _ in times}
        times += [(g, None) for g in grid if all(abs(g - x) > 1e-9 for x in taken)]
    times.sort(key=lambda r: r[0])

    def row(time, k_cmd):
        p = [float(np.interp(time, t_u, p_u[:, j])) for j in range(p_u.shape[1])]
        return [float(time), *cmd[:, k_cmd].tolist(), *p]

    rows = []
    for time, k in times:
        if k is None:  # a multiplier grid point: the command in force there
            k = int(np.searchsorted(t, time, side="right")) - 1
            rows.append(row(time, k))
        elif k in events:
            rows += [row(time, k - 1), row(time, k)]
        else:
            rows.append(row(time, k))
    return ("time", "V_cmd", "gamma_cmd", "kappa_cmd") + options.uncertainty.parameters, rows


def write_command_file(path: Path, scenario: Scenario, options: SimulationOptions, run: int = 0) -> Path:
    """Write :func:`command_table` as FMPy's input CSV (shortest round-trip decimals) to ``path``.

    Parameters
    ----------
    path : Path
        The CSV file.
    scenario, options, run :
        As for :func:`command_table`.
    """
    names, rows = command_table(scenario, options, run)
    lines = [",".join(names)] + [",".join(_fmt(x) for x in r) for r in rows]
    write_file(path, "\n".join(lines) + "\n")
    return path


def export_fmus(out_dir, scenario: Scenario, options: SimulationOptions = SimulationOptions(),
                force: bool = False, study_text: Optional[str] = None) -> ExportReport:
    """Write ``hsv_plant.fmu``, ``hsv_controller.fmu``, ``hsv_closed_loop.fmu`` and the command file(s).

    The folder is written like ``export-c``'s (:mod:`hsv_casadi.core.output_folder`): checked before
    any work, staged aside and moved into place only when everything succeeded, with a manifest;
    a folder holding files this tool did not write is refused unless ``force``, and even then only
    the tool's own files are replaced.

    Parameters
    ----------
    out_dir : path
        Output folder (created).
    scenario : Scenario
        Initial trim (its first run's kappa), commands and duration (the DefaultExperiment stop time).
    options : SimulationOptions
        Controller kind and settings, vehicle, ``nominal`` / ``seed`` of the multipliers in the command file,
        and the parameter set of the multipliers (``uncertainty.parameters``: the plant's and the closed
        loop's multiplier variables and the command file's columns).
    force : bool
        Accept a non-empty folder that is not an export, and replace edited owned files.
    study_text : str, optional
        The resolved study file (``hsv export-fmu --study``), recorded in the manifest with its SHA-256.

    Returns
    -------
    ExportReport
        ``written``: the files written (a scenario with several runs gets one command file per run,
        and for runs after the first the start values (their own trim) to pass to ``fmpy simulate
        --start-values``; with the baseline controller (gains designed at the first run's trim)
        only the first run's).
    """
    # A controller designed at one trim (the baseline) reproduces only the run the FMUs start from.
    runs = range(1 if controller_entry(options.controller_kind).needs_trim else len(scenario.runs))
    names = [f"{n}.fmu" for n in FMU_NAMES] + [_command_name(scenario, i) for i in runs] + [
        _start_values_name(scenario, i) for i in runs if i > 0]
    dt = options.controller.dt
    periods = scenario.duration / dt
    if abs(periods - round(periods)) > 1e-9 * max(1.0, periods) or round(periods) < 1:
        raise UsageError(f"--duration = {scenario.duration:g} s must be a whole number (>= 1) of controller periods "
                         f"of {dt:g} s: doStep advances whole periods")
    with prepare_export(out_dir, names, force, command="export-fmu") as stage:
        _write_fmus(stage.path, scenario, options, runs)
        return stage.commit({"tool": "hsv-casadi", "version": importlib.metadata.version("hsv-casadi"),
                             "command": "export-fmu", "scenario": scenario.name, "duration_s": scenario.duration,
                             "controller": options.controller_kind, "nominal": options.nominal, "seed": options.seed,
                             **({} if options.uncertainty.parameters == PAPER_PARAMETERS
                                else {"uncertain_parameters": list(options.uncertainty.parameters)}),
                             "vehicle_params": dataclasses.asdict(options.params), **study_provenance(study_text)})


def _write_fmus(out: Path, scenario: Scenario, options: SimulationOptions, runs) -> None:
    dt = options.controller.dt
    ref = scenario.reference
    kappa0 = float(scenario.runs[0].initial)
    point = trim(ref.V0, scenario.altitude, ref.gamma0, kappa0, params=options.params, aero=options.aero)
    ctrl = controller_for(point, options)
    models = [plant_fmu(options, point),
              controller_fmu(options, point, ctrl, kappa0, ref.V0, ref.gamma0),
              closed_loop_fmu(options, point, ctrl, kappa0, ref.V0, ref.gamma0)]
    for m in models:
        build_fmu(m, out / f"{m.identifier}.fmu", scenario.duration, dt)
    for i in runs:
        write_command_file(out / _command_name(scenario, i), scenario, options, i)
        if i > 0:  # other runs start from their own trim: the start values to pass to FMPy
            p = trim(ref.V0, scenario.altitude, ref.gamma0, scenario.runs[i].initial, params=options.params,
                     aero=options.aero)
            pairs = [(v.name, v.start) for v in _trim_parameters(p, float(scenario.runs[i].initial), ref.V0, ref.gamma0)]
            _write_start_values(out / _start_values_name(scenario, i), pairs)


def _command_name(scenario: Scenario, run: int) -> str:
    return f"{scenario.name}_inputs.csv" if run == 0 else f"{scenario.name}_run{run + 1}_inputs.csv"


def _start_values_name(scenario: Scenario, run: int) -> str:
    return f"{scenario.name}_run{run + 1}_start_values.txt"


def _write_start_values(path: Path, pairs) -> Path:
    write_file(path, " ".join(f"{n} {_fmt(v)}" for n, v in pairs) + "\n")
    return path


def fmpy_command(out_dir, scenario: Scenario) -> str:
    """The FMPy command line that flies the exported closed loop through the scenario's first run.

    Parameters
    ----------
    out_dir : path
        The export folder.
    scenario : Scenario
        Names the command file; its duration is the stop time.
    """
    out = Path(out_dir)
    return (f"fmpy simulate {out / 'hsv_closed_loop.fmu'} --input-file {out / _command_name(scenario, 0)} "
            f"--stop-time {scenario.duration:g}")


__all__ = ["FMU_NAMES", "FmuModel", "Variable", "build_fmu", "closed_loop_fmu", "command_table", "controller_fmu",
           "export_fmus", "fmpy_command", "model_description", "plant_fmu", "write_command_file"]
