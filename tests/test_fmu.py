"""hsv export-fmu: three FMI 2.0 co-simulation FMUs that FMPy validates and that fly like hsv simulate."""
import dataclasses
import hashlib
import json
import math
import subprocess
import zipfile

import numpy as np
import pytest

from hsv_casadi.cli import main
from hsv_casadi.control.references import command_steps
from hsv_casadi.core.model import STATE_NAMES, vehicle_model
from hsv_casadi.export.fmu import TEMPLATES, export_fmus
from sims import SCENARIOS, SimulationOptions, simulate_scenario
from sims.closed_loop import plant_step_function
from sims.scenarios import controller_for
from sims.study import Study

# fmpy is in the test extra: without it this module fails to import (an error, never a skip).
import fmpy  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.simulation import Input  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from tests.ctools import require  # noqa: E402


@pytest.fixture(autouse=True)
def _c_tools():
    """Every FMU test builds or loads C code: a missing gcc fails it loudly (``.ci/run`` installs gcc)."""
    require("gcc")


DURATION = 120.0  # s: past the first V and gamma steps (100 s); 800 s is checked by hand (docs/FIDELITY.md)
NAMES = ("hsv_plant", "hsv_controller", "hsv_closed_loop")


def _scenario(duration):
    return dataclasses.replace(SCENARIOS["paper-case2"], duration=duration)


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    """Export once per configuration: (duration, nominal, controller) -> folder."""
    made = {}

    def get(duration=DURATION, nominal=True, controller="l1"):
        key = (duration, nominal, controller)
        if key not in made:
            out = tmp_path_factory.mktemp("fmu")
            options = SimulationOptions(nominal=nominal, seed=3, controller_kind=controller)
            export_fmus(out, _scenario(duration), options)
            made[key] = out
        return made[key]

    return get


def _simulate(path, **kw):
    return fmpy.simulate_fmu(str(path), **kw)


def _inputs(folder):
    return fmpy.read_csv(str(folder / "paper-case2_inputs.csv"))


def test_fmus_pass_fmpy_validation_and_declare_the_interface(exports):
    out = exports()
    for name in NAMES:
        assert validate_fmu(str(out / f"{name}.fmu")) == [], name
        with zipfile.ZipFile(out / f"{name}.fmu") as z:
            files = set(z.namelist())
            modes = {i.filename: i.external_attr >> 16 for i in z.infolist()}
        assert {f"binaries/linux64/{name}.so", "modelDescription.xml", "sources/hsv_fmi2_cs.c",
                "sources/hsv_fmu_generated.c"} <= files
        # unpacked by a tool that keeps zip modes (unzip, FMPy): the library executable, the rest read-only data
        assert modes == {f: 0o755 if f.endswith(".so") else 0o644 for f in files}
    md = {n: fmpy.read_model_description(str(out / f"{n}.fmu")) for n in NAMES}

    def names(m, causality):
        return {v.name for v in m.modelVariables if v.causality == causality}

    assert names(md["hsv_plant"], "input") == {"beta_c", "delta_e", "phi"}
    assert {"V", "h", "alpha", "gamma", "q", "theta", "beta", "dynamic_pressure", "thrust"} <= names(
        md["hsv_plant"], "output")
    assert {"eps_CL_alpha", "eps_CD_alpha", "eps_CM_alpha", "eps_CM_q", "eps_CM_delta_e", "V_0", "h_0"} <= names(
        md["hsv_plant"], "parameter")
    assert names(md["hsv_controller"], "input") == {"V", "h", "alpha", "gamma", "q", "V_cmd", "gamma_cmd", "kappa_cmd"}
    assert {"beta_c", "delta_e", "phi", "V_r", "gamma_r"} <= names(md["hsv_controller"], "output")
    assert {"V_cmd", "gamma_cmd", "kappa_cmd"} <= names(md["hsv_closed_loop"], "input")
    assert {"V", "gamma", "V_r", "gamma_r", "alpha", "h", "q", "beta_c", "delta_e", "phi", "dynamic_pressure"} <= names(
        md["hsv_closed_loop"], "output")
    var = {v.name: v for v in md["hsv_closed_loop"].modelVariables}
    assert var["V"].unit == "m/s" and var["gamma"].unit == "rad" and var["dynamic_pressure"].unit == "Pa"
    assert var["V_0"].variability == "fixed" and float(var["V_0"].start) == pytest.approx(4590.28)
    units = {u.name: u for u in md["hsv_closed_loop"].unitDefinitions}
    assert units["Pa"].baseUnit.kg == 1 and units["Pa"].baseUnit.m == -1 and units["Pa"].baseUnit.s == -2
    assert md["hsv_closed_loop"].defaultExperiment.stepSize == "0.001"


