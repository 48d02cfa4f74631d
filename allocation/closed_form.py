"""Closed-form elevator / thrust-vectoring allocation (paper eq. (35)) and the kappa filter (eqs. (36)-(37)).

Allocation
----------
The inner loop asks for the control moment Delta M = I_yy Delta M' (eq. (34)).  A share
kappa in [0, 1] goes to the nozzle and 1 - kappa to the elevator (eq. (35)):

    phi     = arcsin(kappa Delta M / (T l)),
    delta_e = 2 Delta M (1 - kappa) / (rho V^2 S c_bar c_e) = Delta M (1 - kappa) / (q_bar S c_bar c_e),

with q_bar = rho V^2 / 2 the dynamic pressure.  Eq. (35) says nothing about limits; here
both deflections are clipped to the actuator limits of :class:`~hsv_casadi.params.VehicleParams`
and every clipping is reported by a flag, so that a simulation can count saturated samples
instead of silently delivering less moment than commanded.

The allocator uses the *nominal* elevator coefficient c_e: the Table 1 multiplier on
C_M^delta_e is unknown to the controller.

Filters
-------
The kappa filter F_p(s) of eq. (36) and the reference filters of Section 4.1 share one
structure, a first-order lag in series with a second-order low-pass,

    F(s) = w1 / (s + w1) * w2^2 / (s^2 + 2 eps w2 s + w2^2),

realized by :func:`cascade_filter_state_space` and discretized exactly for piecewise-constant
inputs by :func:`zoh_discretize`.  :func:`simulate_zoh` runs the discrete recursion over a
whole input history at once (a log-depth prefix scan; no Python loop per time step).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from hsv_casadi.errors import InputRangeError
from hsv_casadi.l1 import discretize
from hsv_casadi.params import VehicleParams
from hsv_casadi.params import sourced as _f




# --------------------------------------------------------------------------------------
# Allocation, eq. (35)
# --------------------------------------------------------------------------------------

@lru_cache(maxsize=16)
def _mapped_allocation(params: VehicleParams, guards: "AllocationGuards", n: int) -> ca.Function:
    return closed_form_allocation_function(params, guards).map(n)


def delivered_moment(dynamic_pressure, thrust, delta_e, phi, params: VehicleParams):
    """Control moment q_bar S c_bar c_e delta_e + T l sin(phi) of eq. (2) with the nominal c_e, N m.

    Works on floats, NumPy arrays and CasADi expressions (the allocator's model of what it delivers).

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
    sin = ca.sin if isinstance(phi, (ca.SX, ca.MX, ca.DM)) else np.sin
    return (dynamic_pressure * params.reference_area * params.mean_chord * params.elevator_coefficient * delta_e
            + thrust * params.nozzle_arm * sin(phi))


@dataclass(frozen=True)
class AllocationGuards:
    """Numerical thresholds below which an effector is treated as having no authority.

    Both are far below any flight value (at the Mach 15 cruise point q_bar S c_bar c_e is
    about 3e7 N m/rad and T l about 5e6 N m), so they only catch T = 0 or q_bar = 0 exactly
    or to within rounding.
    """

    min_nozzle_authority: float = _f(1e-6, "N m", "numerical guard, not in the paper: T l at or below this -> nozzle gives no moment")
    min_elevator_effectiveness: float = _f(1e-6, "N m/rad", "numerical guard, not in the paper: q_bar S c_bar c_e at or below this -> elevator gives no moment")

    def __post_init__(self) -> None:
        for name in ("min_nozzle_authority", "min_elevator_effectiveness"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"allocation guard {name} must be a finite number > 0, got {v!r}")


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
    Tl = thrust * P.nozzle_arm
    has_nozzle = Tl > G.min_nozzle_authority
    sin_phi_raw = ca.if_else(has_nozzle, nozzle_share / ca.if_else(has_nozzle, Tl, 1.0), 0.0)
    phi_raw = ca.asin(ca.fmin(ca.fmax(sin_phi_raw, -1.0), 1.0))  # domain of arcsin
    phi = ca.fmin(ca.fmax(phi_raw, -P.nozzle_limit), P.nozzle_limit)
    sat_nozzle = ca.if_else(has_nozzle, ca.fabs(phi_raw) > P.nozzle_limit, ca.fabs(nozzle_share) > 0)

    effectiveness = qbar * P.reference_area * P.mean_chord * P.elevator_coefficient  # N m / rad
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


def _check_array(name: str, value, lo: float, hi: float, unit: str = "") -> np.ndarray:
    """Float array of ``value``; raise :class:`InputRangeError` naming ``name``, the first bad entry and ``[lo, hi]``."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputRangeError(f"{name} must be a number or an array of numbers, got {value!r}") from None
    u = f" {unit}" if unit else ""
    bad = np.flatnonzero(np.isnan(a))
    if bad.size:
        raise InputRangeError(f"{name} is NaN at flat index {bad[:10].tolist()}; valid range [{lo:g}, {hi:g}]{u}")
    bad = np.flatnonzero(~((a >= lo) & (a <= hi)))
    if bad.size:
        i = int(bad[0])
        raise InputRangeError(f"{name} = {a.flat[i]:g}{u} (flat index {i}, {bad.size} entries) is outside "
                              f"the valid range [{lo:g}, {hi:g}]{u}")
    return a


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


# --------------------------------------------------------------------------------------
# Third-order command filters: realization, exact ZOH, vectorized simulation
# --------------------------------------------------------------------------------------

def cascade_filter_state_space(omega_first: float, omega_second: float, damping: float):
    """Continuous realization of w1/(s+w1) * w2^2/(s^2 + 2 eps w2 s + w2^2) (form of eqs. (36), (38), (39)).

    States z = [z1, z2, z3]: z1 the first-order lag output, z2 the filter output, z3 = dz2/dt.

        z1' = -w1 z1 + w1 u,   z2' = z3,   z3' = w2^2 (z1 - z2) - 2 eps w2 z3,   y = z2.

    Parameters
    ----------
    omega_first, omega_second : float
        w1, w2 (rad/s), > 0.
    damping : float
        eps (-), > 0.

    Returns
    -------
    A (3, 3), B (3, 1), C (1, 3), D (1, 1) : ndarray
        DC gain -C A^-1 B + D = 1; C B = 0 and D = 0 (relative degree 3), so
        dy/dt = C A z exactly.
    """
    for name, v in (("omega_first", omega_first), ("omega_second", omega_second), ("damping", damping)):
        if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise InputRangeError(f"{name} must be a finite number > 0, got {v!r}")
    w1, w2, eps = float(omega_first), float(omega_second), float(damping)
    A = np.array([[-w1, 0.0, 0.0],
                  [0.0, 0.0, 1.0],
                  [w2**2, -w2**2, -2.0 * eps * w2]])
    B = np.array([[w1], [0.0], [0.0]])
    C = np.array([[0.0, 1.0, 0.0]])
    D = np.zeros((1, 1))
    return A, B, C, D


def check_dt(dt) -> float:
    """Return ``float(dt)`` or raise :class:`InputRangeError` unless 0 < dt < inf (s)."""
    try:
        v = float(dt)
    except (TypeError, ValueError):
        raise InputRangeError(f"dt must be a number of seconds, got {dt!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise InputRangeError(f"dt = {v:g} s is outside the valid range (0, inf) s")
    return v


def zoh_discretize(A: np.ndarray, B: np.ndarray, dt: float):
    """Exact zero-order-hold discretization (Ad, Bd) of x_dot = A x + B u: :func:`hsv_casadi.l1.discretize`."""
    dt = check_dt(dt)
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    Ad, Bd, _, _ = discretize(A, B, np.zeros((1, A.shape[0])), np.zeros((1, B.shape[1])), dt)
    return Ad, Bd


def simulate_zoh(Ad: np.ndarray, Bd: np.ndarray, u, z0) -> np.ndarray:
    """States z[0..n-1] of z[k+1] = Ad z[k] + Bd u[k], z[0] = z0, for a whole input history.

    Vectorized as a Hillis-Steele prefix scan: after the level with shift s, row k holds
    sum_{j<2s} Ad^j f[k-j], so ceil(log2 n) NumPy passes replace the n-step loop.  Every
    level multiplies by a power of the stable Ad, so rounding stays at a few ulp (unlike a
    transfer-function lfilter, whose coefficients lose ~6 digits when the poles are near
    z = 1 as they are here for small dt).

    Parameters
    ----------
    Ad (nx, nx), Bd (nx, nu) : array_like
    u : array_like, shape (n,) or (n, nu)
        Inputs held over each sample period; the last one does not affect z.
    z0 : array_like, shape (nx,)

    Returns
    -------
    ndarray, shape (n, nx)
    """
    Ad = np.atleast_2d(np.asarray(Ad, dtype=float))
    nx = Ad.shape[0]
    Bd = np.asarray(Bd, dtype=float).reshape(nx, -1)
    u = np.asarray(u, dtype=float)
    u = u.reshape(u.shape[0], -1) if u.ndim else u.reshape(1, 1)
    z0 = np.asarray(z0, dtype=float).reshape(nx)
    n = u.shape[0]
    z = np.empty((n, nx))
    z[0] = z0
    if n == 1:
        return z
    c = u[:-1] @ Bd.T  # c[k] = forcing that takes z[k] to z[k+1]
    c[0] += Ad @ z0  # fold the initial state into the first forcing: c[k] becomes z[k+1]
    P, s = Ad.copy(), 1
    while s < n - 1:
        c[s:] += c[:-s] @ P.T  # right side is evaluated from the old rows before the add
        P, s = P @ P, 2 * s
    z[1:] = c
    return z


# --------------------------------------------------------------------------------------
# kappa filter, eqs. (36)-(37)
# --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class KappaFilterSettings:
    """Constants of the kappa filter F_p(s), eq. (36).

    With damping >= 1 both factors of F_p have non-negative impulse responses, so the step
    response is monotone (no overshoot) and the output is a weighted average of past inputs
    (weights >= 0 summing to 1): from a steady state in [0, 1] and for any command in [0, 1]
    the filtered kappa stays in [0, 1].  The ZOH discretization inherits this (its pulse
    response is the difference of consecutive samples of the monotone step response).  The
    step function clips to [0, 1] anyway, against rounding and damping < 1.
    """

    omega_first: float = _f(1.0, "rad/s", "eq. (37): omega_p1 = 1")
    omega_second: float = _f(0.2, "rad/s", "eq. (37): omega_p2 = 0.2")
    damping: float = _f(1.0, "-", "eq. (37): epsilon_p = 1 (critically damped)")

    def __post_init__(self) -> None:
        cascade_filter_state_space(self.omega_first, self.omega_second, self.damping)  # validates


def kappa_filter_state_space(settings: KappaFilterSettings = KappaFilterSettings()):
    """Continuous (A, B, C, D) of F_p(s), eq. (36); 3 states, DC gain 1 (see :func:`cascade_filter_state_space`).

    Parameters
    ----------
    settings : KappaFilterSettings
        omega_p1, omega_p2, epsilon_p of eq. (37).
    """
    return cascade_filter_state_space(settings.omega_first, settings.omega_second, settings.damping)


def kappa_filter_steady_state(kappa: float) -> np.ndarray:
    """Filter state in equilibrium at ``kappa`` (in [0, 1]): [kappa, kappa, 0]."""
    k = _check_array("kappa", kappa, 0.0, 1.0)
    if k.ndim:
        raise InputRangeError(f"kappa must be a scalar here, got shape {k.shape}")
    return np.array([float(k), float(k), 0.0])  # exact; solving A z + B u = 0 would round


def kappa_filter_step_function(dt: float, settings: KappaFilterSettings = KappaFilterSettings()) -> ca.Function:
    """CasADi Function of one exact-ZOH step of F_p(s), eqs. (36)-(37).  Built once per ``(dt, settings)``.

    Parameters
    ----------
    dt : float
        Sample period, s, > 0.
    settings : KappaFilterSettings

    Returns
    -------
    casadi.Function
        ``kappa_filter_step(z[3], kappa_cmd) -> (z_next[3], kappa_filtered)`` with
        z_next = Ad z + Bd kappa_cmd and kappa_filtered = clip(C z, 0, 1), the filter output at
        the current sample (it does not depend on kappa_cmd because F_p is strictly proper).
    """
    return _kappa_filter_step_function(check_dt(dt), settings)


@lru_cache(maxsize=32)
def _kappa_filter_step_function(dt: float, settings: KappaFilterSettings) -> ca.Function:
    A, B, C, _ = kappa_filter_state_space(settings)
    Ad, Bd = zoh_discretize(A, B, dt)
    z = ca.SX.sym("z", 3)
    u = ca.SX.sym("kappa_cmd")
    z_next = ca.mtimes(ca.DM(Ad), z) + ca.DM(Bd) * u
    y = ca.mtimes(ca.DM(C), z)
    return ca.Function("kappa_filter_step", [z, u], [z_next, ca.fmin(ca.fmax(y, 0.0), 1.0)],
                       ["z", "kappa_cmd"], ["z_next", "kappa_filtered"])


def filter_kappa(kappa_cmd, dt: float, kappa0: float | None = None,
                 settings: KappaFilterSettings = KappaFilterSettings()) -> np.ndarray:
    """Filtered kappa for a whole command history (vectorized; same recursion as the step function).

    Parameters
    ----------
    kappa_cmd : array_like, shape (n,)
        Commanded kappa at t_k = k dt, each in [0, 1].
    dt : float
        Sample period, s.
    kappa0 : float, optional
        Initial steady value of the filter; default ``kappa_cmd[0]``.
    settings : KappaFilterSettings

    Returns
    -------
    ndarray, shape (n,)
        clip(C z_k, 0, 1).
    """
    u = _check_array("kappa_cmd", kappa_cmd, 0.0, 1.0)
    if u.ndim != 1 or u.size == 0:
        raise InputRangeError(f"kappa_cmd must be a non-empty 1-D array, got shape {u.shape}")
    A, B, C, _ = kappa_filter_state_space(settings)
    Ad, Bd = zoh_discretize(A, B, dt)
    k0 = float(u[0] if kappa0 is None else _check_array("kappa0", kappa0, 0.0, 1.0))
    # Deviation from the initial equilibrium [k0, k0, 0] (exact before the first change).
    return np.clip(k0 + simulate_zoh(Ad, Bd, u - k0, np.zeros(3)) @ C[0], 0.0, 1.0)
