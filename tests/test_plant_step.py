"""The plant step the simulations, the C export and the FMUs run is the classical RK4 of eqs. (1)-(5).

Checked against the Butcher tableau written out here on the model's derivative, at a step large
enough (50 ms) that any other tableau differs far above rounding.
"""
import numpy as np
import pytest

from hsv_casadi.core.model import vehicle_model
from hsv_casadi.core.params import AeroCoefficients, VehicleParams
from sims.closed_loop import plant_step_function

DT = 0.05  # s


def _rk4_by_hand(f, x, u, p, h):
    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


@pytest.mark.parametrize("substeps", [1, 3])
def test_plant_step_is_classical_rk4(substeps, nominal_trim):
    params, aero = VehicleParams(), AeroCoefficients()
    model = vehicle_model(params, aero)
    rng = np.random.default_rng(3)
    x = nominal_trim.x * (1 + rng.uniform(-0.02, 0.02, 7)) + np.r_[0, 0, 0.01, 0.005, 0.02, 0.05, 0.3]
    u = np.array([nominal_trim.u[0] * 1.1, nominal_trim.u[1] + 0.01, 0.02])
    p = np.array([1.05, 0.9, 1.1, 0.95, 1.02])

    def f(xk):
        return np.asarray(model.dynamics(xk, u, p)).ravel()

    want, h = x.copy(), DT / substeps
    for _ in range(substeps):
        want = _rk4_by_hand(f, want, u, p, h)
    got = np.asarray(plant_step_function(params, aero, DT, substeps)(x, u, p)).ravel()
    scale = np.abs(want - x) + 1e-12 * np.abs(x)  # judged against the change over the step
    assert np.all(np.abs(got - want) <= 1e-9 * scale + 1e-12 * np.abs(x))
    # The check has teeth: Heun's second-order step differs from RK4 by far more than the tolerance.
    heun = x + DT / 2 * (f(x) + f(x + DT * f(x)))
    assert np.max(np.abs(heun - want) / (np.abs(want - x) + 1e-300)) > 1e-6


def test_closed_loop_step_logs_the_plants_dynamic_pressure_thrust_and_moment(nominal_trim):
    """The ``dynamic_pressure``, ``thrust``, ``control_moment`` outputs are the plant's eq. (2)-(3) values
    under the Table 1 multipliers (not the controller's nominal model), in that order."""
    from hsv_casadi.control.controller import build_controller
    from hsv_casadi.core.effectiveness import dynamic_pressure, thrust
    from sims.closed_loop import OUTPUT_NAMES, closed_loop_function
    ctrl = build_controller()
    P, A = ctrl.params, ctrl.aero
    x = np.array(nominal_trim.x, float)
    c0 = ctrl.initial_state(x, nominal_trim.u, 0.0, nominal_trim.V, 0.0)
    p = np.array([1.05, 0.9, 1.1, 0.95, 1.07])  # eps_CMde = 1.07 changes the elevator's moment
    _, out = closed_loop_function(ctrl)(np.r_[x, c0], np.r_[nominal_trim.V + 20.0, 0.01, 0.3, p])
    out = np.asarray(out).ravel()
    u = out[:3]
    qbar = float(dynamic_pressure(x[0], x[1], P))
    T = float(thrust(qbar, x[5], P, A))  # the engine state beta, not the command
    moment = qbar * P.reference_area * P.mean_chord * P.elevator_coefficient * p[4] * u[1] + T * P.nozzle_arm * np.sin(u[2])
    got = {n: out[OUTPUT_NAMES.index(n)] for n in ("dynamic_pressure", "thrust", "control_moment")}
    assert got["dynamic_pressure"] == pytest.approx(qbar, rel=1e-12)
    assert got["thrust"] == pytest.approx(T, rel=1e-12)
    assert got["control_moment"] == pytest.approx(moment, rel=1e-9)
    assert abs(qbar - T) > 1e-3 * qbar  # a swap of the two would show
