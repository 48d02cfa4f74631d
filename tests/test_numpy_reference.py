"""The hand-written NumPy reference of the benchmark is the closed loop the generated code runs.

It is written from the equations, not from the CasADi graph, so agreement here cross-checks both.
Tolerances are what the arithmetic allows: the two differ only in the order of the additions in the
small matrix-vector products (NumPy's ``@`` against CasADi's loop), i.e. in the last bits.
"""
import contextlib
import io

import numpy as np
import pytest

from hsv_casadi.bench.numpy_reference import NumpyClosedLoop, nominal_flight_setup, time_numpy_loop
from hsv_casadi.bench.python_reference import time_python_loop
from hsv_casadi.control.controller import ControllerSettings, build_controller
from hsv_casadi.core.model import NX
from sims.bookkeeping import OUTPUT_NAMES
from sims.closed_loop import closed_loop_function

#: One step: relative error, and an absolute floor for entries that are pure cancellation (the third
#: state of a filter at rest, ~1e-19, where only the order of the additions decides the last bits).
STEP_RTOL, STEP_ATOL = 1e-13, 1e-16  # reached: 1.2e-14 relative, 6e-20 absolute; most entries bit-identical
#: Short flight: error against each state's largest magnitude over the flight.
FLIGHT_TOL = 1e-11  # reached: 2.9e-12 over 2.5 s (the high-gain adaptation amplifies last-bit differences)


class RecordingLoop(NumpyClosedLoop):
    """The reference, noting which clipping and projection branches a step took."""

    def __init__(self, ctrl):
        super().__init__(ctrl)
        self.hits = set()

    def projection(self, theta, y, bounds, epsilon):
        out = NumpyClosedLoop.projection(theta, y, bounds, epsilon)
        if out != y:
            self.hits.add("projection scaled")
        return out

    def kappa_filter(self, z, kappa_c):
        if not 0.0 <= z[1] <= 1.0:  # z[1] is the output C z of F_p
            self.hits.add("kappa clipped")
        return super().kappa_filter(z, kappa_c)

    def adapt(self, lm, theta, y, which):
        out = super().adapt(lm, theta, y, which)
        if out in lm.bounds[which]:
            self.hits.add("estimate saturated")
        return out


@pytest.fixture(scope="module")
def setup():
    ctrl, X0, W, dt = nominal_flight_setup(0.01)
    return ctrl, X0, W[0], closed_loop_function(ctrl)


