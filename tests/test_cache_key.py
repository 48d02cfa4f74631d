"""The cheap cache key: a warm run loads without building; a changed setting or source file rebuilds."""
import dataclasses

import casadi as ca
import numpy as np
import pytest

from hsv_casadi.control.controller import ControllerSettings, build_controller
import hsv_casadi.core.codegen as codegen
from hsv_casadi.core.codegen import CodegenOptions, compiled_by_key, source_fingerprint
import sims.driver as driver
from sims.driver import flight_key


@pytest.fixture(autouse=True)
def fresh_process(monkeypatch):
    """Each test starts like a new process: no library loaded yet (loaded ones are keyed by content only)."""
    monkeypatch.setattr(codegen, "_LOADED", {})


def _builder(calls, scale):
    def build():
        calls.append(scale)
        x = ca.SX.sym("x", 2)
        return ca.Function("hsv_key_fn", [x], [scale * ca.sin(x[0]) * x[1]])
    return build


def test_same_inputs_load_without_building_and_a_changed_input_rebuilds(tmp_path):
    opts = CodegenOptions(cache_dir=str(tmp_path), verbose=False)
    calls = []
    f = compiled_by_key("hsv_key_fn", ("setting=1",), _builder(calls, 2.0), opts)
    assert calls == [2.0] and float(f([0.3, -1.2])) == pytest.approx(2.0 * np.sin(0.3) * -1.2)
    codegen._LOADED.clear()  # act as a new process
    g = compiled_by_key("hsv_key_fn", ("setting=1",), _builder(calls, 2.0), opts)
    assert calls == [2.0]  # warm: neither the graph nor the C was built again
    assert float(g([0.3, -1.2])) == pytest.approx(float(f([0.3, -1.2])), rel=1e-15)
    h = compiled_by_key("hsv_key_fn", ("setting=2",), _builder(calls, 3.0), opts)  # changed setting
    assert calls == [2.0, 3.0] and float(h([0.3, -1.2])) == pytest.approx(3.0 * np.sin(0.3) * -1.2)


def test_a_changed_source_file_changes_the_key_and_rebuilds(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "a.py").write_text("X = 1\n")
    before = source_fingerprint([pkg])
    assert source_fingerprint([pkg]) == before  # deterministic
    opts = CodegenOptions(cache_dir=str(tmp_path / "cache"), verbose=False)
    calls = []
    compiled_by_key("hsv_key_fn", (before,), _builder(calls, 2.0), opts)
    (pkg / "a.py").write_text("X = 2\n")
    after = source_fingerprint([pkg])
    assert after != before
    compiled_by_key("hsv_key_fn", (after,), _builder(calls, 2.0), opts)
    assert calls == [2.0, 2.0]
    (pkg / "b.py").write_text("")  # a new file counts too
    assert source_fingerprint([pkg]) != after


def test_a_corrupted_cached_library_behind_a_key_is_rebuilt(tmp_path):
    opts = CodegenOptions(cache_dir=str(tmp_path), verbose=False)
    calls = []
    compiled_by_key("hsv_key_fn", ("s",), _builder(calls, 2.0), opts)
    codegen._LOADED.clear()
    (lib,) = tmp_path.glob("hsv_key_fn-*/*.so")
    lib.write_bytes(lib.read_bytes()[:100])  # truncated
    g = compiled_by_key("hsv_key_fn", ("s",), _builder(calls, 2.0), opts)
    assert calls == [2.0, 2.0] and float(g([0.3, -1.2])) == pytest.approx(2.0 * np.sin(0.3) * -1.2)


def test_flight_key_follows_settings_vehicle_and_substeps():
    base = build_controller()
    key = flight_key(base, 1)
    assert flight_key(build_controller(), 1) == key
    other_dt = build_controller(ControllerSettings(dt=0.002))
    qp = build_controller(ControllerSettings(allocator="qp"))
    heavier = build_controller(params=dataclasses.replace(base.params, mass=base.params.mass * 1.01))
    for changed in (flight_key(other_dt, 1), flight_key(qp, 1), flight_key(heavier, 1), flight_key(base, 2)):
        assert changed != key


@pytest.mark.parametrize("which", ["TEMPLATE", "PRELUDE"])
def test_flight_key_follows_the_driver_template_and_prelude(which, tmp_path, monkeypatch):
    """The C driver and its prelude are not .py files: their bytes are in the key all the same."""
    key = flight_key(build_controller(), 1)
    original = getattr(driver, which)
    edited = tmp_path / original.name
    edited.write_text(original.read_text() + "/* edited */\n")
    monkeypatch.setattr(driver, which, edited)
    driver._package_sources.cache_clear()
    try:
        assert flight_key(build_controller(), 1) != key
    finally:
        monkeypatch.undo()
        driver._package_sources.cache_clear()
    assert flight_key(build_controller(), 1) == key


def test_an_older_versions_bare_key_index_is_a_quiet_miss_and_is_rewritten(tmp_path, capsys):
    """An index entry that holds only the content key (the form before the index recorded its input key) is a
    plain miss: rebuilt without the "damaged" warning, and rewritten in the current format."""
    opts = CodegenOptions(cache_dir=str(tmp_path), verbose=False)
    calls = []
    compiled_by_key("hsv_key_fn", ("s",), _builder(calls, 2.0), opts)
    codegen._LOADED.clear()
    (index,) = (tmp_path / "keys").iterdir()
    current = index.read_text()
    key = current.split()[2]
    index.write_text(key + "\n")  # the bare content key
    capsys.readouterr()
    g = compiled_by_key("hsv_key_fn", ("s",), _builder(calls, 2.0), opts)
    assert calls == [2.0, 2.0] and float(g([0.3, -1.2])) == pytest.approx(2.0 * np.sin(0.3) * -1.2)
    assert "damaged" not in capsys.readouterr().err
    assert index.read_text() == current
    index.write_text("hsv-library-index 1 garbage\n")  # the current format, damaged: warned and rebuilt
    codegen._LOADED.clear()
    compiled_by_key("hsv_key_fn", ("s",), _builder(calls, 2.0), opts)
    assert calls == [2.0, 2.0, 2.0] and "is damaged or records another key" in capsys.readouterr().err
