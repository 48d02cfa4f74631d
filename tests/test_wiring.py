"""End-to-end wiring of the Table 1 uncertainty: seed / corner -> sampled process -> plant.

The expected multipliers are rebuilt here from the documented contract only (eq. (42) order of
``UNCERTAINTY_NAMES``, the 0.1 s sampling grid with linear interpolation, corner K as the K-th
row of ``itertools.product`` over the bounds with the first multiplier slowest) and compared with
what the run recorded; the recorded multipliers are then shown to be the ones the plant integrated
by re-stepping the plant on the logged states and inputs.
"""
import dataclasses
import math

import numpy as np
import pytest

from hsv_casadi.cli import main
from hsv_casadi.core.model import STATE_NAMES
from hsv_casadi.core.params import UNCERTAINTY_BOUNDS, UNCERTAINTY_NAMES
from sims.closed_loop import plant_step_function
from sims.scenarios import SCENARIOS, SimulationOptions, simulate_scenario
from sims.uncertainty import UncertaintySettings, corners, sample_uncertainty

GRID = SimulationOptions().uncertainty_interval  # s, the documented sampling grid of the process
CORNER = 6  # binary 00110: not symmetric under reversal and differs from corners 5 and 7 in every run


def short(duration, name="paper-case2"):
    return dataclasses.replace(SCENARIOS[name], duration=duration)


def expected_process(t, seed, duration):
    """The seeded process on times ``t``, columns named as ``UNCERTAINTY_NAMES``."""
    t_u, values = sample_uncertainty(duration + GRID, GRID, seed)
    return {name: np.interp(t, t_u, values[:, j]) for j, name in enumerate(UNCERTAINTY_NAMES)}


def expected_corner(k):
    """Corner ``k`` from the bounds directly: multiplier j is at its upper bound iff bit (4 - j) of k is set."""
    n = len(UNCERTAINTY_BOUNDS)
    return {name: UNCERTAINTY_BOUNDS[j][(k >> (n - 1 - j)) & 1] for j, name in enumerate(UNCERTAINTY_NAMES)}


def recorded(history, prefix=""):
    return {name: history[f"{prefix}p{j}"] for j, name in enumerate(UNCERTAINTY_NAMES)}


def assert_multipliers(got, want):
    for name in UNCERTAINTY_NAMES:
        np.testing.assert_allclose(got[name], want[name], rtol=0, atol=1e-12, err_msg=name)


def assert_plant_saw_the_recorded_multipliers(run, options):
    """x[k+1] = RK4(x[k], u[k], p[k]) on every logged step (history logged every controller period)."""
    h = run.history
    X = np.array([h[n] for n in STATE_NAMES])
    U = np.array([h[n] for n in ("beta_c", "delta_e", "phi")])
    P = np.array([h[f"p{j}"] for j in range(len(UNCERTAINTY_NAMES))])
    step = plant_step_function(options.params, options.aero, options.controller.dt, options.substeps)
    n = X.shape[1] - 1
    X_next = np.asarray(step.map(n)(X[:, :-1], U[:, :-1], P[:, :-1]))
    scale = np.max(np.abs(X), axis=1, keepdims=True) + 1e-3
    assert np.max(np.abs(X_next - X[:, 1:]) / scale) < 1e-12
    # The check has teeth: the reversed multipliers give a different next state.
    X_rev = np.asarray(step.map(n)(X[:, :-1], U[:, :-1], P[::-1, :-1]))
    assert np.max(np.abs(X_rev - X[:, 1:]) / scale) > 1e-9


def test_corner_k_is_the_kth_product_row_of_the_bounds():
    table = corners()
    for k in range(32):
        want = expected_corner(k)
        np.testing.assert_array_equal(table[k], [want[n] for n in UNCERTAINTY_NAMES])


@pytest.fixture(scope="module")
def api_runs():
    duration = 2.0
    opts = dict(log_interval=SimulationOptions().controller.dt)
    seeded = SimulationOptions(seed=5, **opts)
    corner = SimulationOptions(uncertainty_corner=CORNER, **opts)
    return duration, {o: simulate_scenario(short(duration), o, progress=False) for o in (seeded, corner)}


