"""Generated C: the compiled backend agrees with the virtual machine, and the cache is keyed by content."""
import dataclasses
import os
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from hsv_casadi.core.codegen import CodegenOptions, compiled, generate_source, source_hash
from sims import SCENARIOS, SimulationOptions, simulate_scenario


def test_compiled_and_vm_backends_agree():
    sc = dataclasses.replace(SCENARIOS["paper-case2"], duration=120.0)
    a = simulate_scenario(sc, SimulationOptions(seed=2, backend="compiled"), progress=False)
    b = simulate_scenario(sc, SimulationOptions(seed=2, backend="vm"), progress=False)
    for k, va in a.runs[0].history.items():
        vb = b.runs[0].history[k]
        scale = np.maximum(np.abs(vb), 1e-12 * max(1.0, np.abs(vb).max()))
        assert np.all(np.abs(va - vb) <= 1e-9 * scale), k


def test_compiled_function_matches_and_is_cached(tmp_path):
    x = ca.SX.sym("x", 2)
    f = ca.Function("hsv_test_fn", [x], [ca.vertcat(ca.sin(x[0]) * x[1], ca.exp(x[1]))])
    opts = CodegenOptions(cache_dir=str(tmp_path), verbose=False)
    g = compiled(f, opts)
    np.testing.assert_allclose(np.asarray(g([0.3, -1.2])), np.asarray(f([0.3, -1.2])), rtol=1e-15)
    key = f"hsv_test_fn-{source_hash(generate_source(f), opts)}"
    assert (tmp_path / key / f"{key}.so").exists()
    assert compiled(f, opts) is g  # loaded once per content hash
    f2 = ca.Function("hsv_test_fn", [x], [ca.vertcat(ca.cos(x[0]) * x[1], ca.exp(x[1]))])  # same name, new code
    g2 = compiled(f2, opts)
    assert float(g2([0.3, -1.2])[0]) == pytest.approx(np.cos(0.3) * -1.2)  # not the stale library (casadi#1361)
    assert len(list(tmp_path.iterdir())) == 2


def test_removing_the_cache_rebuilds_and_a_second_run_reuses(tmp_path):
    env = {**os.environ, "HSV_CACHE_DIR": str(tmp_path / "cache")}
    cmd = [sys.executable, "-m", "hsv_casadi.cli", "simulate", "--duration", "0.5", "--nominal", "--quiet",
           "--no-plots", "--out", str(tmp_path / "out")]

    def run():
        res = subprocess.run(cmd, env=env, capture_output=True, text=True)
        assert res.returncode == 0, res.stderr
        return res.stderr

    assert "hsv: compiling hsv_closed_loop_chunk" in run()
    assert "compiling" not in run()
    import shutil
    shutil.rmtree(tmp_path / "cache")
    assert "hsv: compiling hsv_closed_loop_chunk" in run()
