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
