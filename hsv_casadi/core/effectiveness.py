"""The effectiveness model: dynamic pressure, thrust and the control moment of each effector (eqs. (2)-(5)).

One model of "how much moment does a deflection give" for everything that needs it: the trim
initial guess, the controllers' allocation input (the paper: the allocation "uses system state V,
control signal beta_c and Delta M'"), the baseline, the closed form (35), the QP and the
allocation study.  It lives in the model core (not in :mod:`allocation`) because trim, which sits
below allocation, uses it too.  It is the *nominal* model: the Table 1 multipliers are unknown to
the controller.

Every function works on floats, NumPy arrays and CasADi expressions.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .params import AeroCoefficients, VehicleParams

_SYMBOLIC = (ca.SX, ca.MX, ca.DM)


def _is_symbolic(*values) -> bool:
    return any(isinstance(v, _SYMBOLIC) for v in values)


def air_density(h, params: VehicleParams):
    """rho(h) = rho_0 exp(-h / H), kg/m^3, eq. (3); ``h`` in m."""
    exp = ca.exp if _is_symbolic(h) else np.exp
    return params.sea_level_density * exp(-h / params.density_scale_height)


def dynamic_pressure(V, h, params: VehicleParams):
    """q_bar = rho(h) V^2 / 2, Pa; ``V`` in m/s, ``h`` in m."""
    return 0.5 * air_density(h, params) * V**2


def thrust_coefficient(beta, aero: AeroCoefficients):
    """Two-branch thrust-coefficient fit of eq. (5); continuous at beta = 1."""
    if _is_symbolic(beta):
        return ca.if_else(beta < 1, aero.thrust_lean_slope * beta, aero.thrust_rich_offset + aero.thrust_rich_slope * beta)
    return np.where(beta < 1, aero.thrust_lean_slope * beta, aero.thrust_rich_offset + aero.thrust_rich_slope * beta)


def thrust_coefficient_slope(beta, aero: AeroCoefficients):
    """dC_T/dbeta of the fit of eq. (5) (the rich branch at beta = 1 exactly, like the fit itself)."""
    if _is_symbolic(beta):
        return ca.if_else(beta < 1, aero.thrust_lean_slope, aero.thrust_rich_slope)
    return np.where(beta < 1, aero.thrust_lean_slope, aero.thrust_rich_slope)


def thrust(dynamic_pressure, beta, params: VehicleParams, aero: AeroCoefficients):
    """T = q_bar S C_T(beta), N, eq. (2)."""
    return dynamic_pressure * params.reference_area * thrust_coefficient(beta, aero)


def elevator_effectiveness(dynamic_pressure, params: VehicleParams):
    """E = q_bar S c_bar c_e, N m/rad: moment per radian of elevator (eq. (2), nominal c_e)."""
    return dynamic_pressure * params.reference_area * params.mean_chord * params.elevator_coefficient


def nozzle_authority(thrust, params: VehicleParams):
    """T l, N m: moment per unit sin(phi) of the nozzle (eq. (2))."""
    return thrust * params.nozzle_arm


def delivered_moment(dynamic_pressure, thrust, delta_e, phi, params: VehicleParams):
    """Control moment E delta_e + T l sin(phi) of eq. (2) with the nominal c_e, N m.

    Parameters
    ----------
    dynamic_pressure : float, array or casadi expression
        q_bar, Pa.
    thrust : float, array or casadi expression
        T, N.
    delta_e, phi : float, array or casadi expression
        Elevator and nozzle deflections, rad.
    params : VehicleParams
        S, c_bar, c_e and l.
    """
    sin = ca.sin if _is_symbolic(phi) else np.sin
    return (elevator_effectiveness(dynamic_pressure, params) * delta_e
            + nozzle_authority(thrust, params) * sin(phi))
