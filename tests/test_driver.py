"""The compiled flight driver: its exogenous inputs are the definition's, bit for bit, and its two input modes agree.

The driver evaluates w = [V_c, gamma_c, kappa_c, p] in C from the run's tables instead of Python
building them per chunk; these tests compare it with :meth:`sims.exogenous.RunInputs.evaluate`
(the definition: ``command_steps``, ``KappaSchedule.value``, ``np.interp``) at every step of whole
800-s flights, so a swapped channel, an off-by-one step time or a wrong interpolation formula fails.
"""
import dataclasses

import numpy as np
import pytest

from hsv_casadi.control.controller import build_controller
from hsv_casadi.control.references import ReferenceScenario
from sims import SCENARIOS, SimulationOptions, simulate_scenario
from sims.closed_loop import run_closed_loop
from sims.bookkeeping import STAT_NAMES
from sims.driver import flight_library
from sims.exogenous import EXOGENOUS_NAMES, RunInputs
from sims.scenarios import KappaSchedule, Scenario, run_inputs, uncertainty_realization

DT = 0.001
STEPS = 800_000  # the whole paper-case2 flight


@pytest.fixture(scope="module")
def library():
    return flight_library(build_controller(), 1)


def _inputs(scenario, schedule, options):
    t_u, p_u = uncertainty_realization(scenario.duration, options)
    return run_inputs(scenario, schedule, DT, t_u, p_u)


