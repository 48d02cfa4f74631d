import json

import numpy as np
import pytest
import scipy.io

from hsv_casadi.core.errors import InputRangeError
from hsv_casadi.core.linearize import MODE_NAMES, linearize, linearize_trim, modal_analysis
from hsv_casadi.core.model import INPUT_NAMES, STATE_NAMES, vehicle_model
from trim import trim


def _central_difference(fun, z0, rel_step=1e-4):
    """Central differences; a 1e-4 relative step balances O(h^2) truncation against round-off."""
    z0 = np.asarray(z0, dtype=float)
    cols = []
    for k in range(z0.size):
        dz = rel_step * max(abs(z0[k]), 1e-2)
        zp, zm = z0.copy(), z0.copy()
        zp[k] += dz
        zm[k] -= dz
        cols.append((fun(zp) - fun(zm)) / (2 * dz))
    return np.column_stack(cols)


@pytest.mark.parametrize("kappa", [0.0, 0.7])
def test_jacobians_match_central_differences(kappa):
    t = trim(4590.28, 33528.0, 0.01, kappa)
    lin = linearize_trim(t)
    f = vehicle_model().dynamics
    x0, u0, p0 = np.array(t.x), np.array(t.u), np.array(t.p)
    x0[4], x0[6] = 0.01, 0.05  # off-trim rates exercise the q and beta_dot columns
    lin = linearize(x0, u0, p0)
    A_fd = _central_difference(lambda x: np.asarray(f(x, u0, p0)).ravel(), x0)
    B_fd = _central_difference(lambda u: np.asarray(f(x0, u, p0)).ravel(), u0)
    for exact, fd in ((lin.A, A_fd), (lin.B, B_fd)):
        # relative to each entry, floored at 1e-6 of its row's largest entry (exact zeros must stay ~0)
        scale = np.maximum(np.abs(exact), np.abs(exact).max(axis=1, keepdims=True) * 1e-6)
        assert (np.abs(exact - fd) <= 1e-6 * scale).all()
    # the state outputs are the states themselves (unit rows of C, no feedthrough)
    np.testing.assert_array_equal(lin.C[:7], np.eye(7))
    assert not lin.D[:7].any()


def test_nominal_modes(nominal_trim):
    lin = linearize_trim(nominal_trim)
    names = sorted(m.name for m in lin.modes)
    assert names == ["engine", "height", "phugoid", "short_period", "short_period"]
    sp = lin.mode("short_period")
    unstable = max(sp, key=lambda m: m.eigenvalue.real)
    # Measured 0.7148812927736572 1/s (2026-12-22); rel 1e-6 is far above the trim solver's residual (was abs 0.01).
    assert unstable.eigenvalue.real == pytest.approx(0.7148813, rel=1e-6) and unstable.eigenvalue.imag == 0
    assert unstable.time_to_double == pytest.approx(np.log(2) / unstable.eigenvalue.real)
    assert min(m.eigenvalue.real for m in sp) < 0  # the real pair straddles the imaginary axis
    eng = lin.mode("engine")[0]
    assert eng.natural_frequency == pytest.approx(20.0, rel=1e-12) and eng.damping == pytest.approx(0.7, rel=1e-12)
    ph = lin.mode("phugoid")[0]
    assert ph.eigenvalue.imag > 0 and 0 <= ph.damping < 0.05  # lightly damped long-period oscillation
    assert len(lin.eigenvalues) == 7
    height = lin.mode("height")[0]
    assert height.neutral and abs(height.eigenvalue) < 1e-12  # family of level trims in (V, h)
    # every mode a linearization names is one of MODE_NAMES, and a name outside them is one line, not []
    assert {m.name for m in lin.modes} <= set(MODE_NAMES) == {"short_period", "phugoid", "height", "engine"}
    with pytest.raises(InputRangeError, match=r"mode 'short-period' is not valid \(did you mean 'short_period'\?\); "
                                              r"valid: short_period, phugoid, height, engine"):
        lin.mode("short-period")


def test_modal_labels_follow_participation():
    # Decoupled blocks with known modes: the labels must follow the states, not the ordering.
    A = np.zeros((7, 7))
    A[2:5:2, 2:5:2] = [[-1.0, 1.0], [2.0, -1.0]]  # alpha, q: real pair, one unstable
    A[5:, 5:] = [[0, 1], [-400, -28]]  # engine
    A[0, 0], A[1, 1], A[3, 3] = -0.01, -0.001, -0.02
    A[0, 3], A[3, 0] = -1.0, 0.5  # V-gamma oscillation
    _, modes = modal_analysis(A)
    by = {m.name: m for m in modes}
    assert by["phugoid"].eigenvalue.imag > 0 and abs(by["height"].eigenvalue + 0.001) < 1e-12
    assert by["engine"].natural_frequency == pytest.approx(20.0)


def test_a_real_slow_pair_names_the_pole_of_most_altitude_the_height_mode():
    """No oscillation among the slow poles (an overdamped phugoid): the one with the largest share of h is
    the height mode, whatever the order, the other the phugoid."""
    for lam_V, lam_h in ((-0.01, -0.001), (-0.001, -0.01), (0.002, -0.03)):
        A = np.zeros((7, 7))
        A[2:5:2, 2:5:2] = [[-1.0, 1.0], [-2.0, -1.0]]  # alpha, q: the short period
        A[5:, 5:] = [[0, 1], [-400, -28]]  # engine
        A[0, 0], A[1, 1], A[3, 3] = lam_V, lam_h, -0.5
        A[1, 0] = 0.1  # h driven by V: the h pole's eigenvector is h alone, V's leans on h a little
        _, modes = modal_analysis(A)
        assert sorted(m.name for m in modes) == ["engine", "height", "phugoid", "phugoid", "short_period"]
        (height,) = [m for m in modes if m.name == "height"]
        assert height.eigenvalue == pytest.approx(lam_h, abs=1e-12) and height.participation["h"] == pytest.approx(1.0)
        phugoid = sorted(m.eigenvalue.real for m in modes if m.name == "phugoid")  # V's pole and gamma's, both real
        assert phugoid == pytest.approx(sorted((lam_V, -0.5)), abs=1e-12)


def test_save_formats_round_trip(tmp_path, nominal_trim):
    lin = linearize_trim(nominal_trim)
    lin.save(tmp_path / "lin.npz")
    lin.save(tmp_path / "lin.mat")
    lin.save(tmp_path / "lin.json")
    z = np.load(tmp_path / "lin.npz")
    np.testing.assert_array_equal(z["A"], lin.A)
    assert list(z["state_names"]) == list(STATE_NAMES)
    mat = scipy.io.loadmat(tmp_path / "lin.mat")
    np.testing.assert_array_equal(mat["B"], lin.B)
    js = json.loads((tmp_path / "lin.json").read_text())
    assert js["input_names"] == list(INPUT_NAMES) and np.allclose(js["A"], lin.A)
    with pytest.raises(ValueError, match=".txt"):
        lin.save(tmp_path / "lin.txt")
