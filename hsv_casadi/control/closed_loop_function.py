"""One period of the sampled-data closed loop as one CasADi Function: the controller step and the plant's RK4.

The reference the compiled flight (``sims.bookkeeping``, ``sims.driver``), the closed-loop FMU and
the Python references are checked against; here, below the simulations, so that the exports need
not import them.
"""
from __future__ import annotations

from functools import lru_cache

import casadi as ca

from hsv_casadi.core.model import NX, vehicle_model
from hsv_casadi.core.plant_step import plant_step_function
from hsv_casadi.core.uncertain import PAPER_PARAMETERS, check_parameter_set

from .controller import Controller

#: The exogenous inputs of a step before the multipliers: velocity, flight-path and kappa commands.
COMMAND_NAMES: tuple[str, ...] = ("V_c", "gamma_c", "kappa_c")
#: Outputs of the forces Function logged at each step (after u and the controller's aux), in order.
LOGGED_FORCES: tuple[str, ...] = ("dynamic_pressure", "thrust", "control_moment")


def exogenous_names(parameters: tuple = PAPER_PARAMETERS) -> tuple[str, ...]:
    """``w`` of one step: the commands, then one multiplier per name of the parameter set, in its order."""
    return COMMAND_NAMES + check_parameter_set(parameters)


def logged_forces(model, x, u, p) -> list:
    """:data:`LOGGED_FORCES` of ``model`` at (x, u, p), by the forces Function's output names."""
    forces = model.forces(x=x, u=u, p=p)
    return [forces[n] for n in LOGGED_FORCES]


def closed_loop_function(controller: Controller, substeps: int = 1, parameters: tuple = PAPER_PARAMETERS) -> ca.Function:
    """``(X = [x; c], w = [V_c, gamma_c, kappa_c, p]) -> (X_next, out)`` for one controller period.

    ``p`` holds the multipliers of the parameter set ``parameters`` (default: the paper's five).
    """
    return _closed_loop_function(controller, substeps, check_parameter_set(parameters))


@lru_cache(maxsize=16)
def _closed_loop_function(controller: Controller, substeps: int, parameters: tuple) -> ca.Function:
    dt = controller.settings.dt
    nc = controller.n_state
    X = ca.SX.sym("X", NX + nc)
    w = ca.SX.sym("w", len(exogenous_names(parameters)))
    x, c = X[:NX], X[NX:]
    p = w[3:]
    c_next, u, aux = controller.step(c, x, w[0], w[1], w[2])
    plant = plant_step_function(controller.params, controller.aero, dt, substeps, parameters)
    x_next = plant(x, u, p)
    model = vehicle_model(controller.params, controller.aero, parameters)
    out = ca.vertcat(u, aux, *logged_forces(model, x, u, p))
    return ca.Function("hsv_closed_loop_step", [X, w], [ca.vertcat(x_next, c_next), out], ["X", "w"],
                       ["X_next", "out"])