def off_trim_points(ctrl, X0, w0, seed=0):
    """Seeded points around the trim: random states, estimates in the projection boundary layers, D(s) states
    scaled until the throttle, elevator and nozzle clip, the filtered kappa outside [0, 1], both thrust-fit
    branches, random multipliers."""
    rng = np.random.default_rng(seed)
    L = ctrl.layout
    points = []
    for i in range(12):
        X = X0 * (1 + 0.05 * rng.standard_normal(X0.size))
        c = X[NX:]  # a view: the controller state, indexed by the layout
        w = np.r_[X0[0] + rng.uniform(-300, 300), rng.uniform(-0.02, 0.02), rng.uniform(0, 1),
                  1 + 0.2 * rng.uniform(-1, 1, 5)]
        for loop in ("velocity", "flight_path", "pitch"):
            design = ctrl.loops[loop].design
            for est in ("omega", "chi", "sigma"):
                lo, hi = getattr(design.bounds, est)
                if i % 3 == 1:  # inside the boundary layer or at a bound, either side
                    c[L[f"{loop}.{est}"]] = rng.choice([lo, hi]) + rng.uniform(-0.02, 0.02) * (hi - lo)
            c[L[f"{loop}.x_hat"]] += rng.normal(0, 0.05, ctrl.loops[loop].design.n) * (i % 2)
        if i % 4 == 2:
            c[L["pitch.z"]] *= (-400.0, 400.0)[i // 4 % 2]  # demands beyond both deflection limits
            c[L["velocity.z"]] *= (-3.0, 3.0)[i // 4 % 2]  # throttle below 0 or beyond 2
        if i in (3, 7):
            c[L["kappa"]][1] = (-0.02, 1.02)[i // 4]  # filtered kappa outside [0, 1]: clipped
        X[5] = (0.5, 0.95, 1.05, 1.5)[i // 2 % 4] if i % 2 else X[5]  # plant throttle: both C_T branches, near the kink
        points.append((X, w))
    return points


def test_step_equals_the_generated_step_at_trim_and_off_trim(setup):
    ctrl, X0, w0, f = setup
    loop = RecordingLoop(ctrl)
    sat = {n: 0 for n in ("sat_throttle", "sat_elevator", "sat_nozzle")}
    worst = 0.0
    for X, w in [(X0, w0)] + off_trim_points(ctrl, X0, w0):
        mine = loop.step(X, w)
        ref, out = (np.asarray(v).ravel() for v in f(X, w))
        np.testing.assert_allclose(mine, ref, rtol=STEP_RTOL, atol=STEP_ATOL)
        big = np.abs(ref) > 1e-9
        worst = max(worst, np.max(np.abs(mine - ref)[big] / np.abs(ref[big])))
        for n in sat:
            sat[n] += out[OUTPUT_NAMES.index(n)] > 0.5
    # The points really exercise every clipping and projection branch (each checked against the generated step).
    assert all(sat.values()), sat
    assert loop.hits == {"projection scaled", "estimate saturated", "kappa clipped"}, loop.hits
    assert worst < 1e-13


def test_step_matches_instantaneous_norm_and_literal_velocity_reference(setup):
    _, X0, w0, _ = setup
    ctrl = build_controller(ControllerSettings(norm="instantaneous", velocity_reference="literal"))
    f, loop = closed_loop_function(ctrl), NumpyClosedLoop(ctrl)
    for X, w in off_trim_points(ctrl, X0, w0, seed=1)[:4]:
        np.testing.assert_allclose(loop.step(X, w), np.asarray(f(X, w)[0]).ravel(), rtol=STEP_RTOL, atol=STEP_ATOL)


def test_every_exogenous_input_is_wired(setup):
    """Changing one entry of w moves the reference's step, and it then matches the generated step at the new w
    only (a dropped or swapped multiplier or command fails here)."""
    ctrl, X0, w0, f = setup
    loop = NumpyClosedLoop(ctrl)
    X, w = off_trim_points(ctrl, X0, w0)[0]
    base = np.asarray(f(X, w)[0]).ravel()
    for i, delta in enumerate([50.0, 0.01, 0.3, 0.05, 0.05, 0.05, 0.05, 0.05]):
        w2 = w.copy()
        w2[i] += delta
        mine = loop.step(X, w2)
        assert np.max(np.abs(mine - base) - STEP_ATOL - STEP_RTOL * np.abs(base)) > 0, f"w[{i}] has no effect"
        np.testing.assert_allclose(mine, np.asarray(f(X, w2)[0]).ravel(), rtol=STEP_RTOL, atol=STEP_ATOL)


def test_short_flight_with_command_kappa_and_multiplier_steps_matches_the_vm_history():
    ctrl, X0, W, _ = nominal_flight_setup(2.5)
    W = W.copy()
    W[500:, 0] += 50.0  # V_c step at 0.5 s
    W[800:, 1] += 0.3 * np.pi / 180  # gamma_c step
    W[1200:, 2] = 0.8  # kappa change
    W[1800:, 3:] = [1.1, 0.9, 1.05, 0.95, 1.1]  # multipliers
    vm, _ = closed_loop_function(ctrl).mapaccum("flight", W.shape[0])(X0, W.T)
    vm = np.asarray(vm).T
    loop = NumpyClosedLoop(ctrl)
    mine = np.empty_like(vm)
    X = X0
    for k in range(W.shape[0]):
        X = mine[k] = loop.step(X, W[k])
    scale = np.max(np.abs(vm), axis=0)
    assert np.all(np.abs(mine - vm) <= FLIGHT_TOL * scale)
    assert np.ptp(vm[:, 0]) > 1e-3 and np.ptp(vm[:, NX + ctrl.layout["kappa"].start]) > 1e-4  # the steps acted


def test_timed_flight_is_the_python_references_flight():
    mine, ops = time_numpy_loop(0.2), time_python_loop(0.2)
    assert set(mine) == set(ops) and mine["steps"] == ops["steps"] == 200 and mine["us_per_step"] > 0
    np.testing.assert_allclose(mine["final_state"], ops["final_state"], rtol=1e-12, atol=1e-15)


def test_rejects_what_it_does_not_implement():
    with pytest.raises(ValueError, match="closed-form"):
        NumpyClosedLoop(build_controller(ControllerSettings(allocator="qp")))


def test_bench_reports_the_handwritten_reference_beside_the_others(monkeypatch):
    """``hsv bench`` times the hand-written loop as a third reference, with its speed-ups (the flights are stubbed)."""
    import types

    import hsv_casadi.bench.benchmark as bench

    run = types.SimpleNamespace(compute_time_s=0.1, steps=800_000)
    monkeypatch.setattr(bench, "simulate_scenario", lambda *a, **k: types.SimpleNamespace(runs=[run]))
    report = bench.run_benchmark(repeats=1, backends=("compiled",), process=False, python_reference_s=0.005,
                                 callgrind=False)
    for key in ("numpy_handwritten_reference", "numpy_reference", "python_reference"):
        ref = report[key]
        assert ref["steps"] == 5 and ref["scaled_800s_flight_wall_s"] == pytest.approx(ref["wall_time_s"] * 160_000)
        assert ref["scaled_800s_flight_wall_s"] > 0 and ref["scaled_800s_flight_cpu_s"] >= 0
        ratios = report[f"speedup_vs_{key}"]
        assert ratios["in_process_nominal_flight_wall"] == pytest.approx(
            ref["scaled_800s_flight_wall_s"] / report["runs"][0]["wall_time_s"])
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        bench.print_report(report)
    assert "hand-written NumPy loop:" in printed.getvalue()
    assert "speed-up vs the hand-written NumPy loop, in_process_nominal_flight_wall" in printed.getvalue()
