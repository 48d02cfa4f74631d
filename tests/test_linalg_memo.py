"""The on-disk memo of SciPy's expm and Lyapunov solver returns SciPy's bits, never a stale entry."""
import math
import os

import numpy as np
import pytest
import scipy.linalg

from hsv_casadi.control.controller import ControllerSettings
from hsv_casadi.control.kappa_filter import kappa_filter_state_space
from hsv_casadi.control.references import discretize_reference_filters
from hsv_casadi.core import linalg_memo, lti
from sims import uncertainty


@pytest.fixture
def memo(tmp_path, monkeypatch):
    """An empty memo folder of this test's own."""
    identity = linalg_memo.library_identity  # the real one, whatever a test patches
    monkeypatch.setenv("HSV_CACHE_DIR", str(tmp_path))
    identity.cache_clear()
    yield tmp_path / "linalg"
    identity.cache_clear()  # forget a test's environment (e.g. OPENBLAS_CORETYPE)


def _design_numbers():
    """Every design number ``hsv simulate`` computes with SciPy (the loops, filters and uncertainty process)."""
    s, out = ControllerSettings(), []
    for loop in (s.velocity, s.flight_path, s.pitch):
        Am, b, _ = loop.matrices()
        A_D, B_D, C_D, D_D = loop.filter_realization()
        out += [*lti.discretize(Am, b, np.eye(loop.n), np.zeros((loop.n, 1)), s.dt),
                *lti.discretize(A_D, B_D, C_D, D_D, s.dt), loop.P]
    for Ad, Bd, *_ in discretize_reference_filters(s.dt).values():
        out += [Ad, Bd]
    A, B, _, _ = kappa_filter_state_space()
    out += lti.zoh_discretize(A, B, s.dt)
    for tau in (10.0, 3.0):
        out += uncertainty._second_order_matrices(1e-3, tau)
    out.append(uncertainty.sample_uncertainty(2.0, 1e-3, 5)[1])
    return out


def _same_bits(a, b) -> bool:
    return (a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
            and a.flags.c_contiguous == b.flags.c_contiguous and a.flags.f_contiguous == b.flags.f_contiguous)


def test_miss_and_hit_give_scipys_bits_for_every_design_number(memo, monkeypatch):
    assert linalg_memo.library_identity() is not None  # the memo is on in this environment (pip wheels, Linux)
    miss = _design_numbers()
    entries = sorted(memo.iterdir())
    assert len(entries) >= 10  # stored on the miss
    calls = []
    monkeypatch.setattr(scipy.linalg, "expm", lambda *a: calls.append(a))  # a hit must not call SciPy
    monkeypatch.setattr(scipy.linalg, "solve_continuous_lyapunov", lambda *a: calls.append(a))
    hit = _design_numbers()
    assert calls == [] and sorted(memo.iterdir()) == entries
    monkeypatch.undo()
    monkeypatch.setattr(linalg_memo, "library_identity", lambda: None)  # memo off: SciPy itself
    fresh = _design_numbers()
    assert len(miss) == len(hit) == len(fresh)
    for i, (a, b, c) in enumerate(zip(miss, hit, fresh)):
        assert _same_bits(a, c) and _same_bits(b, c), f"design number {i} differs from SciPy's"


@pytest.mark.parametrize("a", [np.array([[-0.0, 1e-3], [0.0, 0.0]]), np.array([[-2.5]]),
                               np.random.default_rng(0).standard_normal((7, 7)),
                               np.asfortranarray(np.random.default_rng(1).standard_normal((4, 4)))],
                         ids=["triangular-with-minus-zero", "scalar", "dense", "fortran-order-input"])
def test_expm_round_trip(memo, a):
    ref = scipy.linalg.expm(a)
    first, second = linalg_memo.expm(a), linalg_memo.expm(a)
    assert _same_bits(first, ref) and _same_bits(second, ref)
    second[0, 0] = 99.0  # a hit is the caller's own writable copy
    assert _same_bits(linalg_memo.expm(a), ref)


def test_a_damaged_entry_is_recomputed(memo):
    a = np.array([[-0.3, 0.1], [0.2, -0.5]])
    ref = scipy.linalg.expm(a)
    linalg_memo.expm(a)
    (entry,) = memo.iterdir()
    data = bytearray(entry.read_bytes())
    data[-1] ^= 0x01  # one flipped bit in the payload
    entry.write_bytes(bytes(data))
    assert _same_bits(linalg_memo.expm(a), ref)
    entry.write_bytes(entry.read_bytes()[:-3])  # truncated
    assert _same_bits(linalg_memo.expm(a), ref)
    assert _same_bits(linalg_memo._read(entry), ref)  # rewritten whole


