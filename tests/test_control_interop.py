"""python-control interop: LinearModel.to_statespace() and the baseline pitch loop's margins."""
import json

import numpy as np
import pytest

import control
from hsv_casadi.cli import main
from hsv_casadi.control.baseline import baseline_gains
from hsv_casadi.control.pitch_margins import pitch_loop_margins, pitch_loop_transfer
from hsv_casadi.core.effectiveness import dynamic_pressure, elevator_effectiveness
from hsv_casadi.core.errors import HsvError
from hsv_casadi.core.linearize import linearize_trim
from hsv_casadi.core.model import INPUT_NAMES, OUTPUT_NAMES, STATE_NAMES
from hsv_casadi.core.params import VehicleParams
from trim import trim

# The 49-km point of paper-case2: h = 49 km is reached after the +500 m/s step, at V = 5090.28 m/s
# (a level trim at 4590 m/s and 49 km needs throttle 6.4, outside the C_T fit [0, 2]).
HIGH_V, HIGH_H = 5090.28, 49000.0


@pytest.fixture(scope="module")
def high_trim():
    return trim(HIGH_V, HIGH_H)


def test_statespace_matches_hsv_linearize(capsys):
    assert main(["linearize", "--kappa", "0.3", "--json"]) == 0
    cli = json.loads(capsys.readouterr().out)
    lin = linearize_trim(trim(4590.28, 33528.0, 0.0, 0.3))
    sys = lin.to_statespace()
    for name in "ABCD":
        np.testing.assert_array_equal(getattr(sys, name), getattr(lin, name))
        np.testing.assert_array_equal(getattr(sys, name), np.array(cli[name]))
    expected = np.sort_complex(np.array([complex(*e) for e in cli["eigenvalues"]]))
    np.testing.assert_allclose(np.sort_complex(sys.poles()), expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.sort_complex(sys.poles()), np.sort_complex(lin.eigenvalues), rtol=0, atol=1e-9)
    assert sys.state_labels == list(STATE_NAMES) and sys.input_labels == list(INPUT_NAMES)
    assert sys.output_labels == list(OUTPUT_NAMES) and sys.name == "hsv_V4590_h33528"


def test_statespace_signals_select_by_name(nominal_trim):
    lin = linearize_trim(nominal_trim)
    sub = lin.to_statespace(name="nominal")["gamma", "delta_e"]  # python-control indexes by signal name
    np.testing.assert_array_equal(sub.B[:, 0], lin.B[:, INPUT_NAMES.index("delta_e")])
    np.testing.assert_array_equal(sub.C[0], lin.C[OUTPUT_NAMES.index("gamma")])
    assert sub.name.startswith("nominal")


def test_missing_python_control_is_one_line(monkeypatch, nominal_trim):
    import builtins
    real_import = builtins.__import__

    def no_control(name, *args, **kwargs):
        if name == "control":
            raise ImportError("No module named 'control'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_control)
    with pytest.raises(HsvError, match=r"pip install -e '\.\[control\]'"):
        linearize_trim(nominal_trim).to_statespace()


@pytest.mark.parametrize("where", ["nominal", "49km"])
def test_pitch_loop_transfer_is_the_baseline_law(nominal_trim, high_trim, where):
    """L(jw) equals (I/E)[(k_theta + k_i/jw) G_theta + k_q G_q] built independently from A, B."""
    point = nominal_trim if where == "nominal" else high_trim
    params = VehicleParams()
    g = baseline_gains(nominal_trim.x, nominal_trim.u)
    lin = linearize_trim(point)
    i_e = params.pitch_inertia / elevator_effectiveness(dynamic_pressure(point.V, point.h, params), params)
    b = lin.B[:, 1]
    loop = pitch_loop_transfer(point, nominal_trim)
    for w in (0.01, 0.5, 2.0, 20.0):
        xw = np.linalg.solve(1j * w * np.eye(7) - lin.A, b)
        theta, q = xw[2] + xw[3], xw[4]
        expected = i_e * ((g.k_theta + g.k_i_theta / (1j * w)) * theta + g.k_q * q)
        assert complex(loop(1j * w)) == pytest.approx(expected, rel=1e-9)


def test_pitch_loop_margins_nominal(nominal_trim):
    m = pitch_loop_margins(nominal_trim)
    assert m.closed_loop_stable and m.open_loop_unstable_poles == 1  # the short-period divergence
    # Open loop unstable: the gain margin is a gain-reduction margin (< 1), no upper limit.
    assert m.gain_margin == pytest.approx(0.3183, rel=1e-3) and m.phase_crossover == pytest.approx(0.5470, rel=1e-3)
    assert np.rad2deg(m.phase_margin) == pytest.approx(60.03907, abs=1e-4)  # measured 60.039066 deg (was abs 0.01)
    assert m.gain_crossover == pytest.approx(2.1826, rel=1e-3)
    assert m.delay_margin == pytest.approx(0.4801, rel=1e-3)
    # |L| = 1 and arg L = -180 deg + PM at the gain crossover, from the frequency response itself.
    L = complex(m.loop(1j * m.gain_crossover))
    assert abs(L) == pytest.approx(1.0, rel=1e-6)
    assert np.angle(L) == pytest.approx(-np.pi + m.phase_margin, abs=1e-6)


def test_pitch_loop_margins_at_49km_with_the_nominal_gains(nominal_trim, high_trim):
    m = pitch_loop_margins(high_trim, nominal_trim)
    assert m.closed_loop_stable and m.open_loop_unstable_poles == 2  # the phugoid pair (Re ~ +3e-5 1/s)
    assert m.gain_margin == pytest.approx(0.06187, rel=1e-3) and m.phase_crossover == pytest.approx(0.5080, rel=1e-3)
    assert np.rad2deg(m.phase_margin) == pytest.approx(62.09183, abs=1e-4)  # measured 62.091828 deg (was abs 0.01)
    assert m.gain_crossover == pytest.approx(2.4458, rel=1e-3)
    # Wrong-signed feedback (a planted wiring bug) must destabilize the loop.
    flipped = np.linalg.eigvals(m.loop.A + m.loop.B @ m.loop.C)
    assert flipped.real.max() > 0.1
    assert control.stability_margins(m.loop)[1] == pytest.approx(np.rad2deg(m.phase_margin), rel=1e-12)


@pytest.mark.parametrize("where", ["nominal", "49km"])
def test_gain_margin_bounds_the_stable_gains(nominal_trim, high_trim, where):
    """GM is a gain-reduction margin: unstable just below it, stable from just above it up to 1e4."""
    m = pitch_loop_margins(nominal_trim if where == "nominal" else high_trim, nominal_trim)
    A, B, C = m.loop.A, m.loop.B, m.loop.C
    most_unstable = lambda k: np.linalg.eigvals(A - k * B @ C).real.max()  # noqa: E731
    assert most_unstable(0.99 * m.gain_margin) > 0
    for k in (1.01 * m.gain_margin, 1.0, 100.0, 1e4):
        assert most_unstable(k) < 1e-12, k
