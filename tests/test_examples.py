"""The scripts in examples/ run as a user runs them (subprocess, short settings) and print the right numbers."""
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.ctools import require

from sims.compare_allocation import open_loop_sweep

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def run_example(name, tmp_path, *args):
    """Run examples/NAME from an empty working folder; return (stdout, out folder) and check nothing leaks."""
    cwd, out, cache = tmp_path / "cwd", tmp_path / "out", tmp_path / "cache"
    cwd.mkdir()
    env = {**os.environ, "HSV_CACHE_DIR": str(cache), "HSV_EXAMPLE_OUT": str(out)}
    res = subprocess.run([sys.executable, str(EXAMPLES / name), *args], cwd=cwd, env=env, capture_output=True,
                         text=True, timeout=600)
    assert res.returncode == 0, res.stdout + res.stderr
    assert list(cwd.iterdir()) == []  # writes only under $HSV_EXAMPLE_OUT (and the code cache)
    return res.stdout, out


def number(pattern, text):
    m = re.search(pattern, text)
    assert m, f"{pattern!r} not in output:\n{text}"
    return float(m.group(1))


def test_01_trim_linearize_control(tmp_path):
    out_text, out = run_example("01_trim_linearize_control.py", tmp_path)
    assert number(r"alpha = ([-\d.]+) deg", out_text) == pytest.approx(1.7892, abs=1e-4)
    assert number(r"mode short_period: eigenvalue \+([\d.]+)", out_text) == pytest.approx(0.71488, abs=1e-5)
    assert number(r"largest pole error vs linearize ([\d.e+-]+)", out_text) <= 1e-9
    nominal, high = re.findall(r"PM = ([\d.]+) deg", out_text)
    assert float(nominal) == pytest.approx(60.04, abs=0.01) and float(high) == pytest.approx(62.09, abs=0.01)
    gms = re.findall(r"GM = ([\d.]+) ", out_text)
    assert float(gms[0]) == pytest.approx(0.3183, rel=1e-3) and float(gms[1]) == pytest.approx(0.06187, rel=1e-3)
    assert out_text.count("closed loop stable") == 2
    saved = np.load(out / "linear_nominal.npz")
    assert saved["A"].shape == (7, 7) and list(saved["state_names"])[2] == "alpha"


def test_02_allocation_matches_the_comparison_study(tmp_path):
    out_text, out = run_example("02_allocation_closed_form_vs_qp.py", tmp_path, "--n", "101")
    study = open_loop_sweep(math.radians(2.0), kappa=0.3, altitudes=(33528.0,), n=101)["conditions"][0]
    m = re.search(r"reachable demands met: closed form ([\d.]+), QP ([\d.]+)", out_text)
    assert m, out_text
    assert float(m.group(1)) == pytest.approx(study["reachable_fraction_closed_form"], abs=1e-4)
    assert float(m.group(2)) == pytest.approx(study["reachable_fraction_qp"], abs=1e-4) == 1.0
    assert float(m.group(1)) < 0.9  # with a 2 deg elevator the fixed split falls short of a good share
    osqp = re.search(r"QP ([-\d.]+), OSQP ([-\d.]+) kN m", out_text)
    assert float(osqp.group(1)) == pytest.approx(float(osqp.group(2)), abs=0.1)
    table = np.genfromtxt(out / "allocation_sweep.csv", delimiter=",", names=True)
    np.testing.assert_allclose(table["qp_Nm"], study["qp_moment_Nm"], rtol=1e-12, atol=1e-6)
    np.testing.assert_allclose(table["closed_form_Nm"], study["closed_form_moment_Nm"], rtol=1e-12, atol=1e-6)


def test_03_export_c_and_fmu(tmp_path):
    require("gcc", "make")  # .ci/run installs them: missing tools fail, never skip
    out_text, out = run_example("03_export_c_and_fmu.py", tmp_path, "--duration", "3")
    assert "C example: 16000 rows" in out_text
    assert number(r"compared (\d+) samples", out_text) == 60  # 3 s at the 50 ms log interval
    assert "times equal: True" in out_text
    assert number(r"largest relative difference C vs Python: ([\d.e+-]+)", out_text) <= 1e-12
    c_alpha, py_alpha = re.search(r"C ([\d.]+) deg, Python ([\d.]+) deg", out_text).groups()
    assert c_alpha == py_alpha
    assert (out / "c" / "hsv_example").is_file() and (out / "c_run.csv").stat().st_size > 0
    fmu_V, py_V = re.search(r"FMU \(FMPy\) max \|V - V_r\| = ([\d.e+-]+) m/s, Python ([\d.e+-]+)", out_text).groups()
    assert float(py_V) > 0 and abs(float(fmu_V) / float(py_V) - 1) <= 1e-6
    assert number(r"largest relative difference FMU vs Python: ([\d.e+-]+)", out_text) <= 1e-6
    assert (out / "fmu" / "hsv_closed_loop.fmu").is_file()


def test_readme_python_control_snippet_runs_and_prints_the_table_numbers(capsys):
    readme = (EXAMPLES.parent / "README.md").read_text()
    block = readme.split("### Python: python-control", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    exec(compile(block, "README.md", "exec"), {})
    printed = capsys.readouterr().out
    assert "GM = 0.06187 (-24.17 dB) at 0.508 rad/s, PM = 62.09 deg" in printed
    assert "| 0.062 (−24.2 dB) at 0.508 rad/s | 62.1° | 2.45 rad/s | 443 ms | stable |" in readme