def test_the_key_covers_inputs_function_and_library_identity(memo, monkeypatch):
    a, q = np.array([[-1.0, 0.0], [0.5, -2.0]]), -np.eye(2)
    base = linalg_memo.entry_path("expm", (a,))
    assert base is not None and base.parent == memo
    assert linalg_memo.entry_path("expm", (a.copy(),)) == base
    assert linalg_memo.entry_path("expm", (np.where(a == 0.0, -0.0, a),)) != base  # any bit of the input
    assert linalg_memo.entry_path("expm", (a.reshape(1, 4),)) != base  # the shape
    assert linalg_memo.entry_path("solve_continuous_lyapunov", (a, q)) != linalg_memo.entry_path(
        "solve_continuous_lyapunov", (a, 2 * q))
    assert linalg_memo.entry_path("expm", (a.astype(np.float32),)) is None  # only float64 is keyed
    monkeypatch.setenv("OPENBLAS_CORETYPE", "Haswell")  # another BLAS kernel: another key
    linalg_memo.library_identity.cache_clear()
    assert linalg_memo.entry_path("expm", (a,)) not in (None, base)


def test_lyapunov_matches_scipy(memo):
    A, Q = np.array([[0.0, -1.3], [1.0, -1.8]]), -np.eye(2)
    ref = scipy.linalg.solve_continuous_lyapunov(A, Q)
    assert _same_bits(linalg_memo.solve_continuous_lyapunov(A, Q), ref)
    assert _same_bits(linalg_memo.solve_continuous_lyapunov(A, Q), ref)
    assert math.isclose(lti.lyapunov_P(np.array([[-0.09]]))[0, 0], 1 / 0.18, rel_tol=1e-15)


def test_memo_off_without_a_wheel_record_that_vendors_the_blas(tmp_path, monkeypatch):
    site = tmp_path / "site"
    for name, vendored in (("hsvfake_a", True), ("hsvfake_b", False)):
        (site / name).mkdir(parents=True)
        (site / name / "__init__.py").write_text("")
        info = site / f"{name}-1.0.dist-info"
        info.mkdir()
        lines = [f"{name}/__init__.py,sha256=x,0"] + ([f"{name}.libs/libopenblas.so,sha256=y,1"] if vendored else [])
        (info / "RECORD").write_text("\n".join(lines) + "\n")
    (site / "hsvfake_c").mkdir()  # no dist-info at all
    (site / "hsvfake_c" / "__init__.py").write_text("")
    monkeypatch.syspath_prepend(str(site))
    assert linalg_memo._wheel_record("hsvfake_a") is not None
    assert linalg_memo._wheel_record("hsvfake_b") is None
    assert linalg_memo._wheel_record("hsvfake_c") is None
    (site / "hsvfake_module.py").write_text("")  # a module, not a package: no folder beside a dist-info
    assert linalg_memo._wheel_record("hsvfake_module") is None
    assert linalg_memo._wheel_record("hsvfake_not_installed") is None
    (site / "hsvfake_a-2.0.dist-info").mkdir()
    (site / "hsvfake_a-2.0.dist-info" / "RECORD").write_text("")  # two installs: which one runs is unclear
    assert linalg_memo._wheel_record("hsvfake_a") is None


def test_an_unwritable_cache_still_computes(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("HSV_CACHE_DIR", str(blocker))  # linalg/ cannot be created under a file
    a = np.array([[-1.0, 2.0], [0.0, -3.0]])
    assert _same_bits(linalg_memo.expm(a), scipy.linalg.expm(a))
    assert not os.path.isdir(blocker)


def test_an_entry_keeps_the_layout_of_the_result(tmp_path):
    x = np.asfortranarray(np.arange(12.0).reshape(3, 4) - 5.5)
    for a in (x, np.ascontiguousarray(x)):
        path = tmp_path / ("F" if a.flags.f_contiguous else "C")
        linalg_memo._write(path, a)
        back = linalg_memo._read(path)
        assert _same_bits(back, a) and back.flags.writeable