def test_command_file_gives_the_simulation_commands_at_every_sample(exports):
    """FMPy's own interpolation of the CSV, at the samples around each step, equals command_steps."""
    sig = _inputs(exports())
    table = np.stack([sig[n] for n in ("V_cmd", "gamma_cmd", "kappa_cmd")])
    scenario = _scenario(DURATION)
    k = np.concatenate([np.arange(kk - 3, kk + 4) for kk in (0, 100000, 120000)])
    k = k[(k >= 0) & (k <= 120000)]
    t = k * 1e-3
    V_c, gamma_c = command_steps(t, scenario.reference)
    kappa_c = scenario.runs[0].value(t)
    md = fmpy.read_model_description(str(exports() / "hsv_closed_loop.fmu"))
    assert {v.name for v in md.modelVariables if v.variability == "discrete" and v.causality == "input"} == {
        "V_cmd", "gamma_cmd", "kappa_cmd"}  # so FMPy holds them, as below
    got = np.stack([Input.interpolate(ti, sig["time"], table, discrete=True, after_event=True)[0] for ti in t],
                   axis=1)
    np.testing.assert_array_equal(got, np.vstack([V_c, gamma_c, kappa_c]))
    assert np.count_nonzero(sig["time"] == 100.0) == 2  # the step as a repeated time row


def test_closed_loop_reproduces_hsv_simulate_nominal(exports):
    """Default FMPy run (its own output interval), final running maxima = the simulation's metrics."""
    res = _simulate(exports() / "hsv_closed_loop.fmu", input=_inputs(exports()), stop_time=DURATION)
    m = simulate_scenario(_scenario(DURATION), SimulationOptions(nominal=True), progress=False).metrics[0]
    assert res["time"][-1] == pytest.approx(DURATION)
    assert res["max_abs_V_error"][-1] == pytest.approx(m["max_abs_V_error_mps"], rel=1e-6)
    assert math.degrees(res["max_abs_gamma_error"][-1]) == pytest.approx(m["max_abs_gamma_error_deg"], rel=1e-6)
    assert m["max_abs_V_error_mps"] > 0.1  # the step happened: the comparison is not of two zeros


def test_closed_loop_reproduces_a_seeded_run_at_the_controller_rate(exports):
    """Time-varying multipliers (inputs on their 0.1-s grid, interpolated by FMPy), communicating every 1 ms."""
    folder = exports(duration=8.0, nominal=False)
    res = _simulate(folder / "hsv_closed_loop.fmu", input=_inputs(folder), stop_time=8.0, output_interval=1e-3)
    sim = simulate_scenario(_scenario(8.0), SimulationOptions(nominal=False, seed=3), progress=False)
    m, hist = sim.metrics[0], sim.runs[0].history
    assert res["max_abs_V_error"][-1] == pytest.approx(m["max_abs_V_error_mps"], rel=1e-6)
    assert math.degrees(res["max_abs_gamma_error"][-1]) == pytest.approx(m["max_abs_gamma_error_deg"], rel=1e-6)
    # the samples themselves, on the simulation's 20-Hz history grid
    idx = np.round(hist["t"] / 1e-3).astype(int)
    for name in ("V", "gamma", "alpha", "q", "delta_e", "phi", "beta_c"):
        np.testing.assert_allclose(res[name][idx], hist[name], rtol=1e-9, atol=1e-12, err_msg=name)


def test_closed_loop_with_the_baseline_controller(exports):
    folder = exports(duration=5.0, controller="baseline")
    res = _simulate(folder / "hsv_closed_loop.fmu", input=_inputs(folder), stop_time=5.0, output_interval=1e-3)
    hist = simulate_scenario(_scenario(5.0), SimulationOptions(nominal=True, controller_kind="baseline"),
                             progress=False).runs[0].history
    idx = np.round(hist["t"] / 1e-3).astype(int)
    for name in ("V", "alpha", "delta_e", "V_r"):
        np.testing.assert_allclose(res[name][idx], hist[name], rtol=1e-9, atol=1e-12, err_msg=name)


