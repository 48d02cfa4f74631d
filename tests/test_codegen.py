"""Generated C: the compiled backend agrees with the virtual machine, and the cache is keyed by content."""
import dataclasses
import hashlib
import json
import os
import shutil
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
    shutil.rmtree(tmp_path / "cache")
    assert "hsv: compiling hsv_closed_loop_chunk" in run()


# ------------------------------------------------------------------ where the cache lives


def test_default_cache_dir_is_per_user(monkeypatch, tmp_path):
    from hsv_casadi.core.codegen import default_cache_dir
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.delenv("HSV_CACHE_DIR", raising=False)
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    assert default_cache_dir() == tmp_path / "home" / ".cache" / "hsv-casadi"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/ignored")  # the XDG spec says relative paths are invalid
    assert default_cache_dir() == tmp_path / "home" / ".cache" / "hsv-casadi"
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_cache_dir() == tmp_path / "xdg" / "hsv-casadi"
    monkeypatch.setenv("HSV_CACHE_DIR", str(tmp_path / "mine"))
    assert default_cache_dir() == tmp_path / "mine"


SHORT_SIMULATE = ["simulate", "--duration", "0.5", "--nominal", "--quiet", "--no-plots"]


def _simulate(cwd, out, **env_changes):
    env = {k: v for k, v in os.environ.items() if k not in ("HSV_CACHE_DIR", "XDG_CACHE_HOME")}
    env.update(env_changes)
    return subprocess.run([sys.executable, "-m", "hsv_casadi.cli", *SHORT_SIMULATE, "--out", str(out)], env=env,
                          cwd=cwd, capture_output=True, text=True)


@pytest.fixture(scope="module")
def read_only_run(tmp_path_factory):
    """``hsv simulate`` from a read-only working folder, cache by default (XDG_CACHE_HOME set to a temp folder)."""
    base = tmp_path_factory.mktemp("readonly")
    cwd, xdg = base / "cwd", base / "xdg"
    cwd.mkdir()
    cwd.chmod(0o555)
    try:
        res = _simulate(cwd, base / "out", XDG_CACHE_HOME=str(xdg))
        created = sorted(str(p.relative_to(cwd)) for p in cwd.rglob("*"))
    finally:
        cwd.chmod(0o755)
    return res, created, xdg / "hsv-casadi", base


def test_every_command_works_from_a_read_only_folder(read_only_run):
    # As root chmod does not stop writes, so the proof is that nothing appeared in the working folder.
    res, created, cache, base = read_only_run
    assert res.returncode == 0, res.stderr
    assert created == [], f"files written into the working folder: {created}"
    assert "hsv: compiling hsv_closed_loop_chunk" in res.stderr
    libs = list(cache.glob("hsv_closed_loop_chunk-*/*.so"))
    assert len(libs) == 1 and (base / "out" / "metrics.json").exists()


def test_a_truncated_cached_library_is_rebuilt_once(read_only_run, tmp_path):
    _, _, warm_cache, _ = read_only_run
    cache = tmp_path / "cache"
    shutil.copytree(warm_cache, cache)
    (lib,) = cache.glob("hsv_closed_loop_chunk-*/*.so")
    data = lib.read_bytes()
    lib.write_bytes(data[: len(data) // 20])  # dlopen of this one dies with SIGBUS if not caught first
    first = _simulate(tmp_path, tmp_path / "out", HSV_CACHE_DIR=str(cache))
    assert first.returncode == 0, first.stderr
    notes = [line for line in first.stderr.splitlines() if line.startswith("hsv: ")]
    assert notes == [f"hsv: cached library {lib} does not match its checksum (truncated or corrupted); rebuilding it"]
    assert lib.stat().st_size == len(data)
    second = _simulate(tmp_path, tmp_path / "out", HSV_CACHE_DIR=str(cache))
    assert second.returncode == 0 and "rebuilding" not in second.stderr and "compiling" not in second.stderr
    assert json.loads((tmp_path / "out" / "metrics.json").read_text())["runs"][0]["status"] == "ok"


def test_a_library_that_fails_to_load_is_rebuilt(tmp_path, capsys):
    x = ca.SX.sym("x", 2)
    f = ca.Function("hsv_heal_fn", [x], [x[0] * x[1] + 1])
    opts = CodegenOptions(cache_dir=str(tmp_path), verbose=False)
    key = f"hsv_heal_fn-{source_hash(generate_source(f), opts)}"
    lib = tmp_path / key / f"{key}.so"
    lib.parent.mkdir()
    lib.write_bytes(b"not an ELF file")  # intact per a matching checksum, yet no library
    (lib.parent / f"{key}.so.sha256").write_text(f"{hashlib.sha256(lib.read_bytes()).hexdigest()} {15}\n")
    g = compiled(f, opts)
    assert float(g([2.0, 3.0])) == 7.0
    err = capsys.readouterr().err
    assert "failed to load" in err and "rebuilding it" in err and len(err.strip().splitlines()) == 1
