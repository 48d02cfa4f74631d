"""Every signal of the linearization by name (issue 22): C and D against an independent plain-Python
copy of the output formulas, n_z against the trim's force balance, selection by name, units, files."""
import json
import math

import numpy as np
import pytest
import scipy.io

from hsv_casadi.cli.main import main
from hsv_casadi.core.errors import InputRangeError
from hsv_casadi.core.linearize import linearize_trim
from hsv_casadi.core.model import INPUT_NAMES, OUTPUT_NAMES, OUTPUT_UNITS
from tests import reference_model as ref
from trim import trim


def _signals(z):
    """The output formulas from the paper directly (tests/reference_model.py constants), z = [x; u]."""
    V, h, a, g, q, b, bd, bc, de, phi = z
    qbar = 0.5 * 1.2266 * math.exp(-h / 7315.2) * V * V
    T = ref.thrust([V, h, 0, 0, 0, b, 0])
    L = qbar * ref.S * 0.6203 * a
    n_z = (L + T * math.sin(a + phi)) / (ref.m * ref.mu / ref.RE**2)
    return np.array([V, h, a, g, q, b, bd, a + g, n_z, qbar, bc, de, phi, T,
                     qbar * ref.S * ref.cbar * ref.ce * de, T * ref.l_nozzle * math.sin(phi)])


@pytest.mark.parametrize("kappa", [0.0, 0.6])
def test_output_jacobians_match_central_differences_of_an_independent_copy(kappa):
    t = trim(4590.28, 33528.0, 0.01, kappa)
    lin = linearize_trim(t)
    z0 = np.r_[t.x, t.u]
    np.testing.assert_allclose(_signals(z0), np.asarray(
        __import__("hsv_casadi.core.model", fromlist=["x"]).vehicle_model().signals(t.x, t.u, t.p)).ravel(),
        rtol=1e-3)  # the reference's imperial constants are rounded (e.g. rho_0 = 1.2266)
    cols = []
    for k in range(z0.size):
        dz = 1e-5 * max(abs(z0[k]), 1e-2)
        zp, zm = z0.copy(), z0.copy()
        zp[k] += dz
        zm[k] -= dz
        cols.append((_signals(zp) - _signals(zm)) / (2 * dz))
    fd = np.column_stack(cols)
    exact = np.hstack([lin.C, lin.D])
    scale = np.maximum(np.abs(exact), np.abs(exact).max(axis=1, keepdims=True) * 1e-6)
    assert (np.abs(exact - fd) <= 2e-3 * scale).all()  # rounded constants: 0.2 % agreement


def test_load_factor_balances_gravity_less_centrifugal_relief_in_level_trim(nominal_trim):
    """gamma_dot = 0 in eq. (1): (L + T sin(alpha + phi)) / m = (mu / r^2 - V^2 / r) cos(gamma)."""
    t = nominal_trim
    lin = linearize_trim(t)
    from hsv_casadi.core.model import vehicle_model
    n_z = float(np.asarray(vehicle_model().signals(t.x, t.u, t.p)).ravel()[OUTPUT_NAMES.index("n_z")])
    mu, R = 1.39e16 * 0.3048**3, 20903500 * 0.3048
    r = t.h + R
    assert n_z == pytest.approx((mu / r**2 - t.V**2 / r) * math.cos(t.gamma) / (mu / R**2), rel=1e-6)
    assert 0.5 < n_z < 1.0  # relief at 4590 m/s
    assert lin.unit("n_z") == "g" and lin.unit("q_bar") == "Pa" and lin.unit("delta_e") == "rad"


def test_every_signal_has_a_unit_and_the_states_come_first(nominal_trim):
    lin = linearize_trim(nominal_trim)
    assert len(OUTPUT_NAMES) == len(OUTPUT_UNITS) == lin.C.shape[0] == lin.D.shape[0] == 16
    assert set(["theta", "n_z", "q_bar", "delta_e", "phi", "beta_c", "thrust", "elevator_moment",
                "nozzle_moment"]) <= set(OUTPUT_NAMES)
    theta = lin.C[OUTPUT_NAMES.index("theta")]
    np.testing.assert_array_equal(theta, [0, 0, 1, 1, 0, 0, 0])


def test_named_subsystem_and_subset_of_outputs(nominal_trim):
    lin = linearize_trim(nominal_trim)
    sys = lin.to_statespace()
    sub = sys["q", "delta_e"]
    np.testing.assert_array_equal(sub.C[0], lin.C[OUTPUT_NAMES.index("q")])
    np.testing.assert_array_equal(sub.B[:, 0], lin.B[:, INPUT_NAMES.index("delta_e")])
    assert sub.output_labels == ["q"] and sub.input_labels == ["delta_e"]
    pick = lin.to_statespace(outputs=["n_z", "theta"])
    assert pick.output_labels == ["n_z", "theta"]
    np.testing.assert_array_equal(pick.D, lin.D[[OUTPUT_NAMES.index("n_z"), OUTPUT_NAMES.index("theta")]])
    np.testing.assert_allclose(np.sort_complex(pick.poles()), np.sort_complex(lin.eigenvalues), rtol=0, atol=1e-9)
    with pytest.raises(InputRangeError, match=r"signal 'nz' is not valid \(did you mean 'n_z'\?\); valid: V, h"):
        lin.to_statespace(outputs=["nz"])


def test_cli_saves_every_signal_with_its_unit(tmp_path, capsys):
    files = [tmp_path / "lin.npz", tmp_path / "lin.mat"]
    assert main(["linearize", "--json", "--out", str(files[0]), "--out", str(files[1])]) == 0
    js = json.loads(capsys.readouterr().out)
    assert js["output_names"] == list(OUTPUT_NAMES) and js["output_units"] == list(OUTPUT_UNITS)
    z = np.load(files[0])
    assert list(z["output_units"]) == list(OUTPUT_UNITS)
    np.testing.assert_array_equal(z["D"], np.array(js["D"]))
    mat = scipy.io.loadmat(files[1])
    np.testing.assert_array_equal(mat["C"], np.array(js["C"]))
    assert main(["linearize"]) == 0
    assert "n_z [g]" in capsys.readouterr().out
