"""The on-disk build memo returns what a fresh build returns, bit for bit, and never a stale or damaged entry."""
import dataclasses
import pickle
import sys

import numpy as np
import pytest

from hsv_casadi.control import controller as ctl
from hsv_casadi.control.controller import ControllerSettings, build_controller
from hsv_casadi.core import build_memo, codegen, linalg_memo
from hsv_casadi.core.errors import InputRangeError, TrimInfeasibleError
from hsv_casadi.core.lazy import lazy_exports
from trim import memoized_trim, solver, trim


@pytest.fixture
def memo(tmp_path, monkeypatch):
    """An empty cache of this test's own, and no controller built earlier in this process."""
    monkeypatch.setenv("HSV_CACHE_DIR", str(tmp_path))
    ctl._build_controller.cache_clear()
    yield tmp_path / "objects"
    ctl._build_controller.cache_clear()


def _refuse(*_a, **_k):
    raise AssertionError("built although the memo holds it")


def _same_controller(a, b):
    assert a.step.serialize() == b.step.serialize() and a.init.serialize() == b.init.serialize()
    assert a.layout == b.layout and a.settings == b.settings and a.params == b.params and a.kind == b.kind
    for name in a.loops:
        assert np.array_equal(a.loops[name].P, b.loops[name].P)
    rng = np.random.default_rng(3)
    for _ in range(5):  # the same numbers, not only the same text
        args = [rng.standard_normal(a.step.size1_in(i)) for i in range(a.step.n_in())]
        for x, y in zip(a.step(*args), b.step(*args)):
            assert np.asarray(x).tobytes() == np.asarray(y).tobytes()


def test_a_hit_is_the_controller_a_build_returns_and_builds_nothing(memo, monkeypatch):
    assert linalg_memo.library_identity() is not None  # the memo is on here (pip wheels, Linux)
    settings = ControllerSettings(dt=0.002)
    built = build_controller(settings)
    (entry,) = memo.glob("controller-l1-*.pickle")
    ctl._build_controller.cache_clear()
    monkeypatch.setattr(ctl, "_construct_controller", _refuse)
    hit = build_controller(settings)
    assert hit is not built
    _same_controller(hit, built)
    assert list(memo.iterdir()) == [entry]


def test_other_settings_vehicle_or_code_are_other_entries(memo, monkeypatch, tmp_path):
    base = build_controller(ControllerSettings(dt=0.002))
    other = build_controller(ControllerSettings(dt=0.002, norm="instantaneous"))
    heavier = build_controller(ControllerSettings(dt=0.002), params=dataclasses.replace(base.params, mass=base.params.mass * 1.01))
    assert len(list(memo.glob("controller-l1-*.pickle"))) == 3
    assert other.step.serialize() != base.step.serialize()
    assert heavier.init.serialize() != base.init.serialize()  # the mass enters the rest state (the step uses I_yy)
    # Code: an edited source file under a root is another key.
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "a.py").write_text("X = 1\n")
    before = build_memo.entry_path("thing", ("p",), [pkg])
    (pkg / "a.py").write_text("X = 2\n")
    codegen._cached_tree_digest.cache_clear()  # a process reads its packages once; a new process would re-read
    assert build_memo.entry_path("thing", ("p",), [pkg]) != before
    assert build_memo.entry_path("thing", ("q",), [pkg]) != build_memo.entry_path("thing", ("p",), [pkg])
    monkeypatch.setattr(linalg_memo, "library_identity", lambda: "another SciPy")
    assert build_memo.entry_path("thing", ("p",), [pkg]).name != before.name


@pytest.mark.parametrize("damage", ["truncate", "flip", "header"])
def test_a_damaged_entry_is_rebuilt_and_rewritten(memo, tmp_path, damage):
    calls = []

    def build():
        calls.append(1)
        return {"value": np.arange(4.0)}

    roots = [tmp_path]
    first = build_memo.memoized_build("thing", ("p",), roots, build)
    (entry,) = memo.iterdir()
    data = entry.read_bytes()
    entry.write_bytes({"truncate": data[:-10], "flip": data[:-1] + bytes([data[-1] ^ 1]),
                       "header": b"other" + data}[damage])
    again = build_memo.memoized_build("thing", ("p",), roots, build)
    assert calls == [1, 1] and np.array_equal(again["value"], first["value"])
    assert entry.read_bytes() == data  # rewritten whole
    assert build_memo.memoized_build("thing", ("p",), roots, build)["value"].tolist() == [0, 1, 2, 3] and calls == [1, 1]