CASES = {
    "paper-case2 seed 3": ("paper-case2", 0, SimulationOptions(seed=3)),
    "paper-case2 nominal": ("paper-case2", 0, SimulationOptions(nominal=True)),
    "paper-case2 corner 17": ("paper-case2", 0, SimulationOptions(uncertainty_corner=17)),
    "paper-case1 kappa 0.6 seed 8": ("paper-case1", 2, SimulationOptions(seed=8)),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_driver_inputs_equal_the_definition_at_every_step(case, library):
    name, run, options = CASES[case]
    scenario = SCENARIOS[name]
    inputs = _inputs(scenario, scenario.runs[run], options)
    tables = inputs.tables()
    for start in range(0, STEPS, 200_000):  # in pieces: the cursors must also restart correctly
        stop = start + 200_000
        expected, got = inputs.evaluate(start, stop), library.inputs(tables, start, stop)
        for i, n in enumerate(EXOGENOUS_NAMES):
            assert np.array_equal(got[i], expected[i]), (n, start, np.flatnonzero(got[i] != expected[i])[:5])
    assert not inputs.constant or np.all(expected[3:] == expected[3:, :1])
    before, after = inputs.evaluate(0, 1)[:, 0], inputs.evaluate(150_000, 150_001)[:, 0]
    assert after[0] - before[0] == 500.0 and after[1] > before[1]  # the flight has its steps


def test_unsorted_repeated_and_early_steps_and_inputs_past_the_last_sample(library):
    """Kappa steps given out of order and twice at one time; a step at t = 0; steps beyond the samples' grid."""
    ref = ReferenceScenario(V_step_times=(0.0, 0.0005, 2.0), V_step_sizes=(10.0, -3.0, 7.0),
                            gamma_step_times=(0.3, 0.3), gamma_step_sizes=(0.01, -0.004))
    schedule = KappaSchedule(0.5, (1.2, 0.4, 1.2), (-0.2, 0.3, 0.1))
    scenario = Scenario("t", "t", (schedule,), reference=ref, duration=1.0)
    rng = np.random.default_rng(4)
    t_u = np.arange(7) * 0.17  # ends before the last step: np.interp holds the last value
    p_u = 1.0 + 0.2 * rng.standard_normal((7, 5))
    inputs = run_inputs(scenario, schedule, DT, t_u, p_u)
    expected, got = inputs.evaluate(0, 3000), library.inputs(inputs.tables(), 0, 3000)
    assert np.array_equal(got, expected)
    assert got[0, 0] == ref.V0 + 10.0 and got[0, 1] == ref.V0 + 7.0 and got[2, 500] == pytest.approx(0.8, abs=1e-15)


def test_many_steps_and_non_finite_samples():
    """Twelve command steps (a matrix product of the step sums would round by chunk length) and samples
    holding +-inf (np.interp's NaN fallback branch), evaluated in pieces of several lengths."""
    rng = np.random.default_rng(12)
    times = tuple(np.sort(rng.uniform(0.0, 2.5, 12)).round(3))
    ref = ReferenceScenario(V_step_times=times, V_step_sizes=tuple(rng.normal(0, 50, 12)),
                            gamma_step_times=times, gamma_step_sizes=tuple(rng.normal(0, 0.01, 12)))
    kappa_sizes = np.diff(np.r_[0.5, rng.uniform(0.1, 0.9, 12)])
    schedule = KappaSchedule(0.5, times, tuple(kappa_sizes))
    scenario = Scenario("t", "t", (schedule,), reference=ref, duration=3.0)
    t_u = np.arange(31) * 0.1
    p_u = 1.0 + 0.1 * rng.standard_normal((31, 5))
    p_u[4, 0], p_u[9, 1], p_u[9, 2] = np.inf, -np.inf, np.inf
    inputs = run_inputs(scenario, schedule, DT, t_u, p_u)
    lib = flight_library(build_controller(), 1)
    got = lib.inputs(inputs.tables(), 0, 3000)
    for size in (3000, 7, 1, 333):
        expected = np.hstack([inputs.evaluate(a, min(a + size, 3000)) for a in range(0, 3000, size)])
        assert np.array_equal(got, expected, equal_nan=True), size
    assert np.isinf(got[3, 400]) and np.isnan(got[3, 401]) == np.isnan(expected[3, 401])


def test_tables_and_explicit_inputs_fly_the_same_run(nominal_trim):
    """The driver's table mode and its W mode (inputs from Python, as any callable gives them) are one flight."""
    point = nominal_trim
    ctrl = build_controller()
    scenario = dataclasses.replace(SCENARIOS["paper-case2"], duration=6.0)
    inputs = _inputs(scenario, scenario.runs[0], SimulationOptions(seed=11))
    X0 = np.r_[point.x, ctrl.initial_state(point.x, point.u, 0.2, point.V, 0.0)]
    a = run_closed_loop(ctrl, X0, inputs, 6000, chunk=1000, log_every=7)
    b = run_closed_loop(ctrl, X0, inputs.evaluate, 6000, chunk=1000, log_every=7)
    assert a.steps == b.steps == 6000 and a.stats == b.stats
    for k in a.history:
        assert np.array_equal(a.history[k], b.history[k]), k
    assert np.array_equal(a.history["p2"], inputs.evaluate(0, 6000)[5, ::7])  # logged w is the step's w


def test_one_library_serves_every_chunk_and_log_interval(nominal_trim):
    """The generated code does not depend on the chunk length or the log interval (one compile per controller)."""
    ctrl = build_controller()
    assert flight_library(ctrl, 1) is flight_library(ctrl, 1)
    point = nominal_trim
    X0 = np.r_[point.x, ctrl.initial_state(point.x, point.u, 0.2, point.V, 0.0)]
    inputs = _inputs(dataclasses.replace(SCENARIOS["paper-case2"], duration=1.0), KappaSchedule(0.2),
                     SimulationOptions(nominal=True))
    runs = [run_closed_loop(ctrl, X0, inputs, 1000, chunk=c, log_every=e) for c, e in ((1000, 1), (300, 10), (77, 5))]
    assert runs[0].stats == runs[1].stats == runs[2].stats
    assert np.array_equal(runs[0].history["V"][::10], runs[1].history["V"])
    assert np.array_equal(runs[0].history["V"][::5], runs[2].history["V"])


def test_the_driver_stops_after_the_interval_in_which_the_run_died(nominal_trim, library):
    """A NaN multiplier from step 1234 kills the run there: the call ends with that interval, not the chunk."""
    point = nominal_trim
    ctrl = build_controller()
    X0 = np.r_[point.x, ctrl.initial_state(point.x, point.u, 0.0, point.V, 0.0)]
    W = np.tile(np.r_[point.V + 50.0, 0.0, 0.0, np.ones(5)], (5000, 1))
    W[1234:, 3] = np.nan
    Z = np.zeros(library.n_Z)
    Z[:X0.size] = X0
    stats = {n: X0.size + i for i, n in enumerate(STAT_NAMES)}
    Z[stats["alive"]], Z[stats["n_end"]], Z[stats["bad_step"]] = 1.0, 5000.0, -1.0
    Z_hist, samples = np.zeros((50, library.n_Z)), np.zeros((50, library.n_sample + library.n_w))
    intervals = library.run(Z, 0, 5000, 100, W, None, Z_hist, samples)
    assert intervals == 13  # steps 1200..1299 hold the failure
    assert Z[stats["alive"]] == 0.0 and Z[stats["bad_step"]] == 1234 and Z[stats["k"]] == 1300
    assert np.array_equal(Z_hist[12], Z, equal_nan=True) and not np.any(Z_hist[13:])


def test_the_driver_refuses_buffers_it_would_overrun(library):
    """Short, strided or wrongly typed buffers never reach the C loop (it writes raw rows)."""
    Z = np.zeros(library.n_Z)
    W = np.zeros((100, library.n_w))
    ok_hist, ok_samples = np.zeros((2, library.n_Z)), np.zeros((2, library.n_sample + library.n_w))
    for args in ((Z[:-1], W, ok_hist, ok_samples), (Z, W[:50], ok_hist, ok_samples),
                 (Z, W, ok_hist[:1], ok_samples), (Z, W, ok_hist, ok_samples[:, ::2]),
                 (Z.astype(np.float32), W, ok_hist, ok_samples)):
        with pytest.raises(ValueError, match="driver buffer"):
            library.run(args[0], 0, 100, 50, args[1], None, args[2], args[3])
    with pytest.raises(ValueError, match="W or their tables"):
        library.run(Z, 0, 100, 50, None, None, ok_hist, ok_samples)


def test_the_flight_source_compiles_strictly():
    """No implicit declarations (an error on GCC >= 14 and Clang >= 16) and no warnings at -Wall."""
    import subprocess
    from sims.driver import flight_source
    res = subprocess.run(["gcc", "-fsyntax-only", "-std=c99", "-Wall", "-Werror", "-Werror=implicit-function-declaration",
                          "-x", "c", "-"], input=flight_source(build_controller()), capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[:2000]


def test_a_callable_of_the_wrong_shape_is_refused_before_the_loop_reads_it(nominal_trim):
    point = nominal_trim
    ctrl = build_controller()
    X0 = np.r_[point.x, ctrl.initial_state(point.x, point.u, 0.2, point.V, 0.0)]
    for backend in ("compiled", "vm"):
        with pytest.raises(ValueError, match=r"returned shape \(8, 1\); expected \(8, 1000\)"):
            run_closed_loop(ctrl, X0, lambda a, b: np.ones((8, 1)), 1000, chunk=1000, backend=backend)


def test_the_divergence_message_replays_from_the_failing_intervals_start():
    """A baseline run from its own trim at corner 20 leaves the alpha envelope at step 68693, mid-chunk: the
    message names alpha and its value whatever the chunking (a replay from a wrong state would not)."""
    scenario = dataclasses.replace(SCENARIOS["paper-case2"], duration=70.0)
    messages = set()
    for chunk in (5000, 7000, 100_000):
        options = SimulationOptions(controller_kind="baseline", uncertainty_corner=20, start="uncertain-trim",
                                    chunk=chunk)
        run = simulate_scenario(scenario, options, progress=False).runs[0]
        assert run.diverged_at_s == pytest.approx(68.693) and run.steps == 68692
        messages.add(run.diverged)
    (message,) = messages
    assert message.startswith("simulation stopped at t = 68.6930 s (step 68693): alpha = 0.60094 ")


def test_a_last_partial_log_interval_runs_only_its_own_steps(nominal_trim, library):
    """7 steps logged every 5: intervals of 5 and 2 steps, the same flight as 7 single-step intervals.

    The buffers hold 10 steps of inputs, so a driver that ran the last interval whole would read defined
    memory and fly 3 steps too many (its step counter ``k`` would say 10)."""
    point = nominal_trim
    ctrl = build_controller()
    X0 = np.r_[point.x, ctrl.initial_state(point.x, point.u, 0.0, point.V, 0.0)]
    W = np.tile(np.r_[point.V + 50.0, 0.01, 0.0, np.ones(5)], (10, 1))
    W[:, 3] += 0.02 * np.arange(10)  # every step's input differs
    stats = {n: X0.size + i for i, n in enumerate(STAT_NAMES)}
    finals = {}
    for log_every in (5, 1, 7):
        Z = np.zeros(library.n_Z)
        Z[:X0.size] = X0
        Z[stats["alive"]], Z[stats["n_end"]], Z[stats["bad_step"]] = 1.0, 7.0, -1.0
        Z_hist, samples = np.zeros((7, library.n_Z)), np.zeros((7, library.n_sample + library.n_w))
        intervals = library.run(Z, 0, 7, log_every, W, None, Z_hist, samples)
        assert intervals == -(-7 // log_every)
        assert Z[stats["k"]] == 7.0 and Z[stats["n"]] == 7.0
        assert np.array_equal(Z_hist[intervals - 1], Z)
        finals[log_every] = Z
    assert np.array_equal(finals[5], finals[1]) and np.array_equal(finals[7], finals[1])