def test_plant_alone_holds_trim_and_steps_like_plant_step_function(case2_trim, exports):
    path = exports() / "hsv_plant.fmu"
    point = case2_trim
    held = _simulate(path, stop_time=1.0)  # no input file: the inputs keep their start values, the trim input
    for i, name in enumerate(STATE_NAMES[:5]):
        np.testing.assert_allclose(held[name], point.x[i], rtol=1e-9, atol=1e-9, err_msg=name)
    # An elevator doublet against the RK4 step the simulations use, and the force outputs against the model.
    dtype = [("time", float), ("beta_c", float), ("delta_e", float), ("phi", float)]
    u0 = point.u
    sig = np.array([(0.0, u0[0], u0[1], u0[2]), (0.2, u0[0], u0[1], u0[2]), (0.2, u0[0], u0[1] + 0.01, u0[2]),
                    (0.5, u0[0], u0[1] + 0.01, u0[2]), (0.5, u0[0], u0[1] - 0.01, u0[2]),
                    (1.0, u0[0], u0[1] - 0.01, u0[2])], dtype=dtype)
    res = _simulate(path, input=sig, stop_time=1.0, output_interval=1e-3)
    step = plant_step_function(SimulationOptions().params, SimulationOptions().aero, 1e-3, 1)
    forces = vehicle_model().forces
    x = np.array(point.x, float)
    ones = np.ones(5)
    for k in range(1000):
        t = k * 1e-3
        u = np.array([u0[0], u0[1] + (0.01 if 0.2 <= t < 0.5 else (-0.01 if t >= 0.5 else 0.0)), u0[2]])
        if k % 100 == 0:
            assert res["V"][k] == pytest.approx(x[0], rel=1e-12) and res["alpha"][k] == pytest.approx(x[2], rel=1e-10)
            f = forces(x, u, ones)
            assert res["dynamic_pressure"][k] == pytest.approx(float(f[5]), rel=1e-12)
        x = np.asarray(step(x, u, ones)).ravel()
    assert res["alpha"][-1] == pytest.approx(x[2], rel=1e-9)
    assert abs(res["q"][-1] - point.x[4]) > 1e-4  # the doublet moved the vehicle


def test_controller_alone_responds_to_a_command_like_its_step_function(case2_trim, exports):
    path = exports() / "hsv_controller.fmu"
    point = case2_trim
    names = ("V", "h", "alpha", "gamma", "q", "V_cmd", "gamma_cmd", "kappa_cmd")
    base = (*point.x[:5], 4590.28, 0.0, 0.2)
    stepped = (*point.x[:5], 4690.28, 0.0, 0.2)
    sig = np.array([(0.0, *base), (0.5, *base), (0.5, *stepped), (2.0, *stepped)],
                   dtype=[("time", float)] + [(n, float) for n in names])
    res = _simulate(path, input=sig, stop_time=2.0, output_interval=1e-3)
    ctrl = controller_for(point, SimulationOptions())
    c = ctrl.initial_state(point.x, point.u, 0.2, 4590.28, 0.0)
    x = np.array(point.x, float)
    for k in range(2000):
        V_c = 4690.28 if k >= 500 else 4590.28
        c_next, u, aux = ctrl.step(c, x, V_c, 0.0, 0.2)
        if k % 50 == 0 or k == 1999:
            np.testing.assert_allclose([res["beta_c"][k], res["delta_e"][k], res["phi"][k]], np.asarray(u).ravel(),
                                       rtol=1e-9)  # compiled C against the VM
            assert res["V_r"][k] == pytest.approx(float(aux[0]), rel=1e-12)
        c = np.asarray(c_next).ravel()
    assert res["beta_c"][0] == pytest.approx(point.u[0], rel=1e-9)  # at rest on the trim
    assert res["V_r"][-1] > 4590.28 + 1e-3 and res["beta_c"][-1] > res["beta_c"][499] + 1e-4  # it responds


