"""The on-disk build memo returns what a fresh build returns, bit for bit, and never a stale or damaged entry."""
import dataclasses
import pickle
import subprocess
import sys

import numpy as np
import pytest

from hsv_casadi.control import controller as ctl
from hsv_casadi.control.controller import ControllerSettings, build_controller
from hsv_casadi.core import build_memo, codegen, linalg_memo
from hsv_casadi.core.errors import InputRangeError, TrimInfeasibleError
from hsv_casadi.core.lazy import lazy_exports
from trim import memoized_trim, solver, trim

from tests.snippets import assert_snippet_prints_ok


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


def test_numpy_scalars_printed_like_floats_are_other_keys(memo):
    """repr is not exact: under NumPy 1.x or legacy printing np.float32(0.002) prints as 0.002, yet it builds
    another controller (dt = 0.0020000000949949026).  The key must tell them apart."""
    odd_settings = ControllerSettings(dt=np.float32(0.002))
    with np.printoptions(legacy="1.25"):
        assert repr(odd_settings) == repr(ControllerSettings(dt=0.002))  # the trap
        build_controller(ControllerSettings(dt=0.002))
        ctl._build_controller.cache_clear()
        odd = build_controller(odd_settings)
    fresh = ctl._construct_controller(odd_settings, odd.params, odd.aero)
    assert odd.step.serialize() == fresh.step.serialize()
    loop = dataclasses.replace(ControllerSettings().pitch, adaptation_gain=np.float32(1.5e5 + 1))
    assert build_memo.exact_text(loop, ctl.BUILD_ROOTS) != build_memo.exact_text(
        dataclasses.replace(loop, adaptation_gain=float(np.float32(1.5e5 + 1))), ctl.BUILD_ROOTS)


@dataclasses.dataclass(frozen=True)
class _UserParams(solver.VehicleParams):
    """A subclass in code outside the hashed packages: its methods may change what a build computes."""


def test_classes_from_outside_the_built_packages_turn_the_memo_off(memo):
    assert build_memo.exact_text(ControllerSettings(), ctl.BUILD_ROOTS) is not None
    for odd in (_UserParams(), np.longdouble(1.0), [1.0], object()):
        assert build_memo.exact_text(odd, ctl.BUILD_ROOTS) is None
    built = build_controller(ControllerSettings(dt=0.002), params=_UserParams())
    assert built.params == _UserParams() and not memo.exists()
    assert memoized_trim(4590.28, 33528.0, params=_UserParams()).V == 4590.28 and not memo.exists()


def test_code_edited_while_the_process_runs_is_not_stored(memo, tmp_path):
    """The key's fingerprint is the code the process imported; if the files changed since, the object built
    may belong to neither version (a notebook, importlib.reload): it is returned, not stored."""
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "a.py").write_text("X = 1\n")
    build_memo.prime_fingerprint([pkg])  # as the builders' modules do when imported
    (pkg / "a.py").write_text("X = 2\n")
    assert build_memo.memoized_build("thing", ("p",), [pkg], lambda: 2) == 2
    assert not memo.exists()
    codegen._cached_tree_digest.cache_clear()  # a new process reads the files as they are
    assert build_memo.memoized_build("thing", ("p",), [pkg], lambda: 2) == 2 and len(list(memo.iterdir())) == 1


def test_the_builders_read_their_fingerprint_when_imported():
    """hsv_casadi, allocation and trim are hashed at import, before any build (nothing else reads them)."""
    code = "import hsv_casadi.control.controller, hsv_casadi.core.codegen as g; print(g._cached_tree_digest.cache_info())"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0 and "currsize=3)" in res.stdout, res.stdout + res.stderr[-2000:]


