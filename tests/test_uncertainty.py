"""Time-varying Table 1 multipliers: seeded, stationary, clipped Gauss-Markov processes."""
import math

import numpy as np
import pytest

from hsv_casadi.core.errors import InputRangeError
from hsv_casadi.core.params import UNCERTAINTY_BOUNDS, UNCERTAINTY_NAMES
from sims.uncertainty import (
    UncertaintySettings,
    clipped_fraction,
    constant_uncertainty,
    corners,
    expected_clipped_fraction,
    sample_uncertainty,
)

S = UncertaintySettings()
LO = np.array([b[0] for b in UNCERTAINTY_BOUNDS])
HI = np.array([b[1] for b in UNCERTAINTY_BOUNDS])


@pytest.fixture(scope="module")
def long_run():
    # 5e5 s = 5e4 correlation times: ~2.5e4 independent samples per channel.
    return sample_uncertainty(5.0e5, 1.0, 12345)


def test_sigma_from_table1():
    np.testing.assert_allclose(S.sigma, (HI - LO) / 6.0, rtol=1e-15)
    np.testing.assert_allclose(S.sigma, [0.085, 0.04, 0.05, 0.175, 0.025], rtol=1e-12)
    assert S.correlation_time == 10.0


def test_asymmetric_bounds_rejected():
    bad = list(UNCERTAINTY_BOUNDS)
    bad[2] = (0.85, 1.2)
    with pytest.raises(InputRangeError, match="eps_CM_alpha.*not symmetric"):
        UncertaintySettings(bounds=tuple(bad))
    with pytest.raises(InputRangeError, match="correlation_time"):
        UncertaintySettings(correlation_time=0.0)


def test_reproducible_and_seed_dependent():
    t1, a = sample_uncertainty(200.0, 0.1, 7)
    t2, b = sample_uncertainty(200.0, 0.1, 7)
    _, c = sample_uncertainty(200.0, 0.1, 8)
    assert np.array_equal(a, b) and np.array_equal(t1, t2)
    assert not np.array_equal(a, c) and np.abs(a - c).max() > 1e-3
    assert a.shape == (2001, 5) and t1[-1] == pytest.approx(200.0)
    _, longer = sample_uncertainty(400.0, 0.1, 7)  # same seed extends the same history
    assert np.array_equal(longer[:2001], a)
    with pytest.raises(InputRangeError, match="^seed"):
        sample_uncertainty(10.0, 0.1, None)


def test_within_bounds_and_clipping_counted(long_run):
    _, v = long_run
    assert np.all(v >= LO) and np.all(v <= HI)
    frac = clipped_fraction(v)
    p = expected_clipped_fraction()
    assert p == pytest.approx(0.0027, abs=1e-4)
    # Clipped samples come in correlated runs (~tau long), so the count is noisy: wide band.
    assert np.all((frac > 0.4 * p) & (frac < 2.0 * p))


def test_mean_and_std(long_run):
    _, v = long_run
    sigma = S.sigma
    # Standard error of the mean over duration D: sigma sqrt(2 tau / D) = 0.0063 sigma (tau = integral scale).
    assert np.all(np.abs(v.mean(axis=0) - 1.0) < 0.04 * sigma)
    # Clipping at +-3 sigma shrinks the std by the factor sqrt(1 - 2*3*phi(3) + 9*0 ...) computed below
    # (0.9975); the sampling error of the std is ~sqrt(tau / T) = 0.45 %, so 2.5 % is > 5 standard errors.
    c = 3.0
    phi = math.exp(-c * c / 2) / math.sqrt(2 * math.pi)
    tail = math.erfc(c / math.sqrt(2))
    clipped_std = math.sqrt((1 - tail) - 2 * c * phi + c * c * tail)
    assert clipped_std == pytest.approx(0.9975, abs=1e-4)
    np.testing.assert_allclose(v.std(axis=0), clipped_std * sigma, rtol=0.025)