def test_api_seeded_run_feeds_the_process_columns_in_eq42_order(api_runs):
    duration, results = api_runs
    (options, result), = [(o, r) for o, r in results.items() if o.uncertainty_corner is None]
    h = result.runs[0].history
    assert_multipliers(recorded(h), expected_process(h["t"], 5, duration))
    assert np.ptp(h["p0"]) > 0  # time-varying, not a corner or the nominal
    assert_plant_saw_the_recorded_multipliers(result.runs[0], options)


def test_api_corner_run_feeds_corner_k(api_runs):
    _, results = api_runs
    (options, result), = [(o, r) for o, r in results.items() if o.uncertainty_corner is not None]
    h = result.runs[0].history
    want = expected_corner(CORNER)
    assert_multipliers(recorded(h), {n: np.full_like(h["t"], v) for n, v in want.items()})
    assert_plant_saw_the_recorded_multipliers(result.runs[0], options)


def _cli_history(tmp_path, *flags):
    out = tmp_path / "run"
    code = main(["simulate", "--scenario", "paper-case2", "--duration", "2", "--no-plots", "--quiet",
                 "--out", str(out), *flags])
    assert code == 0
    z = np.load(out / "histories.npz")
    csv = np.genfromtxt(out / "uncertainty.csv", delimiter=",", names=True)
    return {k[len("run0/"):]: z[k] for k in z.files if k.startswith("run0/")}, csv


def test_cli_seed_reaches_the_plant_in_eq42_order(tmp_path):
    h, csv = _cli_history(tmp_path, "--seed", "5")
    assert_multipliers(recorded(h), expected_process(h["t"], 5, 2.0))
    t_u, values = sample_uncertainty(2.0 + GRID, GRID, 5)
    np.testing.assert_allclose(csv["t_s"], t_u, atol=1e-9)
    for j, name in enumerate(UNCERTAINTY_NAMES):  # the saved file names its columns in the same order
        np.testing.assert_allclose(csv[name], values[:, j], rtol=1e-9)


def test_cli_corner_reaches_the_plant(tmp_path):
    h, csv = _cli_history(tmp_path, "--corner", str(CORNER))
    want = expected_corner(CORNER)
    assert_multipliers(recorded(h), {n: np.full_like(h["t"], v) for n, v in want.items()})
    for name in UNCERTAINTY_NAMES:
        np.testing.assert_allclose(csv[name], want[name], rtol=1e-9)


@pytest.mark.parametrize("seed", [2, 11])
def test_the_five_channels_are_mutually_uncorrelated(seed):
    """Sample correlations of independent channels are ~N(0, s^2) with s^2 = sum_k rho(k dt)^2 / n.

    rho(lag) = (1 + |lag| / T) exp(-|lag| / T), T = tau / 2, is the documented autocorrelation of
    each channel; for two independent channels with that autocorrelation, the variance of the
    sample correlation over n samples is sum over all lags of rho^2, divided by n.  Clipping at
    3 sigma changes this by far less than the 5 s margin.
    """
    settings = UncertaintySettings()
    dt, duration = 0.5, 40000.0
    _, v = sample_uncertainty(duration, dt, seed, settings)
    n = v.shape[0]
    T = settings.correlation_time / 2
    lags = np.arange(-n + 1, n) * dt
    rho = (1 + np.abs(lags) / T) * np.exp(-np.abs(lags) / T)
    s = math.sqrt(float(np.sum(rho**2)) / n)  # ~0.018 here
    r = np.corrcoef(v.T)
    off = r[~np.eye(len(UNCERTAINTY_NAMES), dtype=bool)]
    assert np.max(np.abs(off)) < 5 * s, (r, s)
    # Each channel does vary with its own Table 1 sigma (a constant channel would be trivially uncorrelated).
    np.testing.assert_allclose(v.std(axis=0), settings.sigma, rtol=0.1)