def test_step_size_not_a_multiple_of_the_period_is_rejected(exports):
    messages = []
    with pytest.raises(FMICallException, match="fmi2DoStep"):
        _simulate(exports() / "hsv_plant.fmu", stop_time=0.01, output_interval=1.5e-3,
                  logger=lambda *a: messages.append(a[-1].decode()))
    assert any("0.0015 s is not a whole multiple of the controller period 0.001 s" in m for m in messages)
    ok = _simulate(exports() / "hsv_plant.fmu", stop_time=0.01, output_interval=2e-3)  # whole periods are fine
    assert ok["time"][-1] == pytest.approx(0.01)


_DRIVER = r"""
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include "fmi2Functions.h"
static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...) {
    (void)e; (void)n; (void)s; (void)c; (void)m;
}
#define GET(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name); if (!name) return 10;
int main(int argc, char **argv) {
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) return 9;
    GET(fmi2Instantiate) GET(fmi2FreeInstance) GET(fmi2SetupExperiment) GET(fmi2EnterInitializationMode)
    GET(fmi2ExitInitializationMode) GET(fmi2DoStep) GET(fmi2GetReal) GET(fmi2SetReal) GET(fmi2Reset)
    GET(fmi2Terminate)
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    unsigned n = (unsigned)atoi(argv[3]);
    fmi2ValueReference vr[512];
    double y[512];
    for (unsigned i = 0; i < n; ++i) vr[i] = i;
    if (fmi2Instantiate("bad", fmi2CoSimulation, "{not-the-guid}", "", &cb, fmi2False, fmi2False)) return 8;
    for (int round = 0; round < 2; ++round) {
        fmi2Component c = fmi2Instantiate("leak", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2False);
        if (!c) return 1;
        for (int r = 0; r < 2; ++r) {
            if (fmi2SetupExperiment(c, fmi2False, 0, 0, fmi2False, 0) != fmi2OK) return 2;
            if (fmi2EnterInitializationMode(c) != fmi2OK || fmi2ExitInitializationMode(c) != fmi2OK) return 3;
            for (int k = 0; k < 3; ++k)
                if (fmi2DoStep(c, k * 0.002, 0.002, fmi2True) != fmi2OK) return 4;
            if (fmi2DoStep(c, 0.006, 0.0015, fmi2True) == fmi2OK) return 5; /* not a whole period */
            if (fmi2GetReal(c, vr, n, y) != fmi2OK) return 6;
            if (fmi2Reset(c) != fmi2OK) return 7;
        }
        fmi2Terminate(c);
        fmi2FreeInstance(c);
    }
    dlclose(lib);
    return 0;
}
"""


def test_instantiate_reset_free_leak_nothing(exports, tmp_path):
    require("valgrind")  # .ci/run installs it: a missing valgrind fails, never skips
    (tmp_path / "driver.c").write_text(_DRIVER)
    subprocess.run(["gcc", "-std=c99", "-O0", "-g", "-I", str(TEMPLATES / "fmi2"), str(tmp_path / "driver.c"), "-o",
                    str(tmp_path / "driver"), "-ldl"], check=True)
    for name in NAMES:
        fmu = exports() / f"{name}.fmu"
        with zipfile.ZipFile(fmu) as z:
            z.extract(f"binaries/linux64/{name}.so", tmp_path)
        md = fmpy.read_model_description(str(fmu))
        res = subprocess.run(["valgrind", "--leak-check=full", "--errors-for-leak-kinds=definite,indirect,possible",
                              "--error-exitcode=99", str(tmp_path / "driver"),
                              str(tmp_path / "binaries" / "linux64" / f"{name}.so"), md.guid,
                              str(len(md.modelVariables))], capture_output=True, text=True)
        assert res.returncode == 0, f"{name}: exit {res.returncode}\n{res.stderr[-3000:]}"
        assert "definitely lost: 0 bytes" in res.stderr or "no leaks are possible" in res.stderr


