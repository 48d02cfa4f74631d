"""The statistics accumulated inside the generated code equal those recomputed from a full-rate history."""
import dataclasses
import math

import numpy as np
import pytest

from hsv_casadi.control.controller import build_controller
from sims import SCENARIOS, SimulationOptions, run_closed_loop, simulate_scenario
from sims.closed_loop import EXOGENOUS_NAMES


@pytest.mark.parametrize("backend", ["compiled", "vm"])
def test_in_code_statistics_match_the_full_rate_history(backend):
    # log every step: the history is then every step's (state at its start, outputs) pair
    sc = dataclasses.replace(SCENARIOS["paper-case2"], duration=2.7)
    res = simulate_scenario(sc, SimulationOptions(seed=2, log_interval=0.001, chunk=1000, backend=backend),
                            progress=False)
    run, h = res.runs[0], res.runs[0].history
    assert run.steps == 2700 and h["t"].size == 2700 and run.stats.n == 2700  # partial last chunk not counted
    for err, peak, when, total in (("V_error", "max_V_err", "t_max_V_err", "sum_V_err2"),
                                   ("gamma_error", "max_gamma_err", "t_max_gamma_err", "sum_gamma_err2")):
        a = np.abs(h[err])
        assert getattr(run.stats, peak) == a.max()
        assert getattr(run.stats, when) == h["t"][np.argmax(a)]  # the first step reaching the peak
        assert getattr(run.stats, total) == pytest.approx(float(h[err] @ h[err]), rel=1e-12)
    for n in ("beta_c", "delta_e", "phi"):
        assert run.minima[n] == h[n].min() and run.maxima[n] == h[n].max()
    for n in ("sat_throttle", "sat_elevator", "sat_nozzle"):
        assert run.saturation_counts[n] == int(h[n].sum())
    demanded = res.runs[0].stats.max_moment_demand
    I_yy = SimulationOptions().params.pitch_inertia
    assert demanded == pytest.approx(np.abs(I_yy * h["delta_M_c"]).max(), rel=1e-15)
    moment_err = h["allocated_moment"] - I_yy * h["delta_M_c"]
    assert run.stats.max_moment_err <= np.abs(moment_err).max() + 1e-9 * demanded


def test_divergence_stops_the_statistics_at_the_first_bad_step(nominal_trim):
    point = nominal_trim
    ctrl = build_controller()
    X0 = np.r_[point.x, ctrl.initial_state(point.x, point.u, 0.0, point.V, 0.0)]

    def exogenous(a, b):
        w = np.tile(np.r_[point.V + 50.0, 0.0, 0.0, np.ones(5)][:, None], (1, b - a))
        w[len(EXOGENOUS_NAMES) - 5, (np.arange(a, b) >= 1234)] = np.nan  # C_L multiplier NaN from step 1234
        return w

    full = run_closed_loop(ctrl, X0, exogenous, 1234, chunk=1000, log_every=1)
    stopped = run_closed_loop(ctrl, X0, exogenous, 3000, chunk=1000, log_every=1, on_divergence="stop")
    assert stopped.diverged.startswith("simulation stopped at t = 1.2350 s (step 1235): V = nan")
    assert stopped.diverged_at_s == 1235 * 0.001 and stopped.steps == 1234 and stopped.stats == full.stats
    assert stopped.minima == full.minima and stopped.saturation_counts == full.saturation_counts
    for k, v in full.history.items():
        np.testing.assert_array_equal(stopped.history[k], v)
    assert math.isfinite(stopped.stats.max_V_err) and stopped.stats.max_V_err > 0


@pytest.mark.parametrize("poison, dies", [(None, False), (math.nan, True), (math.inf, True), (1e308, True)])
def test_a_step_dies_on_nan_inf_or_an_exploding_controller_state(nominal_trim, poison, dies):
    """The divergence monitor of one step: a NaN, an infinity or finite values beyond ~1e306 (their sum
    overflows) in the controller state kill the run; an ordinary state does not."""
    from sims.bookkeeping import STAT_NAMES, bookkeeping_step
    point = nominal_trim
    ctrl = build_controller()
    X0 = np.r_[point.x, ctrl.initial_state(point.x, point.u, 0.2, point.V, 0.0)]
    step = bookkeeping_step(ctrl, len(EXOGENOUS_NAMES), 1, full=False)
    Z = np.zeros(step.size1_in(0))
    Z[:X0.size] = X0
    si = {n: X0.size + i for i, n in enumerate(STAT_NAMES)}
    Z[si["alive"]], Z[si["n_end"]], Z[si["bad_step"]] = 1.0, 10.0, -1.0
    if poison is not None:  # the last two controller states (the pitch loop's)
        Z[X0.size - 2:X0.size] = poison
    out = np.asarray(step(Z, np.r_[point.V, 0.0, 0.2, np.ones(5)])).ravel()
    assert (out[si["alive"]] == 0.0) == dies and (out[si["bad_step"]] == 0.0) == dies
