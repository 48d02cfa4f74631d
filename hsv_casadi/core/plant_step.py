"""The plant over one controller period: classical RK4 of eqs. (1), (4) with the input and multipliers held."""
from __future__ import annotations

from functools import lru_cache

import casadi as ca

from .model import NU, NX, vehicle_model
from .uncertain import PAPER_PARAMETERS, check_parameter_set


def plant_step_function(params, aero, dt: float, substeps: int = 1, parameters: tuple = PAPER_PARAMETERS) -> ca.Function:
    """``(x, u, p) -> x_next``: RK4 over ``dt`` (``substeps`` steps) with ``u`` and ``p`` held.

    ``p`` holds the multipliers of the parameter set ``parameters`` (default: the paper's five).
    """
    return _plant_step_function(params, aero, dt, substeps, check_parameter_set(parameters))


@lru_cache(maxsize=16)
def _plant_step_function(params, aero, dt: float, substeps: int, parameters: tuple) -> ca.Function:
    if not (isinstance(substeps, int) and substeps >= 1):
        raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
    model = vehicle_model(params, aero, parameters)
    x, u, p = ca.SX.sym("x", NX), ca.SX.sym("u", NU), ca.SX.sym("p", model.n_parameters)
    h = dt / substeps
    xk = x
    for _ in range(substeps):
        k1 = model.dynamics(xk, u, p)
        k2 = model.dynamics(xk + h / 2 * k1, u, p)
        k3 = model.dynamics(xk + h / 2 * k2, u, p)
        k4 = model.dynamics(xk + h * k3, u, p)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("hsv_plant_rk4", [x, u, p], [xk], ["x", "u", "p"], ["x_next"])