def test_cli_writes_refuses_a_users_file_and_reexports_over_its_own(tmp_path, capsys):
    """export-fmu follows export-c's folder rules: its own earlier export is replaced, a user's file never."""
    assert main(["export-fmu", "--out", str(tmp_path), "--nominal", "--duration", "1"]) == 0
    printed = capsys.readouterr().out
    assert f"fmpy simulate {tmp_path / 'hsv_closed_loop.fmu'} --input-file" in printed
    names = {p.name for p in tmp_path.iterdir()}
    assert names == {"hsv_plant.fmu", "hsv_controller.fmu", "hsv_closed_loop.fmu", "paper-case2_inputs.csv",
                     "hsv-export.json"}
    # the manifest records the study the FMUs were made from: the flags' study (nominal, 1 s), as export-c's does
    manifest = json.loads((tmp_path / "hsv-export.json").read_text())
    study = Study.from_text(manifest["study"])
    assert manifest["study_sha256"] == hashlib.sha256(manifest["study"].encode()).hexdigest()
    assert study.scenario.duration == 1.0 and study.options.nominal and study.scenario.name == "paper-case2"
    assert main(["export-fmu", "--out", str(tmp_path), "--nominal", "--duration", "1"]) == 0  # over its own export
    assert {p.name for p in tmp_path.iterdir()} == names
    mine = tmp_path / "new"
    mine.mkdir()
    (mine / "hsv_plant.fmu").write_bytes(b"mine")
    before = {p.name: p.read_bytes() for p in mine.iterdir()}
    capsys.readouterr()
    assert main(["export-fmu", "--out", str(mine), "--nominal", "--duration", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--out" in err[0]
    assert {p.name: p.read_bytes() for p in mine.iterdir()} == before


@pytest.mark.parametrize("argv, needle", [
    (["--duration", "0"], "--duration"),
    (["--duration", "1e9"], "--duration"),
    (["--seed", "-1"], "--seed"),
    (["--duration", "1.0005"], "--duration"),
    (["--set", "nozzle_armm=2"], "nozzle_armm"),
])
def test_cli_bad_inputs_are_one_line_exit_2(tmp_path, capsys, argv, needle):
    assert main(["export-fmu", "--out", str(tmp_path / "new"), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]
    assert not (tmp_path / "new").exists()


def test_cli_out_is_a_file(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("mine")
    assert main(["export-fmu", "--out", str(f), "--duration", "1"]) == 2
    assert "--out" in capsys.readouterr().err and f.read_text() == "mine"


def test_other_runs_of_a_scenario_fly_from_their_start_values(tmp_path):
    """paper-case1 run 3 (kappa = 0.6): its command file and its own trim as FMPy start values."""
    sc = dataclasses.replace(SCENARIOS["paper-case1"], duration=2.0)
    export_fmus(tmp_path, sc, SimulationOptions(nominal=True))
    words = (tmp_path / "paper-case1_run3_start_values.txt").read_text().split()
    start = {n: float(v) for n, v in zip(words[::2], words[1::2])}
    res = _simulate(tmp_path / "hsv_closed_loop.fmu", input=fmpy.read_csv(str(tmp_path / "paper-case1_run3_inputs.csv")),
                    start_values=start, stop_time=2.0, output_interval=1e-3)
    hist = simulate_scenario(sc, SimulationOptions(nominal=True), progress=False).runs[2].history
    idx = np.round(hist["t"] / 1e-3).astype(int)
    assert start["kappa_0"] == 0.6 and abs(start["alpha_0"] - hist["alpha"][0]) < 1e-12
    for name in ("alpha", "delta_e", "phi", "kappa_f"):
        np.testing.assert_allclose(res[name][idx], hist[name], rtol=1e-9, atol=1e-12, err_msg=name)


def test_public_functions_of_the_fmu_module_document_their_arguments():
    import inspect

    import hsv_casadi.export.fmu as module
    for name in module.__all__:
        fn = getattr(module, name)
        if inspect.isfunction(fn):
            doc = inspect.getdoc(fn) or ""
            assert doc, name
            assert all(a in doc for a in inspect.signature(fn).parameters), name


# ------------------------------------------------------------------------------- start time, reset, parameters

def _slave(path):
    """A co-simulation instance of the FMU at ``path`` through FMPy's low-level API, and its value references."""
    from fmpy.fmi2 import FMU2Slave

    md = fmpy.read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(str(path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="test")
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


def _fly(fmu, vr, start, n, dt=1e-3, inputs=lambda k: {}, outputs=("V", "gamma", "alpha", "q", "beta_c", "delta_e"),
         params=None):
    """setupExperiment at ``start``, ``params`` set, initialize, then ``n`` steps of ``dt`` with ``inputs(k)`` set
    before step k."""
    fmu.setupExperiment(startTime=start)
    for name, value in (params or {}).items():
        fmu.setReal([vr[name]], [value])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    rows = []
    for k in range(n):
        for name, value in inputs(k).items():
            fmu.setReal([vr[name]], [value])
        fmu.doStep(currentCommunicationPoint=start + k * dt, communicationStepSize=dt)
        rows.append(fmu.getReal([vr[o] for o in outputs]))
    return np.array(rows)


def _speed_step(k):
    return {"V_cmd": 4590.28 + (50.0 if k >= 200 else 0.0), "gamma_cmd": 0.0, "kappa_cmd": 0.2}


def test_closed_loop_started_at_another_time_flies_the_same_run(exports):
    """A start time of 30 s (setupExperiment and FMPy's simulate_fmu) gives the run that starts at 0: the FMU
    counts its controller periods from the start time, not from t = 0."""
    path = exports() / "hsv_closed_loop.fmu"
    fmu, vr = _slave(path)
    fmu.instantiate()
    try:
        at0 = _fly(fmu, vr, 0.0, 600, inputs=_speed_step)
        fmu.reset()
        at30 = _fly(fmu, vr, 30.0, 600, inputs=_speed_step)
    finally:
        fmu.terminate()
        fmu.freeInstance()
    np.testing.assert_array_equal(at30, at0)
    assert np.ptp(at0[:, 4]) > 2e-6  # the step moved the throttle (measured 6.2e-6 in 0.4 s through F_V)
    late = _simulate(path, start_time=30.0, stop_time=30.5, output_interval=1e-3)
    early = _simulate(path, start_time=0.0, stop_time=0.5, output_interval=1e-3)
    assert late["time"][0] == pytest.approx(30.0) and late["time"].size == early["time"].size
    for name in ("V", "gamma", "alpha", "q", "delta_e"):
        np.testing.assert_array_equal(late[name], early[name], err_msg=name)


def test_a_parameter_that_makes_the_initial_state_not_finite_fails_initialization(exports):
    """fmi2SetReal takes any double; fmi2ExitInitializationMode refuses an initial state that is not finite (here
    from alpha_0 = NaN) with an error, instead of stepping NaN.  The instance gets callbacks of its own: after a
    simulate_fmu(logger=...) in the same process (an earlier test), an instance on FMPy's default callbacks died with
    an illegal instruction when the FMU logged (observed with FMPy's logger proxy; not the FMU's state)."""
    errors = []
    callbacks = _own_callbacks(errors)
    fmu, vr = _slave(exports() / "hsv_closed_loop.fmu")
    fmu.instantiate(callbacks=callbacks)
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.setReal([vr["alpha_0"]], [float("nan")])
        fmu.enterInitializationMode()
        with pytest.raises(FMICallException):
            fmu.exitInitializationMode()
        assert errors == [3]  # one message, at fmi2Error
    finally:
        fmu.freeInstance()


def _own_callbacks(errors):
    """FMI callbacks of the test's own (see the test above): statuses of the FMU's messages go to ``errors``."""
    from fmpy import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                           fmi2CallbackLoggerTYPE)

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, category, message: errors.append(status))
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return callbacks


def test_after_a_step_that_went_non_finite_a_reset_instance_flies_like_a_new_one(exports):
    """A NaN drag multiplier makes the next state non-finite from its first entry (V) on: fmi2DoStep refuses it
    (error); after fmi2Reset the same instance initializes and flies bit for bit like a fresh one (nothing of the
    failed step is read again, the rejected next state included)."""
    errors = []
    callbacks = _own_callbacks(errors)
    path = exports() / "hsv_closed_loop.fmu"
    fresh, vr = _slave(path)
    fresh.instantiate(callbacks=callbacks)
    try:
        expected = _fly(fresh, vr, 0.0, 50, inputs=_speed_step)
    finally:
        fresh.terminate()
        fresh.freeInstance()
    fmu, vr = _slave(path)
    fmu.instantiate(callbacks=callbacks)
    try:
        _fly(fmu, vr, 0.0, 5, inputs=_speed_step)
        fmu.setReal([vr["eps_CD_alpha"]], [float("nan")])
        with pytest.raises(FMICallException):
            fmu.doStep(currentCommunicationPoint=0.005, communicationStepSize=1e-3)
        assert errors == [3]
        fmu.reset()
        again = _fly(fmu, vr, 0.0, 50, inputs=_speed_step)
    finally:
        fmu.freeInstance()
    np.testing.assert_array_equal(again, expected)


def test_reset_then_rerun_equals_the_first_run(exports):
    """fmi2Reset brings every variable back to its start value: the run after it equals the first bit for bit, also
    after a run from another initial alpha (a fixed parameter) that left the trim far behind (a 500 m/s command)."""
    fmu, vr = _slave(exports() / "hsv_closed_loop.fmu")
    fmu.instantiate()
    try:
        first = _fly(fmu, vr, 0.0, 400, inputs=_speed_step)
        fmu.reset()
        other = _fly(fmu, vr, 0.0, 400, params={"alpha_0": 0.0323},
                     inputs=lambda k: {"V_cmd": 5090.28, "gamma_cmd": 0.01, "kappa_cmd": 0.9} if k < 300 else {})
        fmu.reset()
        again = _fly(fmu, vr, 0.0, 400, inputs=lambda k: _speed_step(k) if k < 300 else {})
    finally:
        fmu.terminate()
        fmu.freeInstance()
    np.testing.assert_array_equal(again, first)
    assert other[0, 2] == pytest.approx(0.0323, abs=1e-6) and np.max(np.abs(other - first)) > 1e-4  # it did differ


@pytest.mark.parametrize("j", range(5))
def test_a_multiplier_parameter_reaches_the_plant_model(case2_trim, exports, j):
    """Setting Table 1 multiplier j (its FMU parameter, in eq. (42) order) to 1.2 through FMPy's start values gives
    the RK4 plant step with p[j] = 1.2 and the others 1 (a parameter that does not reach the model, or lands on
    another multiplier, fails)."""
    path = exports() / "hsv_plant.fmu"
    names = ("eps_CL_alpha", "eps_CD_alpha", "eps_CM_alpha", "eps_CM_q", "eps_CM_delta_e")
    point = case2_trim
    res = _simulate(path, stop_time=0.3, output_interval=1e-3, start_values={names[j]: 1.2})
    p = np.ones(5)
    p[j] = 1.2
    step = plant_step_function(SimulationOptions().params, SimulationOptions().aero, 1e-3, 1)
    x = np.array(point.x, float)
    nominal = x.copy()
    for k in range(300):
        x = np.asarray(step(x, point.u, p)).ravel()
        nominal = np.asarray(step(nominal, point.u, np.ones(5))).ravel()
    for i, name in enumerate(("V", "h", "alpha", "gamma", "q")):
        assert res[name][-1] == pytest.approx(x[i], rel=1e-10, abs=1e-13), name
    assert max(abs(res[n][-1] - nominal[i]) for i, n in enumerate(("V", "alpha", "gamma", "q"))) > 1e-8


def test_closed_loop_of_the_scheduled_design_builds_strictly_and_flies_the_envelope_sweep_like_python(tmp_path,
                                                                                                     monkeypatch):
    """l1-scheduled with every schedule on (the study's defaults), compiled with -Wextra -Werror: the FMU
    flies the whole sweep (5250 m/s, 50 km) bit for bit like hsv simulate at its 20-Hz samples."""
    from hsv_casadi.export import fmu
    from sims.study import Study
    from tests.ctools import largest_relative_difference

    monkeypatch.setattr(fmu, "CFLAGS", fmu.CFLAGS + ("-Wextra", "-Werror"))
    study = Study.from_scenario("envelope-sweep")
    options = dataclasses.replace(study.options, nominal=True)
    assert options.controller_kind == "l1-scheduled"
    export_fmus(tmp_path, study.scenario, options)
    duration = study.scenario.duration
    res = _simulate(tmp_path / "hsv_closed_loop.fmu", input=fmpy.read_csv(str(tmp_path / "envelope-sweep_inputs.csv")),
                    stop_time=duration, output_interval=0.05)
    sim = simulate_scenario(study.scenario, options, progress=False)
    hist = sim.runs[0].history
    idx = np.round(hist["t"] / 0.05).astype(int)
    names = ("V", "h", "gamma", "alpha", "q", "delta_e", "phi", "beta_c")
    assert largest_relative_difference({n: res[n][idx] for n in names}, hist, names) <= 1e-12  # measured 0
    assert res["V"][-1] == pytest.approx(5250.0, abs=2.0) and res["h"][-1] == pytest.approx(50000.0, abs=300.0)
    assert res["max_abs_V_error"][-1] == pytest.approx(sim.metrics[0]["max_abs_V_error_mps"], rel=1e-12)
