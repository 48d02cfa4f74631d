"""hsv export-c: the standalone C builds warning-free and flies nominal paper-case2 like Python; the
header states the limits in force; the templates ship as package data."""
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hsv_casadi.cli import main
from hsv_casadi.core.model import STATE_NAMES
from hsv_casadi.core.output_folder import MANIFEST, read_manifest, sha256_file
from hsv_casadi.export.c_library import EXPORT_FILES, TEMPLATED_FILES, render, template_text
from sims import SCENARIOS, SimulationOptions, simulate_scenario
from tests.ctools import largest_relative_difference, require

STRICT_CFLAGS = "CFLAGS=-std=c99 -Wall -Wextra -Werror -O2"
HARNESS = Path(__file__).parent / "c" / "hsv_api_harness.c"


def build(folder):
    """``make`` an export with the strict flags; fails on any warning."""
    require("gcc", "make")
    res = subprocess.run(["make", "-C", str(folder), "CC=gcc", STRICT_CFLAGS], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "warning" not in (res.stdout + res.stderr).lower()


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    require("gcc", "make")
    out = tmp_path_factory.mktemp("export") / "lib"
    assert main(["export-c", "--out", str(out)]) == 0
    build(out)
    return out


def test_exported_files(exported):
    for name in EXPORT_FILES:
        assert (exported / name).stat().st_size > 0
    api = (exported / "hsv_api.h").read_text()
    assert "hsv_controller_init" in api and "hsv_controller_step" in api and "#define HSV_DT 0.001" in api
    assert "malloc" not in (exported / "hsv_api.c").read_text()
    assert "@{" not in "".join((exported / n).read_text() for n in TEMPLATED_FILES)
    manifest = read_manifest(exported)
    assert sorted(manifest["files"]) == sorted(EXPORT_FILES)
    assert all(sha256_file(exported / n) == h for n, h in manifest["files"].items())


def test_exported_example_matches_the_python_run(exported):
    run = subprocess.run([str(exported / "hsv_example")], capture_output=True, text=True, check=True)
    csv = np.genfromtxt(run.stdout.splitlines(), delimiter=",", names=True)
    py = simulate_scenario(SCENARIOS["paper-case2"], SimulationOptions(nominal=True), progress=False).runs[0].history
    assert len(csv) == len(py["t"]) == 16000
    np.testing.assert_allclose(csv["t"], py["t"], rtol=0, atol=1e-9)
    worst = largest_relative_difference(csv, py, STATE_NAMES + ("beta_c", "delta_e", "phi"))
    # Both run the same CasADi-generated expressions, so the result is bit for bit the same here; the
    # issue allows 1e-6 but asks any difference above 1e-12 to be explained, so fail above that.
    assert worst <= 1e-12, f"largest relative difference C vs Python: {worst:.3g}"


def test_exported_cmake_build(exported, tmp_path):
    require("cmake", "gcc")
    build_dir = tmp_path / "build"
    for cmd in (["cmake", "-S", str(exported), "-B", str(build_dir), "-DCMAKE_C_COMPILER=gcc"],
                ["cmake", "--build", str(build_dir)]):
        res = subprocess.run(cmd, capture_output=True, text=True)
        assert res.returncode == 0, res.stdout + res.stderr
    assert (build_dir / "hsv_example").exists()


def _define(header: str, name: str) -> str:
    m = re.search(rf"^#define {name} (\S+)", header, re.M)
    assert m, name
    return m.group(1)


def test_header_states_the_limits_in_force(tmp_path, capsys):
    out = tmp_path / "narrow"
    assert main(["export-c", "--out", str(out), "--set", "elevator_limit=0.2", "--set", "nozzle_limit=0.1"]) == 0
    api = (out / "hsv_api.h").read_text()
    readme = (out / "README.md").read_text()
    assert float(_define(api, "HSV_ELEVATOR_LIMIT")) == 0.2
    assert float(_define(api, "HSV_NOZZLE_LIMIT")) == 0.1
    assert "+-11.46 deg (0.2 rad)" in api and "+-5.73 deg (0.1 rad)" in api
    assert "+-11.46 deg (0.2 rad)" in readme
    assert "20 deg" not in api and "20°" not in api and "15 deg" not in api and "20 deg" not in readme
    assert float(_define(api, "HSV_ELEVATOR_RATE_LIMIT")) == pytest.approx(np.radians(60.0), rel=1e-15)
    assert "60 deg/s" in api and "40 deg/s" in api
    # ... and the generated code clips at those limits: a huge demand saturates at +-0.2 rad / +-0.1 rad.
    build(out)
    harness = tmp_path / "harness"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-I", str(out), str(HARNESS),
                    str(out / "libhsv.a"), "-lm", "-o", str(harness)], check=True)
    res = subprocess.run([str(harness)], input="allocate 1e9 0.5 1e5 1e5\nallocate -1e9 0.5 1e5 1e5\n",
                         capture_output=True, text=True, check=True)
    rows = [[float(v) for v in line.split()[2:]] for line in res.stdout.splitlines()]
    assert rows[0][:2] == [0.2, 0.1] and rows[1][:2] == [-0.2, -0.1]