@pytest.mark.parametrize("dt", [1.0, 2.5])
def test_autocorrelation_is_second_order_gauss_markov(dt):
    _, v = sample_uncertainty(5.0e5, dt, 99)
    T = S.correlation_time / 2  # each of the two lags
    x = (v - v.mean(axis=0)) / v.std(axis=0)
    for lag_s in (T, 2 * T, S.correlation_time * 2):
        lag = int(round(lag_s / dt))
        rho = np.mean(x[lag:] * x[:-lag], axis=0)
        # Sampling error over 5e4 time scales is ~0.006; clipping changes rho by < 0.3 %.
        np.testing.assert_allclose(rho, (1 + lag * dt / T) * math.exp(-lag * dt / T), atol=0.025)


def test_samples_are_smooth():
    # A band-limited process has a small one-step increment: var(dx)/var(x) = 2 (1 - rho(dt)) ~ (dt/T)^2,
    # where a first-order (OU) process would give ~2 dt/T.
    _, v = sample_uncertainty(2.0e4, 0.1, 5)
    x = v - v.mean(axis=0)
    ratio = np.var(np.diff(x, axis=0), axis=0) / np.var(x, axis=0)
    T = S.correlation_time / 2
    assert np.all(ratio < 5 * (0.1 / T) ** 2) and np.all(ratio > 0.2 * (0.1 / T) ** 2)


def test_stationary_from_first_sample():
    # Across many seeds, the first sample already has the stationary spread (not started at 1).
    first = np.array([sample_uncertainty(0.0, 1.0, s)[1][0] for s in range(400)])
    np.testing.assert_allclose(first.std(axis=0), S.sigma, rtol=0.15)


def test_corners():
    c = corners()
    assert c.shape == (32, 5)
    assert len({tuple(r) for r in c}) == 32
    for j in range(5):
        assert set(c[:, j]) == {LO[j], HI[j]}
        assert np.sum(c[:, j] == LO[j]) == 16
    np.testing.assert_array_equal(c[0], LO)
    np.testing.assert_array_equal(c[-1], HI)


def test_constant_uncertainty():
    v = constant_uncertainty([1.1, 0.9, 1.0, 1.2, 1.05], 4)
    assert v.shape == (4, 5) and np.all(v[3] == [1.1, 0.9, 1.0, 1.2, 1.05])
    for row in corners():
        assert constant_uncertainty(row, 1).shape == (1, 5)
    with pytest.raises(InputRangeError, match=rf"^{UNCERTAINTY_NAMES[0]} = 1.3 .*\[0.745, 1.255\]"):
        constant_uncertainty([1.3, 1, 1, 1, 1], 3)
    assert constant_uncertainty([1.3, 1, 1, 1, 1], 3, check_bounds=False)[0, 0] == 1.3
    with pytest.raises(InputRangeError, match="5 entries"):
        constant_uncertainty([1.0] * 4, 3)
    with pytest.raises(InputRangeError, match="^n must"):
        constant_uncertainty([1.0] * 5, 0)


def test_first_order_recursion_is_lfilter_bit_for_bit():
    """The recursion that replaced scipy.signal.lfilter (start-up time) gives identical bits."""
    from scipy.signal import lfilter

    from sims.uncertainty import _first_order_recursion, _first_order_recursion_numpy
    x = np.random.default_rng(7).standard_normal((3001, 5))
    for a in (0.0, 0.5, 0.98019867330675525, 0.999999):
        reference = lfilter([1.0], [1.0, -a], x, axis=0)
        assert np.array_equal(_first_order_recursion_numpy(a, x), reference)
        assert np.array_equal(_first_order_recursion(a, x), reference)  # the compiled form
        assert np.array_equal(_first_order_recursion(a, x[:, 1:4]), reference[:, 1:4])  # a strided view


def test_first_order_recursion_falls_back_to_numpy_without_a_compiler(monkeypatch):
    import sims.uncertainty as u
    from hsv_casadi.core.codegen import CompilationError

    def missing():
        raise CompilationError("C compiler 'gcc' not found")
    monkeypatch.setattr(u, "_compiled_recursion", missing)
    x = np.random.default_rng(8).standard_normal((200, 3))
    assert np.array_equal(u._first_order_recursion(0.9, x), u._first_order_recursion_numpy(0.9, x))


