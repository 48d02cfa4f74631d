"""Independent oracles for whole flights: the hand-written reference flies the runs the goldens quote.

The golden metrics (tests/test_simulation.py, tests/test_wiring.py) were the project's own earlier output.
Here the hand-written reference (``hsv_casadi.bench.numpy_reference``, run on Python floats by
``tests/scalar_reference.py``: same laws, ~15x faster) flies the whole 800-s ``paper-case2`` nominal run,
the seed-5 run and the corner-6 run from its own rest state, computes the metrics itself at every step, and
both the simulator's metrics and the golden numbers are checked against it.  Off level flight (a 2 deg
climb, and 5000 m/s at 45 km) the same reference checks short closed-loop runs with command steps.

Costs (2-core machine, measured 2026-12-22): the reference ~66 us per step (53 s CPU for 800 s), the
compiled simulator 0.8 s for the same run.
"""
import dataclasses

import numpy as np
import pytest

from hsv_casadi.bench.numpy_reference import NumpyClosedLoop, nominal_flight_setup
from hsv_casadi.control.references import reference_trajectory
from hsv_casadi.core.model import NX, STATE_NAMES
from hsv_casadi.core.units import DEG
from sims.scenarios import SCENARIOS, SimulationOptions, simulate_scenario
from tests.scalar_reference import ScalarClosedLoop, fly_in_subprocesses, reference_setup, rest_state
from tests.test_numpy_reference import STEP_ATOL, STEP_RTOL, off_trim_points
from tests.test_wiring import CORNER, GOLDEN
from trim import trim

METRICS = ("max_abs_V_error_mps", "max_abs_gamma_error_deg", "rms_V_error_mps", "rms_gamma_error_deg")
#: Simulator against reference for the 800-s runs: (metrics, relative; plant states before / after ``SPLIT_S``,
#: fraction of each state's range over the flight).  Measured 2026-12-22: nominal metrics 1.4e-13 (max |V err|
#: bit-equal), seed 5 1.8e-14; the states of both pass 1e-9 (not measured closer).  Corner 6 agrees to 1e-12 of
#: each state's range up to 583.35 s; there the throttle command sits on its clip (3123 saturated steps) and the
#: nozzle on its limit (159), the loop has lost authority, and a last-bit difference moves the step at which the
#: throttle leaves its clip: 4.2e-3 of beta_dot's range, 2.0e-4 of q's, 1.3e-8 of V's, before it decays; metrics
#: 7.1e-9 relative (V), 2.5e-9 (RMS gamma).
SPLIT_S = 583.0
TOLERANCES = {"nominal": (1e-12, 1e-9, 1e-9), "seed 5": (1e-12, 1e-9, 1e-9), f"corner {CORNER}": (3e-8, 1e-9, 2e-2)}
#: The 6-digit goldens are the reference's numbers rounded: |golden - reference| <= half a unit in the last digit.
GOLDEN_NOMINAL = {"max_abs_V_error_mps": 0.379536, "max_abs_gamma_error_deg": 0.056584}


# ------------------------------------------------------------------------------------- the float copy itself

def test_the_float_reference_is_the_numpy_reference_step_by_step():
    """At trim, at the seeded off-trim points of test_numpy_reference (every clipping and projection branch)
    and along a 0.3-s flight with command, kappa and multiplier steps."""
    ctrl, X0, W, _ = nominal_flight_setup(0.3)
    W = W.copy()
    W[100:, 0] += 50.0
    W[150:, 1] += 0.3 * DEG
    W[200:, 2] = 0.8
    W[250:, 3:] = [1.1, 0.9, 1.05, 0.95, 1.1]
    fast, ref = ScalarClosedLoop(ctrl), NumpyClosedLoop(ctrl)
    points = [(X0, W[0])] + off_trim_points(ctrl, X0, W[0])
    X = X0
    for k in range(W.shape[0]):
        points.append((X, W[k]))
        X = ref.step(X, W[k])
    for X, w in points:
        x, c, _, _ = fast.step(list(X[:NX]), list(X[NX:]), list(w))
        np.testing.assert_allclose(np.array(x + c), ref.step(X, w), rtol=STEP_RTOL, atol=STEP_ATOL)
    # The metrics it carries: errors of the step's start against V_r = z_V[1], gamma_r = z_gamma[1].
    m = fast.fly(X0, W[:3])
    V_r = X0[NX + ctrl.layout["ref"].start + 1]
    assert m["samples"] == 3 and m["max_abs_V_error_mps"] >= abs(X0[0] - V_r)