def test_templates_refuse_missing_or_stale_values():
    with pytest.raises(ValueError, match="missing values"):
        render("README.md", {})
    with pytest.raises(ValueError, match="unused values"):
        render("Makefile", {"dt": "0.001"})
    assert "$(CC) $(CFLAGS)" in render("Makefile", {}) and "${CMAKE_CURRENT_SOURCE_DIR}" in render("CMakeLists.txt", {})
    assert "@{dt}" in template_text("hsv_api.h.in")


def test_a_non_editable_install_carries_the_templates(tmp_path):
    """``pip install`` of a copy of the sources (a wheel, not the tree) ships templates/*.in and renders them."""
    root = Path(__file__).resolve().parents[1]
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(root / name, src / name)
    for pkg in ("hsv_casadi", "allocation", "trim", "sims"):
        shutil.copytree(root / pkg, src / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    site = tmp_path / "site"
    res = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                          "--target", str(site), str(src)], capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    code = ("import hsv_casadi.export.c_library as e; from importlib import resources; print(e.__file__); "
            "print(' '.join(sorted(p.name for p in resources.files('hsv_casadi.export').joinpath('templates').iterdir()))); "
            "print(e.render('Makefile', {})[:40])")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                         env={**os.environ, "PYTHONPATH": str(site)})
    assert res.returncode == 0, res.stderr
    where, names, makefile = res.stdout.split("\n")[:3]
    assert Path(where).is_relative_to(site)  # the installed copy, not the editable source tree
    assert {f"{n}.in" for n in TEMPLATED_FILES} | {"generated_preamble.in"} <= set(names.split())
    assert makefile.startswith("# hsv-casadi standalone C library")


# ------------------------------------------------------------------ every exported function


def compile_harness(folder, target):
    """Link tests/c/hsv_api_harness.c against the export's libhsv.a."""
    require("gcc")
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-I", str(folder), str(HARNESS),
                    str(folder / "libhsv.a"), "-lm", "-o", str(target)], check=True)
    return target


def _random_calls(seed=7, n=60):
    """Seeded inputs for every API function, in flight-like ranges, as harness lines and Python tuples."""
    from hsv_casadi.core.params import UNCERTAINTY_BOUNDS
    rng = np.random.default_rng(seed)

    def state():
        return [rng.uniform(2000, 7000), rng.uniform(2e4, 6e4), rng.uniform(-0.1, 0.2), rng.uniform(-0.05, 0.05),
                rng.uniform(-0.1, 0.1), rng.uniform(0.0, 2.0), rng.uniform(-1, 1)]

    def control():
        return [rng.uniform(0, 2), rng.uniform(-0.3, 0.3), rng.uniform(-0.25, 0.25)]

    def multipliers():
        return [rng.uniform(lo, hi) for lo, hi in UNCERTAINTY_BOUNDS]

    def alloc():  # q_bar and T drawn from different ranges: swapping them changes every output
        return [rng.uniform(-2e6, 2e6), rng.uniform(0, 1), rng.uniform(1e4, 3e5), rng.uniform(3e5, 1.5e6)]

    calls = []
    for _ in range(n):
        calls.append(("dynamics", state() + control() + multipliers()))
        calls.append(("step", state() + control() + multipliers()))
        calls.append(("allocate", alloc()))
        calls.append(("qp", alloc() + [rng.uniform(-0.3, 0.3), rng.uniform(-0.25, 0.25), rng.choice([1e-3, 1e-2])]))
    for _ in range(3):  # a controller from a random trim-like start, stepped on random measurements
        x0 = state()
        calls.append(("init", x0 + control() + [rng.uniform(0, 1), x0[0], x0[3]]))
        for k in range(20):
            x = [v * (1 + rng.uniform(-1e-3, 1e-3)) for v in x0]
            cmd = [x0[0] + rng.uniform(-50, 50), rng.uniform(-0.02, 0.02), rng.uniform(0, 1)]
            calls.append(("ctrl" if k % 4 else "ctrl_noaux", x + cmd))
    return calls


