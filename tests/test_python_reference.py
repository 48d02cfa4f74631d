"""The benchmark's plain-Python reference loop is the same closed loop as the generated code."""
import numpy as np
import pytest

from hsv_casadi.bench.python_reference import python_step
from hsv_casadi.control.controller import ControllerSettings, build_controller
from sims.closed_loop import closed_loop_function


@pytest.mark.parametrize("on_numpy", [False, True])
def test_python_step_reproduces_the_closed_loop_step(nominal_trim, on_numpy):
    for allocator in ("closed-form", "qp"):
        ctrl = build_controller(ControllerSettings(allocator=allocator))
        point = nominal_trim
        X = np.r_[point.x, ctrl.initial_state(point.x, point.u, 0.2, point.V, 0.0)]
        f = closed_loop_function(ctrl)
        step = python_step(f, numpy=on_numpy)
        rng = np.random.default_rng(0)
        for _ in range(3):  # off-trim points exercise the clipping branches too
            Xk = X * (1 + 0.05 * rng.standard_normal(X.size))
            w = np.r_[point.V + 300.0, 0.01, 0.6, 1 + 0.2 * rng.standard_normal(5)]
            X_next, out = step(*((Xk, w) if on_numpy else (Xk.tolist(), w.tolist())))
            assert all(type(v) is (np.float64 if on_numpy else float) for v in X_next)
            ref_X, ref_out = (np.asarray(v).ravel() for v in f(Xk, w))
            np.testing.assert_allclose(X_next, ref_X, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(out, ref_out, rtol=1e-12, atol=1e-9)