def test_its_rest_state_is_the_controllers_initial_state():
    """Written out independently (filters on V0, gamma0, kappa0; omega_hat from the analytic sensitivity): equal to
    Controller.initial_state to 2e-15 relative (measured 3.6e-16) at the cruise and on a 2 deg climb."""
    ctrl, X0, _, _ = nominal_flight_setup(0.01)
    scenario = SCENARIOS["paper-case2"]
    V0, kappa0 = scenario.reference.V0, scenario.runs[0].initial
    cruise = trim(V0, scenario.altitude, 0.0, kappa0)
    np.testing.assert_allclose(rest_state(ctrl, cruise, V0, 0.0, kappa0), X0, rtol=2e-15, atol=0)
    for V, h, gamma0 in OFF_LEVEL.values():
        climb = trim(V, h, gamma0, kappa0)
        c0 = ctrl.initial_state(climb.x, climb.u, kappa0, V, gamma0)
        np.testing.assert_allclose(rest_state(ctrl, climb, V, gamma0, kappa0)[NX:], c0, rtol=2e-15, atol=0)


# ------------------------------------------------------------------------------------- off level flight

OFF_LEVEL = {  # name -> (V0 m/s, altitude m, gamma0 rad): a climbing trim, and another speed and altitude
    "climb 2 deg at the cruise": (4590.28, 33528.0, 2 * DEG),
    "5000 m/s at 45 km, climb 1 deg": (5000.0, 45000.0, 1 * DEG),
}
OFF_LEVEL_DURATION = 12.0  # s: commands step at 2 s and 6 s
#: Simulator against reference over the off-level runs, measured 2026-12-22: plant states 8.0e-11 of each state's
#: range (beta_dot at 5000 m/s; the others <= 6.1e-12), metrics 1.9e-13 relative; the logged V_r, gamma_r equal
#: the reference's bit for bit; reference_trajectory's V_r 1.0e-13 relative, gamma_r and the F_gamma states 5.2e-15
#: rad, the F_V states 2.3e-9 m/s (the recursion on absolute values against reference_trajectory's deviations).
OFF_LEVEL_STATE_TOL, OFF_LEVEL_METRIC_RTOL = 3e-10, 1e-12
TRAJ_V_RTOL, TRAJ_GAMMA_ATOL, TRAJ_ZV_ATOL = 4e-13, 2e-14, 1e-8


def off_level_scenario(V0, altitude, gamma0):
    base = SCENARIOS["paper-case2"]
    ref = dataclasses.replace(base.reference, V0=V0, gamma0=gamma0, V_step_times=(2.0,), V_step_sizes=(20.0,),
                              gamma_step_times=(2.0, 6.0), gamma_step_sizes=(0.2 * DEG, -0.4 * DEG))
    return dataclasses.replace(base, reference=ref, altitude=altitude, duration=OFF_LEVEL_DURATION)