def test_the_trim_solver_reads_its_fingerprint_when_imported_without_the_controller():
    """A process that trims without a controller (``hsv trim``, trim maps) imports trim.solver alone: its memo's
    roots, trim and hsv_casadi, are hashed then, before any trim, so files edited later in the process's life
    cannot be stored under the code it runs."""
    code = ("import os, sys, trim.solver as s, hsv_casadi.core.codegen as g; "
            "assert 'hsv_casadi.control.controller' not in sys.modules; "
            "before = g._cached_tree_digest.cache_info(); "
            "[g._cached_tree_digest(os.path.realpath(r)) for r in s.BUILD_ROOTS]; "  # both already read: two hits
            "after = g._cached_tree_digest.cache_info(); "
            "print(len(s.BUILD_ROOTS), before.currsize, after.misses - before.misses, after.hits - before.hits)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0 and res.stdout.split() == ["2", "2", "0", "2"], res.stdout + res.stderr[-2000:]


def test_a_failed_write_leaves_no_partial_file(memo, tmp_path, monkeypatch):
    def full_disk(*_a):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(build_memo.os, "replace", full_disk)
    assert build_memo.memoized_build("thing", ("p",), [tmp_path], lambda: 1.5) == 1.5
    assert list(memo.iterdir()) == []


def test_submodules_stay_attributes_of_the_lazy_packages():
    """An eager __init__ left its submodules bound: ``import hsv_casadi.control as c; c.design`` kept working."""
    code = ("import sys, hsv_casadi.control as c, sims; "
            "assert 'hsv_casadi.control.pitch_margins' not in sys.modules and 'sims.plots' not in sys.modules; "
            "assert c.pitch_margins.pitch_loop_margins is c.pitch_loop_margins and c.design.pitch_loop is c.pitch_loop; "
            "assert sims.plots.plot_scenario is sims.plot_scenario and sims.campaign.run_campaign is sims.run_campaign; "
            "import pytest; pytest.raises(AttributeError, getattr, c, 'no_such_module'); print('ok')")
    assert_snippet_prints_ok(code)


def test_a_changed_value_inside_an_entry_fails_its_checksum(memo, tmp_path):
    """A flipped bit in a stored float still unpickles (to another number): only the checksum catches it."""
    roots = [tmp_path]
    build_memo.memoized_build("thing", ("p",), roots, lambda: np.arange(4.0))
    (entry,) = memo.iterdir()
    data = bytearray(entry.read_bytes())
    at = bytes(data).rindex(np.float64(3.0).tobytes())
    data[at] ^= 1
    entry.write_bytes(bytes(data))
    assert pickle.loads(bytes(data).partition(b"\n")[2])[3] != 3.0  # it does unpickle, wrongly
    assert build_memo.memoized_build("thing", ("p",), roots, lambda: np.arange(4.0))[3] == 3.0


def test_the_key_follows_casadi_nested_sources_and_the_trims_vehicle(memo, monkeypatch, tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "sub" / "deep.py").write_text("X = 1\n")
    before = build_memo.entry_path("thing", ("p",), [pkg])
    (pkg / "sub" / "deep.py").write_text("X = 2\n")  # a module in a subpackage (hsv_casadi/core/...)
    codegen._cached_tree_digest.cache_clear()
    assert build_memo.entry_path("thing", ("p",), [pkg]) != before
    now = build_memo.entry_path("thing", ("p",), [pkg])
    monkeypatch.setattr(build_memo.ca, "__version__", "0.0.0")
    assert build_memo.entry_path("thing", ("p",), [pkg]) != now
    monkeypatch.undo()
    monkeypatch.setenv("HSV_CACHE_DIR", str(memo.parent))
    nominal = memoized_trim(4590.28, 33528.0)
    heavier = solver.VehicleParams(mass=solver.VehicleParams().mass * 1.05)
    assert memoized_trim(4590.28, 33528.0, params=heavier) == trim(4590.28, 33528.0, params=heavier) != nominal


@pytest.mark.parametrize("package", ["hsv_casadi", "hsv_casadi.control", "sims"])
def test_every_lazy_name_is_the_object_its_module_defines(package):
    import importlib
    pkg = importlib.import_module(package)
    exports = getattr(pkg, "_EXPORTS", None) or pkg._LAZY
    for name, sub in exports.items():
        value = getattr(pkg, name)
        assert value is getattr(importlib.import_module(f"{package}.{sub}"), name)
        if hasattr(value, "__module__") and not isinstance(value, tuple):
            assert value.__module__.startswith(f"{package}.{sub}"), (name, value.__module__)


def test_a_scheduled_hit_keeps_its_schedule(memo, monkeypatch):
    """l1-scheduled sets ``schedule`` beside the dataclass fields; scheduled_check reads it from a hit too."""
    from hsv_casadi.control import scheduled
    scheduled._build_scheduled.cache_clear()
    try:
        built = scheduled.build_scheduled_controller()
        scheduled._build_scheduled.cache_clear()
        monkeypatch.setattr(scheduled, "_construct_scheduled", _refuse)
        hit = scheduled.build_scheduled_controller()
    finally:
        scheduled._build_scheduled.cache_clear()
    assert hit is not built and hit.kind == "l1-scheduled"
    _same_controller(hit, built)
    assert hit.schedule.gain_scale.serialize() == built.schedule.gain_scale.serialize()
    assert np.array_equal(hit.schedule.qbar, built.schedule.qbar) and hit.schedule.settings == built.schedule.settings


def test_an_entry_for_another_key_or_a_bad_checksum_is_said_on_stderr_and_rebuilt(memo, tmp_path, capsys):
    """The notes go to stderr (stdout may carry a command's JSON), one line each, naming the entry."""
    roots = [tmp_path]
    build_memo.memoized_build("thing", ("p",), roots, lambda: np.arange(4.0))
    (entry,) = memo.iterdir()
    data = entry.read_bytes()
    head, _, payload = data.partition(b"\n")
    fmt_digest = head[:head.index(b" ", len(build_memo._FORMAT) + 1)]
    capsys.readouterr()
    for damaged, note in ((fmt_digest + b' ["another key"]\n' + payload, "answers another key"),
                          (data[:-1] + bytes([data[-1] ^ 1]), "does not match its checksum")):
        entry.write_bytes(damaged)
        assert build_memo.memoized_build("thing", ("p",), roots, lambda: np.arange(4.0))[3] == 3.0
        out = capsys.readouterr()
        assert out.out == "" and out.err == f"hsv: cached object {entry} {note}" + out.err.split(note, 1)[1]
        assert len(out.err.splitlines()) == 1 and entry.read_bytes() == data