def _python_results(calls):
    """The same calls on the CasADi Functions the export was generated from (default settings and constants)."""
    from allocation.closed_form import closed_form_allocation_function
    from allocation.qp import exact_allocation_function
    from hsv_casadi.control.controller import ControllerSettings, build_controller, init_function
    from hsv_casadi.core.model import vehicle_model
    from hsv_casadi.core.params import AeroCoefficients, VehicleParams
    from sims.closed_loop import plant_step_function
    params, aero, settings = VehicleParams(), AeroCoefficients(), ControllerSettings()
    model = vehicle_model(params, aero)
    plant_step = plant_step_function(params, aero, settings.dt, 1)
    allocate = closed_form_allocation_function(params)
    qp = exact_allocation_function(params, settings.qp)
    ctrl = build_controller(settings, params, aero)
    init = init_function(ctrl)

    def flat(*values):
        return [float(v) for a in values for v in np.ravel(np.asarray(a, float))]

    out, c = [], None
    for name, a in calls:
        if name in ("dynamics", "step"):
            f = model.dynamics if name == "dynamics" else plant_step
            out.append(flat(f(a[:7], a[7:10], a[10:])))
        elif name == "allocate":
            out.append(flat(*allocate(*a)))
        elif name == "qp":
            out.append(flat(*qp(*a)))
        elif name == "init":
            c = init(a[:7], a[7:10], a[10], a[11], a[12])
            out.append(flat(c))
        else:
            c, u, aux = ctrl.step(c, a[:7], a[7], a[8], a[9])
            out.append(flat(u, aux, c) if name == "ctrl" else flat(u, c))
    return out


def run_harness(harness, calls):
    text = "".join(f"{name} {' '.join(repr(float(v)) for v in a)}\n" for name, a in calls)
    res = subprocess.run([str(harness)], input=text, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    rows = [line.split() for line in res.stdout.splitlines()]
    assert [r[0] for r in rows] == [name for name, _ in calls]
    assert all(r[1] == "0" for r in rows), "an API function returned a nonzero status"
    return [[float(v) for v in r[2:]] for r in rows]


def worst_relative_difference(c_rows, py_rows, calls):
    """Largest |C - Python| / |Python| per function name (1e-9 of that output's largest magnitude as floor)."""
    worst = {}
    for name in {n for n, _ in calls}:
        idx = [i for i, (n, _) in enumerate(calls) if n == name]
        c = np.array([c_rows[i] for i in idx])
        p = np.array([py_rows[i] for i in idx])
        assert c.shape == p.shape, name
        floor = 1e-9 * np.maximum(np.abs(p).max(axis=0), 1e-300)
        worst[name] = float(np.max(np.abs(c - p) / np.maximum(np.abs(p), floor)))
    return worst


def test_every_exported_function_matches_casadi(exported, tmp_path):
    calls = _random_calls()
    c_rows = run_harness(compile_harness(exported, tmp_path / "harness"), calls)
    worst = worst_relative_difference(c_rows, _python_results(calls), calls)
    assert set(worst) == {"dynamics", "step", "allocate", "qp", "init", "ctrl", "ctrl_noaux"}
    assert all(v <= 1e-12 for v in worst.values()), worst