@pytest.mark.parametrize("tau", [1e-6, 1e-3, 0.01, 0.02, 0.05, 0.2, 1.0, 10.0])
def test_every_accepted_time_scale_gives_the_process_it_names(tau):
    """Variance and lag-one correlation of the sampled process against the module's closed forms
    (var = 1, rho(h) = (1 + h / T) exp(-h / T), T = tau / 2) for time scales far below the 0.1-s grid too."""
    from sims.uncertainty import UncertaintySettings, sample_uncertainty
    settings = UncertaintySettings(correlation_time=tau, bounds=((0.0, 2.0),) * 5, n_sigma=100.0)  # no clipping
    _, v = sample_uncertainty(4000.0, 0.1, 11, settings)
    assert np.isfinite(v).all()
    z = (v - 1.0) / settings.sigma
    h_over_T = 0.1 / (tau / 2.0)
    rho = (1.0 + h_over_T) * math.exp(-h_over_T)
    n = z.shape[0]
    np.testing.assert_allclose(z.var(axis=0), 1.0, atol=8 / math.sqrt(n) * (1 + 20 * rho))
    lag1 = np.mean(z[1:] * z[:-1], axis=0) / np.mean(z * z, axis=0)
    np.testing.assert_allclose(lag1, rho, atol=0.05 if tau < 1.0 else 0.02)


@pytest.mark.parametrize("ratio", [0.05, 0.5, 1.0, 2.0])
def test_van_loan_and_the_closed_form_agree_where_both_are_exact(ratio):
    from sims.uncertainty import _closed_form_step
    dt = 0.1
    T = dt / ratio
    E = None
    from hsv_casadi.core.linalg_memo import expm, solve_continuous_lyapunov
    A = np.array([[-1.0 / T, 0.0], [1.0 / T, -1.0 / T]])
    G = np.array([[1.0], [0.0]])
    P = solve_continuous_lyapunov(A, -G @ G.T)
    Gs = G / math.sqrt(P[1, 1])
    E = expm(np.block([[-A, Gs @ Gs.T], [np.zeros((2, 2)), A.T]]) * dt)
    Ad, Qd = E[2:, 2:].T, E[2:, 2:].T @ E[:2, 2:]
    Ad2, Qd2 = _closed_form_step(dt, T)
    np.testing.assert_allclose(Ad2, Ad, rtol=0, atol=1e-14)
    np.testing.assert_allclose(Qd2, 0.5 * (Qd + Qd.T), rtol=0, atol=1e-12 * np.max(np.abs(Qd2)))


def test_a_short_time_scale_is_flown_not_reported_as_divergence(tmp_path, capsys):
    from hsv_casadi.cli import main
    code = main(["simulate", "--uncertainty-timescale", "1e-3", "--duration", "2", "--no-plots", "--quiet",
                 "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code == 0, err
    import json
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["runs"][0]["status"] == "ok"


@pytest.mark.parametrize("values", [np.ones(5), np.ones((3, 4)), np.ones((0, 5)), np.ones((2, 5, 1))])
def test_clipped_fraction_refuses_samples_of_the_wrong_shape(values):
    with pytest.raises(InputRangeError, match=r"values must have shape \(n, 5\) with n >= 1, got "):
        clipped_fraction(values)


def test_clipped_fraction_counts_the_samples_on_either_bound_per_multiplier():
    s = UncertaintySettings()
    lo, hi = np.asarray(s.lower, float), np.asarray(s.upper, float)
    v = np.tile((lo + hi) / 2, (4, 1))
    v[0, 0], v[1, 0], v[2, 3] = lo[0], hi[0], hi[3]  # two of four on a bound in column 0, one in column 3
    np.testing.assert_array_equal(clipped_fraction(v, s), [0.5, 0.0, 0.0, 0.25, 0.0])


@pytest.mark.parametrize("n", [True, False, 0, 2.0, "3"])
def test_a_constant_history_length_must_be_an_integer_of_at_least_one_not_a_flag(n):
    """n counts samples: True (an int in Python) is refused like 0, a float or a string."""
    from sims.uncertainty import constant_uncertainty

    with pytest.raises(InputRangeError, match=r"^n must be an integer >= 1, got "):
        constant_uncertainty([1.0] * 5, n)