def test_memo_off_without_a_library_identity_and_for_what_does_not_pickle(memo, monkeypatch, tmp_path):
    calls = []
    value = build_memo.memoized_build("thing", ("p",), [tmp_path], lambda: calls.append(1) or (lambda: 0))
    assert callable(value) and not memo.exists()  # returned, not stored (a lambda does not pickle)
    monkeypatch.setattr(linalg_memo, "library_identity", lambda: None)
    for _ in range(2):
        build_memo.memoized_build("thing", ("p",), [tmp_path], lambda: calls.append(1) or 1.0)
    assert calls == [1, 1, 1] and not memo.exists()


def test_memoized_trim_is_trim_and_only_its_successes_are_stored(memo, monkeypatch):
    point = memoized_trim(4590.28, 33528.0, 0.0, 0.2)
    assert point == trim(4590.28, 33528.0, 0.0, 0.2)  # every field, floats exactly
    (entry,) = memo.glob("trim-*.pickle")
    monkeypatch.setattr(solver, "_trim", _refuse)
    assert memoized_trim(4590.28, 33528.0, 0.0, 0.2) == point
    assert memoized_trim(4590.28, 33528.0, kappa=0.2, gamma=0.0) == point  # same key, keywords or not
    monkeypatch.undo()
    monkeypatch.setenv("HSV_CACHE_DIR", str(memo.parent))
    with pytest.raises(TrimInfeasibleError):
        memoized_trim(2000.0, 60000.0)
    with pytest.raises(InputRangeError):
        memoized_trim(float("nan"), 33528.0)
    trim(4590.28, 33528.0, 0.0, 0.5)  # the plain trim (sweeps, uncertain trims) stores nothing
    assert list(memo.iterdir()) == [entry]
    other = memoized_trim(4590.28, 33528.0, 0.0, 0.5)
    assert other.kappa == 0.5 and other != point and len(list(memo.iterdir())) == 2


def test_memoized_trim_keys_floats_exactly_and_solves_what_has_no_exact_text(memo, monkeypatch):
    key = solver._memo_key((4590.28, 33528.0, 0.0, 0.2, None, None, None, solver.VehicleParams(),
                            solver.AeroCoefficients(), None))
    assert key[0] == (4590.28).hex() and key[1] == (33528.0).hex()
    nearby = solver._memo_key((4590.28 + 1e-12, *[0.0] * 3, None, None, None, solver.VehicleParams(),
                               solver.AeroCoefficients(), None))
    assert nearby[0] != key[0]
    for odd in (np.int64(4590), True, 10 ** 400, "4590"):
        assert solver._memo_key((odd, 33528.0, 0.0, 0.2, None, None, None, None, None, None)) is None
    calls = []
    monkeypatch.setattr(solver, "_trim", lambda *a: calls.append(a) or "solved")
    assert memoized_trim(np.int64(4590), 33528.0) == "solved" and calls and not memo.exists()


def test_pickled_controllers_round_trip_every_kind():
    for c in (build_controller(), build_controller(ControllerSettings(allocator="qp"))):
        _same_controller(pickle.loads(pickle.dumps(c)), c)


def test_lazy_package_names_resolve_to_their_modules_objects():
    import hsv_casadi.control as control
    from hsv_casadi.control import baseline, controller, design
    assert control.build_baseline is baseline.build_baseline and control.ControllerSettings is controller.ControllerSettings
    assert control.pitch_loop is design.pitch_loop
    assert set(control.__all__) <= set(dir(control))
    with pytest.raises(AttributeError):
        control.no_such_name  # noqa: B018
    import sims
    from sims import plots
    assert sims.plot_scenario is plots.plot_scenario
    with pytest.raises(ValueError, match="equal their submodule"):
        lazy_exports("pkg", {"trim_map": "trim_map"})
    assert "hsv_casadi.control" in sys.modules
