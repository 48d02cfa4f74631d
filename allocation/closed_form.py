"""Closed-form elevator / thrust-vectoring allocation, paper eq. (35), clipped to the deflection limits.

Allocation
----------
The inner loop asks for the control moment Delta M = I_yy Delta M' (eq. (34)).  A share
kappa in [0, 1] goes to the nozzle and 1 - kappa to the elevator (eq. (35)):

    phi     = arcsin(kappa Delta M / (T l)),
    delta_e = 2 Delta M (1 - kappa) / (rho V^2 S c_bar c_e) = Delta M (1 - kappa) / (q_bar S c_bar c_e),

with q_bar = rho V^2 / 2 the dynamic pressure.  Eq. (35) says nothing about limits; here
both deflections are clipped to the actuator limits of :class:`~hsv_casadi.core.params.VehicleParams`
and every clipping is reported by a flag, so that a simulation can count saturated samples
instead of silently delivering less moment than commanded.

The allocator uses the *nominal* elevator coefficient c_e: the Table 1 multiplier on
C_M^delta_e is unknown to the controller.

The kappa filter (36)-(37) is in :mod:`hsv_casadi.control.kappa_filter`; the generic third-order
filter tools in :mod:`hsv_casadi.core.lti`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from hsv_casadi.core.effectiveness import delivered_moment, elevator_effectiveness, nozzle_authority
from hsv_casadi.core.errors import InputRangeError
from hsv_casadi.core.params import VehicleParams
from hsv_casadi.core.params import sourced as _f
from hsv_casadi.core.validation import POSITIVE, check_fields
from hsv_casadi.core.validation import check_array as _check_array




# --------------------------------------------------------------------------------------
# Allocation, eq. (35)
# --------------------------------------------------------------------------------------

@lru_cache(maxsize=16)
def _mapped_allocation(params: VehicleParams, guards: "AllocationGuards", n: int) -> ca.Function:
    return closed_form_allocation_function(params, guards).map(n)


@dataclass(frozen=True)
class AllocationGuards:
    """Numerical thresholds below which an effector is treated as having no authority.

    Both are far below any flight value (at the Mach 15 cruise point q_bar S c_bar c_e is
    about 3e7 N m/rad and T l about 5e6 N m), so they only catch T = 0 or q_bar = 0 exactly
    or to within rounding.
    """

    min_nozzle_authority: float = _f(1e-6, "N m", "numerical guard, not in the paper: T l at or below this -> nozzle gives no moment", POSITIVE)
    min_elevator_effectiveness: float = _f(1e-6, "N m/rad", "numerical guard, not in the paper: q_bar S c_bar c_e at or below this -> elevator gives no moment", POSITIVE)

    def __post_init__(self) -> None:
        check_fields(self, "allocation guard")


def closed_form_allocation_function(params: VehicleParams = VehicleParams(),
                                    guards: AllocationGuards = AllocationGuards()) -> ca.Function:
    """CasADi Function of the clipped closed-form allocation, eq. (35).  Built once per argument pair.

    Parameters
    ----------
    params : VehicleParams
        Supplies S, c_bar, c_e (nominal), l and the deflection limits.
    guards : AllocationGuards
        Authority thresholds that replace the divisions of eq. (35) when T l or q_bar S c_bar c_e vanish.

    Returns
    -------
    casadi.Function
        ``closed_form_allocation(delta_M, kappa, dynamic_pressure, thrust)
        -> (delta_e, phi, delta_e_unclipped, sin_phi_unclipped, saturated_elevator, saturated_nozzle)``

        * inputs: Delta M (N m), kappa (-), q_bar (Pa), T (N); scalars (call with 1 x n rows to map);
        * ``delta_e``, ``phi`` (rad): eq. (35) clipped to +-``elevator_limit`` / +-``nozzle_limit``;
        * ``delta_e_unclipped`` (rad): Delta M (1 - kappa) / (q_bar S c_bar c_e);
        * ``sin_phi_unclipped`` (-): the arcsin argument kappa Delta M / (T l) before clipping to [-1, 1];
        * ``saturated_elevator``, ``saturated_nozzle``: 1.0 if the delivered deflection differs from
          eq. (35), else 0.0.  |sin_phi_unclipped| > 1 (no arcsin solution) always sets
          ``saturated_nozzle`` because ``nozzle_limit`` < pi/2.

    Notes
    -----
    * kappa is not checked or clipped here (generated C cannot raise): feed the output of the
      kappa filter, which is clipped to [0, 1], or use :func:`allocate`, which validates.
    * Zero authority (T l <= ``min_nozzle_authority``, e.g. engine off): any phi gives zero moment,
      so phi = 0 and ``sin_phi_unclipped`` = 0 are returned -- no pointless deflection, no division
      by zero -- and ``saturated_nozzle`` = 1 whenever the nozzle share kappa Delta M is nonzero.
      The same rule applies to the elevator when q_bar S c_bar c_e <= ``min_elevator_effectiveness``.
      This makes phi jump from +-nozzle_limit (T -> 0+) to 0 (T = 0); the flag marks both.
    * Negative T or q_bar count as zero authority (they are unphysical; :func:`allocate` rejects them).
    """
    # Positional call into the cache: lru_cache keys f(a) and f(a, default) differently.
    return _closed_form_allocation_function(params, guards)


@lru_cache(maxsize=32)
def _closed_form_allocation_function(params: VehicleParams, guards: AllocationGuards) -> ca.Function:
    dM, kappa, qbar, thrust = (ca.SX.sym(n) for n in ("delta_M", "kappa", "dynamic_pressure", "thrust"))
    P, G = params, guards

    nozzle_share = kappa * dM
    elevator_share = (1 - kappa) * dM

    # Safe denominators: if_else evaluates both branches, so the unused one must stay finite.
    Tl = nozzle_authority(thrust, P)
    has_nozzle = Tl > G.min_nozzle_authority
    sin_phi_raw = ca.if_else(has_nozzle, nozzle_share / ca.if_else(has_nozzle, Tl, 1.0), 0.0)
    phi_raw = ca.asin(ca.fmin(ca.fmax(sin_phi_raw, -1.0), 1.0))  # domain of arcsin
    phi = ca.fmin(ca.fmax(phi_raw, -P.nozzle_limit), P.nozzle_limit)
    sat_nozzle = ca.if_else(has_nozzle, ca.fabs(phi_raw) > P.nozzle_limit, ca.fabs(nozzle_share) > 0)

    effectiveness = elevator_effectiveness(qbar, P)  # N m / rad
    has_elevator = effectiveness > G.min_elevator_effectiveness
    de_raw = ca.if_else(has_elevator, elevator_share / ca.if_else(has_elevator, effectiveness, 1.0), 0.0)
    de = ca.fmin(ca.fmax(de_raw, -P.elevator_limit), P.elevator_limit)
    sat_elevator = ca.if_else(has_elevator, ca.fabs(de_raw) > P.elevator_limit, ca.fabs(elevator_share) > 0)

    return ca.Function(
        "closed_form_allocation", [dM, kappa, qbar, thrust],
        [de, phi, de_raw, sin_phi_raw, ca.if_else(sat_elevator, 1.0, 0.0), ca.if_else(sat_nozzle, 1.0, 0.0)],
        ["delta_M", "kappa", "dynamic_pressure", "thrust"],
        ["delta_e", "phi", "delta_e_unclipped", "sin_phi_unclipped", "saturated_elevator", "saturated_nozzle"])


@dataclass(frozen=True, eq=False)
class AllocationResult:
    """Output of :func:`allocate`; every array has the broadcast shape of the inputs.

    Attributes
    ----------
    delta_e, phi : ndarray
        Delivered (clipped) elevator and nozzle deflections, rad.
    delta_e_unclipped, sin_phi_unclipped : ndarray
        Eq. (35) before clipping (rad, -).
    saturated_elevator, saturated_nozzle : ndarray of bool
        True where the delivered deflection differs from eq. (35).
    nozzle_authority_exceeded : ndarray of bool
        True where |kappa Delta M / (T l)| > 1, i.e. eq. (35) has no solution for phi.
    achieved_moment : ndarray
        q_bar S c_bar c_e delta_e + T l sin(phi), N m (eq. (2) with the nominal c_e); equals
        Delta M wherever neither flag is set.
    """

    delta_e: np.ndarray
    phi: np.ndarray
    delta_e_unclipped: np.ndarray
    sin_phi_unclipped: np.ndarray
    saturated_elevator: np.ndarray
    saturated_nozzle: np.ndarray
    nozzle_authority_exceeded: np.ndarray
    achieved_moment: np.ndarray

    @property
    def saturated(self) -> np.ndarray:
        """True where either effector saturated."""
        return self.saturated_elevator | self.saturated_nozzle


def allocate(delta_M, kappa, dynamic_pressure, thrust, params: VehicleParams = VehicleParams(),
             guards: AllocationGuards = AllocationGuards()) -> AllocationResult:
    """Evaluate the clipped allocation of eq. (35) on NumPy arrays (broadcast together).

    Parameters
    ----------
    delta_M : array_like
        Commanded control moment Delta M = I_yy Delta M' (eq. (34)), N m, finite.
    kappa : array_like
        Nozzle share of Delta M, in [0, 1] (eq. (35)).
    dynamic_pressure : array_like
        q_bar = rho V^2 / 2, Pa, finite and >= 0.
    thrust : array_like
        T, N, finite and >= 0.
    params, guards :
        As for :func:`closed_form_allocation_function`.

    Returns
    -------
    AllocationResult

    Raises
    ------
    InputRangeError
        If any argument is NaN or outside its range (the message names the argument), or the
        arguments do not broadcast.
    """
    dM = _check_array("delta_M", delta_M, -math.inf, math.inf, "N m")
    if np.isinf(dM).any():
        raise InputRangeError("delta_M must be finite; valid range (-inf, inf) N m")
    k = _check_array("kappa", kappa, 0.0, 1.0)
    qbar = _check_array("dynamic_pressure", dynamic_pressure, 0.0, math.inf, "Pa")
    T = _check_array("thrust", thrust, 0.0, math.inf, "N")
    for name, a in (("dynamic_pressure", qbar), ("thrust", T)):
        if np.isinf(a).any():
            raise InputRangeError(f"{name} must be finite; valid range [0, inf)")
    try:
        dM, k, qbar, T = np.broadcast_arrays(dM, k, qbar, T)
    except ValueError as e:
        raise InputRangeError(f"delta_M, kappa, dynamic_pressure and thrust do not broadcast: {e}") from None
    shape = dM.shape
    if dM.size == 0:
        empty = np.zeros(shape)
        no = np.zeros(shape, dtype=bool)
        return AllocationResult(empty, empty, empty, empty, no, no, no, empty)

    # An explicit map is ~10x faster than CasADi's implicit column-by-column evaluation of 1 x n rows.
    rows = [a.reshape(1, -1) for a in (dM, k, qbar, T)]
    f = _mapped_allocation(params, guards, dM.size)
    de, phi, de_raw, s_raw, sat_e, sat_n = (np.asarray(o).reshape(shape) for o in f(*rows))
    achieved = delivered_moment(qbar, T, de, phi, params)
    return AllocationResult(de, phi, de_raw, s_raw, sat_e > 0.5, sat_n > 0.5, np.abs(s_raw) > 1.0,
                            np.asarray(achieved, dtype=float))
