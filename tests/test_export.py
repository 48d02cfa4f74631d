"""hsv export-c: the standalone C builds warning-free and flies nominal paper-case2 like Python."""
import shutil
import subprocess

import numpy as np
import pytest

from hsv_casadi.cli import main
from hsv_casadi.core.model import STATE_NAMES
from sims import SCENARIOS, SimulationOptions, simulate_scenario

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None or shutil.which("make") is None,
                                reason="needs gcc and make")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("export")
    assert main(["export-c", "--out", str(out)]) == 0
    res = subprocess.run(["make", "-C", str(out), "CC=gcc", "CFLAGS=-std=c99 -Wall -Wextra -Werror -O2"],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "warning" not in (res.stdout + res.stderr).lower()
    return out


def test_exported_files(exported):
    for name in ("hsv_api.h", "hsv_api.c", "hsv_plant.c", "hsv_controller.c", "hsv_allocation.c", "main.c",
                 "Makefile", "CMakeLists.txt", "README.md"):
        assert (exported / name).stat().st_size > 0
    api = (exported / "hsv_api.h").read_text()
    assert "hsv_controller_init" in api and "hsv_controller_step" in api and "#define HSV_DT 0.001" in api
    assert "malloc" not in (exported / "hsv_api.c").read_text()


def test_exported_example_matches_the_python_run(exported):
    run = subprocess.run([str(exported / "hsv_example")], capture_output=True, text=True, check=True)
    csv = np.genfromtxt(run.stdout.splitlines(), delimiter=",", names=True)
    py = simulate_scenario(SCENARIOS["paper-case2"], SimulationOptions(nominal=True), progress=False).runs[0].history
    assert len(csv) == len(py["t"]) == 16000
    np.testing.assert_allclose(csv["t"], py["t"], rtol=0, atol=1e-9)
    worst = 0.0
    for name in STATE_NAMES + ("beta_c", "delta_e", "phi"):
        c, p = csv[name], py[name]
        scale = np.maximum(np.abs(p), 1e-9 * max(np.abs(p).max(), 1e-300))
        worst = max(worst, float(np.max(np.abs(c - p) / scale)))
    # Both run the same CasADi-generated expressions, so the result is bit for bit the same here; the
    # issue allows 1e-6 but asks any difference above 1e-12 to be explained, so fail above that.
    assert worst <= 1e-12, f"largest relative difference C vs Python: {worst:.3g}"


@pytest.mark.skipif(shutil.which("cmake") is None, reason="needs cmake")
def test_exported_cmake_build(exported, tmp_path):
    build = tmp_path / "build"
    for cmd in (["cmake", "-S", str(exported), "-B", str(build), "-DCMAKE_C_COMPILER=gcc"],
                ["cmake", "--build", str(build)]):
        res = subprocess.run(cmd, capture_output=True, text=True)
        assert res.returncode == 0, res.stdout + res.stderr
    assert (build / "hsv_example").exists()