@pytest.mark.parametrize("case", sorted(OFF_LEVEL))
def test_off_level_runs_match_the_reference(case):
    """Closed loop from a climbing trim (gamma0 != 0) and at another speed and altitude, seeded multipliers:
    the simulator's logged states, references and metrics equal the hand-written reference's flight from its
    own rest state; the logged references also equal ``reference_trajectory`` of the scenario."""
    scenario = off_level_scenario(*OFF_LEVEL[case])
    options = SimulationOptions(seed=3)
    result = simulate_scenario(scenario, options, progress=False)
    m, h = result.metrics[0], result.runs[0].history
    assert m["status"] == "ok"
    log_every = int(round(options.log_interval / options.controller.dt))
    ctrl, X0, W = reference_setup(scenario, options)
    mine = ScalarClosedLoop(ctrl).fly(X0, W, keep_every=log_every)
    kept = mine["kept"]
    n = min(len(kept), h["t"].size)
    assert n == h["t"].size == int(OFF_LEVEL_DURATION / options.log_interval)
    for i, name in enumerate(STATE_NAMES):
        scale = np.ptp(kept[:n, i]) + 1e-6 * max(1.0, np.max(np.abs(kept[:n, i])))
        assert np.max(np.abs(h[name][:n] - kept[:n, i])) <= OFF_LEVEL_STATE_TOL * scale, name
    ref_at = ctrl.layout["ref"].start
    V_r, gamma_r = kept[:n, NX + ref_at + 1], kept[:n, NX + ref_at + 4]
    np.testing.assert_allclose(h["V_r"][:n], V_r, rtol=1e-15, atol=0)
    np.testing.assert_allclose(h["gamma_r"][:n], gamma_r, rtol=0, atol=1e-16)
    traj = reference_trajectory(options.controller.dt, OFF_LEVEL_DURATION, scenario.reference)
    np.testing.assert_allclose(traj.V_r[::log_every][:n], V_r, rtol=TRAJ_V_RTOL, atol=0)
    np.testing.assert_allclose(traj.gamma_r[::log_every][:n], gamma_r, rtol=0, atol=TRAJ_GAMMA_ATOL)
    z = kept[:n, NX + ref_at:NX + ref_at + 6]  # the filter states themselves, not only their outputs
    np.testing.assert_allclose(traj.z_V[::log_every][:n], z[:, :3], rtol=0, atol=TRAJ_ZV_ATOL)
    np.testing.assert_allclose(traj.z_gamma[::log_every][:n], z[:, 3:], rtol=0, atol=TRAJ_GAMMA_ATOL)
    for key in METRICS:
        assert m[key] == pytest.approx(mine[key], rel=OFF_LEVEL_METRIC_RTOL), key
    # The run starts on the climb and follows the steps (the comparison is not between two resting runs).
    assert h["gamma"][0] == pytest.approx(scenario.reference.gamma0, abs=1e-12)
    assert mine["max_abs_gamma_error_deg"] > 1e-2 and np.ptp(h["gamma"]) > 3e-4  # measured >= 0.032 deg, 5.3e-4 rad


# ------------------------------------------------------------------------------------- the 800-s goldens

CASES = {"nominal": SimulationOptions(nominal=True), "seed 5": GOLDEN["seed 5"][0],
         f"corner {CORNER}": GOLDEN[f"corner {CORNER}"][0]}


@pytest.fixture(scope="module")
def reference_flights(tmp_path_factory):
    """The reference's 800-s flights of the three cases, two at a time in fresh processes (~2 min wall)."""
    scenario = SCENARIOS["paper-case2"]
    return fly_in_subprocesses({case: (scenario, options) for case, options in CASES.items()},
                               tmp_path_factory.mktemp("reference-flights"))


@pytest.mark.parametrize("case", sorted(CASES))
def test_800s_paper_case2_run_and_its_goldens_match_the_reference(case, reference_flights):
    """The simulator's metrics equal the reference's (TOLERANCES), the trajectories agree once per second, and
    the golden numbers of test_simulation / test_wiring are the reference's numbers rounded to their 6 digits."""
    options = CASES[case]
    mine = reference_flights[case]
    result = simulate_scenario(SCENARIOS["paper-case2"], options, progress=False)
    m, h = result.metrics[0], result.runs[0].history
    assert m["status"] == "ok" and m["samples"] == mine["samples"] == 800_000
    metric_rtol, before, after = TOLERANCES[case]
    for key in METRICS:
        assert m[key] == pytest.approx(mine[key], rel=metric_rtol), key
    assert m["t_max_abs_V_error_s"] == pytest.approx(mine["t_max_V_s"], abs=1e-9)
    assert m["t_max_abs_gamma_error_s"] == pytest.approx(mine["t_max_gamma_s"], abs=1e-9)
    every = int(round(1.0 / options.log_interval))
    kept = mine["kept"]  # the state at each whole second
    early = np.arange(len(kept)) < SPLIT_S
    for i, name in enumerate(STATE_NAMES):
        diff = np.abs(h[name][::every][:len(kept)] - kept[:, i])
        scale = np.ptp(kept[:, i]) + 1e-9
        assert np.max(diff[early]) <= before * scale and np.max(diff) <= after * scale, name
    golden = GOLDEN_NOMINAL if case == "nominal" else GOLDEN[case][1]
    for key, value in golden.items():
        assert abs(mine[key] - value) <= 0.5e-6 * (1 + 1e-9), (key, mine[key], value)