# Golden metrics of one seeded and one corner run, like the nominal golden test in test_simulation.py:
# the runs are deterministic, so a drift is a change in the model, controller, integration or wiring.
GOLDEN = {  # whole 800 s paper-case2 run, closed-form allocator, compiled backend
    "seed 5": (SimulationOptions(seed=5), {"max_abs_V_error_mps": 6.842728, "max_abs_gamma_error_deg": 0.162437,
                                           "rms_V_error_mps": 1.092793, "rms_gamma_error_deg": 0.045439}),
    f"corner {CORNER}": (SimulationOptions(uncertainty_corner=CORNER),
                         {"max_abs_V_error_mps": 19.878465, "max_abs_gamma_error_deg": 0.061104,
                          "rms_V_error_mps": 3.481931, "rms_gamma_error_deg": 0.020930}),
}


@pytest.mark.parametrize("case", sorted(GOLDEN))
def test_golden_metrics_of_a_seeded_and_a_corner_run(case):
    options, golden = GOLDEN[case]
    m = simulate_scenario(SCENARIOS["paper-case2"], options, progress=False).metrics[0]
    assert m["status"] == "ok" and m["samples"] == 800_000
    for key, value in golden.items():
        assert m[key] == pytest.approx(value, rel=1e-4), key


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf", "1e9"])
def test_simulate_rejects_a_bad_duration_with_one_line(value, tmp_path, capsys):
    code = main(["simulate", "--duration", value, "--no-plots", "--quiet", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert err[-1].startswith("hsv simulate: error: --duration must be in (0, 1e5] s, got ")
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("value", ["0", "101"])
def test_simulate_rejects_bad_substeps_naming_the_flag(value, tmp_path, capsys):
    code = main(["simulate", "--substeps", value, "--duration", "1", "--no-plots", "--quiet",
                 "--out", str(tmp_path / "x")])
    assert code == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == \
        f"hsv simulate: error: --substeps must be in [1, 100], got {value}"
    assert not (tmp_path / "x").exists()


def test_substeps_reach_the_plant_integrator():
    """With substeps = 3 the logged states are 3 RK4 substeps apart, not 1."""
    options = SimulationOptions(seed=5, substeps=3, log_interval=SimulationOptions().controller.dt)
    run = simulate_scenario(short(0.5), options, progress=False).runs[0]
    assert_plant_saw_the_recorded_multipliers(run, options)
    h = run.history
    X = np.array([h[n] for n in STATE_NAMES])
    U = np.array([h[n] for n in ("beta_c", "delta_e", "phi")])
    P = np.array([h[f"p{j}"] for j in range(len(UNCERTAINTY_NAMES))])
    one = plant_step_function(options.params, options.aero, options.controller.dt, 1)
    X1 = np.asarray(one.map(X.shape[1] - 1)(X[:, :-1], U[:, :-1], P[:, :-1]))
    scale = np.max(np.abs(X), axis=1, keepdims=True) + 1e-3
    assert np.max(np.abs(X1 - X[:, 1:]) / scale) > 1e-12  # measured 1.7e-11; exact agreement above is 0


@pytest.mark.parametrize("dV", [-3000.0, 3000.0])
def test_the_plant_gets_the_throttle_clipped_to_its_range(nominal_trim, dV):
    """A 3000 m/s speed command drives the velocity loop's throttle beyond [throttle_min, throttle_max]."""
    from hsv_casadi.control.controller import build_controller
    from sims.closed_loop import run_closed_loop
    point = nominal_trim
    ctrl = build_controller()
    X0 = np.r_[point.x, ctrl.initial_state(point.x, point.u, 0.0, point.V, 0.0)]

    def exogenous(a, b):
        return np.tile(np.r_[point.V + dV, 0.0, 0.0, np.ones(5)][:, None], (1, b - a))

    h = run_closed_loop(ctrl, X0, exogenous, 20_000, log_every=1, on_divergence="stop").history
    P = ctrl.params
    raw = h["beta_c_unclipped"]
    outside = (raw < P.throttle_min) | (raw > P.throttle_max)
    assert outside.sum() > 1000  # the command does leave the range
    np.testing.assert_array_equal(h["beta_c"], np.clip(raw, P.throttle_min, P.throttle_max))
    np.testing.assert_array_equal(h["sat_throttle"] > 0.5, outside)
