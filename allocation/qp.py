"""Rate- and position-limited elevator / nozzle allocation as a 2-variable QP (OSQP and exact).

Why a QP
--------
The closed form of eq. (35) (:mod:`allocation.closed_form`) splits Delta M between the
elevator (share 1 - kappa) and the nozzle (share kappa) and clips each deflection on its own.
When one effector saturates, its missing moment is lost although the other one may have
authority left.  The QP below gives that moment to the other effector, respects actuator rate
limits as well as position limits, and reproduces eq. (35) exactly whenever nothing binds.

Formulation
-----------
Variables v = [delta_e, s] with s = sin(phi), so that the moment of eq. (2) (nominal c_e, the
controller does not know the Table 1 multiplier) is linear in v:

    M(v) = E delta_e + B s,     E = q_bar S c_bar c_e  (N m/rad),   B = T l  (N m).

Box (position and rate limits; phi in [-phi_max, phi_max] within (-pi/2, pi/2), where sin is
increasing, so the phi box maps exactly onto an s box):

    delta_e in [max(-de_max, de_prev - rate_e dt),  min(de_max, de_prev + rate_e dt)]
    s       in [sin(max(-phi_max, phi_prev - rate_phi dt)),  sin(min(phi_max, phi_prev + rate_phi dt))]

Previous deflection outside the position limits (possible after a limit change, e.g. a
thermally reduced elevator limit): the rate box and the position box are intersected; if the
intersection is empty the command is the position limit nearest the previous value.  Each
rate bound is clipped into the position box, which does exactly that.  Position limits win
over rate limits because a command beyond a position limit is never allowed; the actuator's
own rate limit then takes it there over the next steps.

Objective (w_M = ``moment_weight``, w_p = ``preference_weight``):

    J(v) = w_M ((E delta_e + B s - Delta M) / M_ref)^2
           + w_p (((delta_e - delta_e*) / de_max)^2 + ((s - s*) / sin(phi_max))^2),

    delta_e* = (1 - kappa) Delta M / E,   s* = kappa Delta M / B      (eq. (35) before clipping),
    M_ref = E de_max + B sin(phi_max)                                   (moment scaling).

The preferred point satisfies M(v*) = Delta M, so it is the unconstrained minimizer: whenever
it lies inside the box the QP returns it, i.e. eq. (35) (phi = arcsin s*) exactly.  The
preference terms are normalised by the (effective) position limits, so "one full range" of
either effector costs the same, and they keep J strictly convex even with zero authority.

Weights: weighted least squares gives priority to the moment only approximately.  With one
variable on a bound and the other free, the moment falls short by

    |M - Delta M| = (w_p / w_M) (M_ref / A)^2 |A (x - x*)| / x_max          (A x_max: the free
    effector's authority at its limit, x - x* its deviation from the preferred value),

i.e. a relative shortfall of about (w_p / w_M) (M_ref / A)^2 times the share moved onto it.
Default w_M / w_p = 1e6: at cruise this is up to ~1.5e-6 of Delta M (nozzle compensating a 1 deg
elevator) or ~1e-5 (nozzle compensating a saturated 20 deg elevator) -- far below the +-7.5 %
uncertainty of c_e; a ratio of 1e4 would give 1e-4..1e-3.  Larger ratios make the Hessian
(condition ~ w_M / w_p) too ill-conditioned for OSQP: during development, at 1e7 OSQP began to
stop with a wrong active set (errors up to 1e-3 rad) on a few of 10^4 random problems, at 1e6
none did (eps 1e-9).  The exact solvers have no such limit.

Zero authority (E or B at or below the :class:`~allocation.closed_form.AllocationGuards`
thresholds, e.g. q_bar = 0 or engine off): that effector gives no moment in the model and its
preferred value is 0 (no pointless deflection, no division by zero); the QP then shifts the whole
demand to the other effector.  With both at zero authority M_ref = 1 N m is used (J is then
independent of the moment term) and the command is the point of the box nearest 0.

Saturation flags: a flag is 1 when that variable sits on a bound of the box and that bound
binds, i.e. holding the other variable fixed the minimizer of J lies beyond the bound by more
than 1e-9 of the position limit (positive Lagrange multiplier).  This covers the preferred value
delta_e* or s* lying beyond the bound, and also a variable pushed to its bound while compensating
for the other one; a variable that compensates without reaching its bound is not flagged.

Solvers
-------
* :class:`allocation.osqp_allocator.QPAllocator`: OSQP, one problem set up once (A = I_2, P upper-triangular dense
  2 x 2), each call only ``update`` + warm-started ``solve``.  A non-"solved" status gives the
  safe command (clipped eq. (35), then clipped to the rate box) and counts a fallback.  A
  "solved" answer is snapped to its bounds (within 1e-9 of the limit), polished on that active set
  in closed form and accepted only if it passes the KKT check (free variables inside the box, held
  ones with no descent into it); otherwise the exact active-set solution below is returned and
  counted (``repair_count``).  Why: OSQP's own polish is skipped with no active bound, may fail,
  and may start from a wrong active set -- one warm-started allocator over 3 x 10^4 random
  problems returned "solved" answers up to 3.8e-7 rad (5.6e-5 rad with a 5 deg elevator limit)
  from the exact solution without the check.  With it, on 3 x 10^4 problems of one warm-started
  allocator (flight values and zero authorities, thrust down to 1e3 N, previous deflections up to
  twice the limits) OSQP reached ``max_iter`` on 1 (fallback), 1 answer was repaired, and all
  non-fallback answers agree with the exact solution to <= 1e-9 rad (measured 2e-11;
  ``tests/test_allocation_qp.py``).
* :func:`exact_allocation` (NumPy, vectorized) and :func:`exact_allocation_function` (CasADi
  SX, code-generatable): the same QP solved exactly by enumerating active sets (unconstrained
  minimizer if inside; else the 4 edge minimizers, corners included, selected by the KKT sign
  condition).  The compiled Function is what a closed loop embeds (an OSQP solve from Python
  costs tens of microseconds).

All three share the problem data code below (box, preferred split, scaling), written once for
NumPy, CasADi and plain floats.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from types import SimpleNamespace
from typing import NamedTuple, Optional

import casadi as ca
import numpy as np

from hsv_casadi.core.errors import InputRangeError
from hsv_casadi.core.params import VehicleParams
from hsv_casadi.core.params import sourced as _f
from hsv_casadi.core.units import DEG
from hsv_casadi.core.validation import POSITIVE, Interval, check_fields
from hsv_casadi.core.validation import check_array as _check_array

RATE = Interval(0.0, math.inf, "(]")  # rad/s; math.inf disables the rate limit

from .closed_form import AllocationGuards

__all__ = ["QPAllocatorSettings", "ExactAllocationResult", "exact_allocation", "exact_allocation_function"]




@dataclass(frozen=True)
class QPAllocatorSettings:
    """Limits, weights and OSQP settings of the QP allocation (see the module docstring).

    ``elevator_limit`` / ``nozzle_limit`` default to ``None``: the limits of
    :class:`~hsv_casadi.core.params.VehicleParams`.  A value may only tighten those limits (e.g. a
    thermally reduced elevator limit); raise the vehicle limit to widen them.
    """

    elevator_rate_limit: float = _f(60.0 * DEG, "rad/s", "assumption: 60 deg/s, no value in the paper or [WS2000]; set the real actuator's rate. math.inf disables", RATE)
    nozzle_rate_limit: float = _f(40.0 * DEG, "rad/s", "assumption: 40 deg/s, no value in the paper; set the real actuator's rate. math.inf disables", RATE)
    elevator_limit: Optional[float] = _f(None, "rad", "None -> VehicleParams.elevator_limit; a smaller value models e.g. a thermally reduced limit")
    nozzle_limit: Optional[float] = _f(None, "rad", "None -> VehicleParams.nozzle_limit")
    moment_weight: float = _f(1e6, "-", "design choice: w_M / w_p = 1e6 keeps the moment shortfall ~1e-6..1e-5 of Delta M and the Hessian solvable by OSQP (module docstring)", POSITIVE)
    preference_weight: float = _f(1.0, "-", "design choice: only the ratio to moment_weight matters", POSITIVE)
    eps_abs: float = _f(1e-9, "-", "OSQP absolute tolerance; tight so that the active set is found before polishing", POSITIVE)
    eps_rel: float = _f(1e-9, "-", "OSQP relative tolerance", POSITIVE)
    max_iter: int = _f(10_000, "-", "OSQP iteration limit; reaching it gives the fallback command")
    polish: bool = _f(True, "-", "OSQP solution polishing: exact solution once the active set is known")
    scaled_termination: bool = _f(True, "-", "OSQP checks eps on the equilibrated problem: with unscaled checks the residual of the stiff (moment) direction sets the tolerance of the other variable, which stopped OSQP 1e-4 rad off with a 1 deg elevator limit and T = 0")
    suppress_solver_output: bool = _f(True, "-", "swallow what OSQP prints during solve ('Polishing not needed' even with verbose=False, osqp issue 785)")
    guards: AllocationGuards = _f(AllocationGuards(), "-", "zero-authority thresholds shared with allocation.closed_form")

    def __post_init__(self) -> None:
        check_fields(self, "QP allocator setting")  # rates (inf allowed), weights, tolerances
        for name in ("elevator_limit", "nozzle_limit"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < math.pi / 2):
                raise InputRangeError(f"QP allocator setting {name} must be None or in (0, pi/2) rad, got {v!r}")
        if isinstance(self.max_iter, bool) or not isinstance(self.max_iter, int) or self.max_iter < 1:
            raise InputRangeError(f"QP allocator setting max_iter must be an integer >= 1, got {self.max_iter!r}")
        for name in ("polish", "scaled_termination", "suppress_solver_output"):
            if not isinstance(getattr(self, name), bool):
                raise InputRangeError(f"QP allocator setting {name} must be True or False, got {getattr(self, name)!r}")
        if not isinstance(self.guards, AllocationGuards):
            raise InputRangeError(f"QP allocator setting guards must be an AllocationGuards, got {self.guards!r}")


# --------------------------------------------------------------------------------------
# Problem data, written once for NumPy arrays, CasADi SX and Python floats
# --------------------------------------------------------------------------------------

_NP = SimpleNamespace(where=np.where, fmin=np.minimum, fmax=np.maximum, sin=np.sin, asin=np.arcsin,
                      and_=np.logical_and, or_=np.logical_or)
_CA = SimpleNamespace(where=ca.if_else, fmin=ca.fmin, fmax=ca.fmax, sin=ca.sin, asin=ca.asin,
                      and_=ca.logic_and, or_=ca.logic_or)
_PY = SimpleNamespace(where=lambda c, a, b: a if c else b, fmin=min, fmax=max, sin=math.sin, asin=math.asin,
                      and_=lambda a, b: a and b, or_=lambda a, b: a or b)

#: "On a bound" and "beyond a bound" tolerance, as a fraction of the position limit.
_BOUND_TOL = 1e-9


class _Constants(NamedTuple):
    """Per-(params, settings) constants; hashable (lru_cache keys)."""

    effectiveness_per_qbar: float  # S c_bar c_e, m^3/rad
    nozzle_arm: float
    de_max: float
    phi_max: float
    s_max: float
    rate_e: float
    rate_phi: float
    wm: float
    w1: float  # w_p / de_max^2
    w2: float  # w_p / sin(phi_max)^2
    guard_e: float
    guard_n: float


def _constants(params: VehicleParams, settings: QPAllocatorSettings) -> _Constants:
    if not isinstance(params, VehicleParams):
        raise TypeError(f"params must be a VehicleParams, got {type(params).__name__}")
    if not isinstance(settings, QPAllocatorSettings):
        raise TypeError(f"settings must be a QPAllocatorSettings, got {type(settings).__name__}")
    limits = []
    for name in ("elevator_limit", "nozzle_limit"):
        vehicle, override = getattr(params, name), getattr(settings, name)
        if override is not None and override > vehicle:
            raise InputRangeError(f"settings.{name} = {override:g} rad exceeds VehicleParams.{name} = {vehicle:g} rad; "
                             f"valid range (0, {vehicle:g}] rad (an override can only tighten the vehicle limit)")
        limits.append(vehicle if override is None else float(override))
    de_max, phi_max = limits
    s_max = math.sin(phi_max)
    wp = float(settings.preference_weight)
    return _Constants(params.reference_area * params.mean_chord * params.elevator_coefficient, params.nozzle_arm,
                      de_max, phi_max, s_max, float(settings.elevator_rate_limit), float(settings.nozzle_rate_limit),
                      float(settings.moment_weight), wp / de_max**2, wp / s_max**2,
                      settings.guards.min_elevator_effectiveness, settings.guards.min_nozzle_authority)


class _Problem(NamedTuple):
    """One QP instance in physical variables (delta_e, s); fields are floats, arrays or SX alike."""

    E: object  # elevator effectiveness used by the QP (0 below the guard), N m/rad
    B: object  # nozzle authority T l used by the QP (0 below the guard), N m
    m_ref: object
    c1: object  # E / M_ref
    c2: object  # B / M_ref
    m: object  # Delta M / M_ref
    de_star: object
    s_star: object
    de_lo: object
    de_hi: object
    phi_lo: object
    phi_hi: object
    s_lo: object
    s_hi: object


def _rate_box(ops, prev, rate: float, dt, limit: float):
    """[lo, hi] = position box intersected with the rate box; empty -> the position limit nearest ``prev``."""
    if math.isinf(rate):  # a build-time constant, not a value of the inputs: no rate limit
        return -limit, limit
    # Clipping each rate bound into [-limit, limit] handles the empty intersection too.
    lo = ops.fmin(ops.fmax(-limit, prev - rate * dt), limit)
    hi = ops.fmax(ops.fmin(limit, prev + rate * dt), -limit)
    return lo, hi


def _problem(ops, C: _Constants, delta_M, kappa, dynamic_pressure, thrust, delta_e_prev, phi_prev, dt) -> _Problem:
    E_raw = dynamic_pressure * C.effectiveness_per_qbar
    B_raw = thrust * C.nozzle_arm
    has_e = E_raw > C.guard_e
    has_n = B_raw > C.guard_n
    E = ops.where(has_e, E_raw, 0.0)
    B = ops.where(has_n, B_raw, 0.0)
    # Safe denominators: where/if_else evaluate both branches.
    de_star = ops.where(has_e, (1.0 - kappa) * delta_M / ops.where(has_e, E_raw, 1.0), 0.0)
    s_star = ops.where(has_n, kappa * delta_M / ops.where(has_n, B_raw, 1.0), 0.0)
    m_raw = E * C.de_max + B * C.s_max
    m_ref = ops.where(m_raw > 0.0, m_raw, 1.0)
    de_lo, de_hi = _rate_box(ops, delta_e_prev, C.rate_e, dt, C.de_max)
    phi_lo, phi_hi = _rate_box(ops, phi_prev, C.rate_phi, dt, C.phi_max)
    return _Problem(E, B, m_ref, E / m_ref, B / m_ref, delta_M / m_ref, de_star, s_star,
                    de_lo, de_hi, phi_lo, phi_hi, ops.sin(phi_lo), ops.sin(phi_hi))


def _line_minimizers(C: _Constants, p: _Problem, de, s):
    """Minimizer of J in delta_e with s fixed, and in s with delta_e fixed (unconstrained 1-D)."""
    de_free = (C.wm * p.c1 * (p.m - p.c2 * s) + C.w1 * p.de_star) / (C.wm * p.c1 * p.c1 + C.w1)
    s_free = (C.wm * p.c2 * (p.m - p.c1 * de) + C.w2 * p.s_star) / (C.wm * p.c2 * p.c2 + C.w2)
    return de_free, s_free


def _enumerate(ops, C: _Constants, p: _Problem):
    """Exact minimizer of the strictly convex J on the box, by active sets.

    * no bound active: the unconstrained minimizer, taken whenever it is inside the box;
    * one or two active: on each of the 4 edges J is a convex parabola in the free variable, so its
      minimum over the edge is the 1-D minimizer clipped to the edge -- a corner when the 1-D
      minimizer lies outside (this covers the 4 corners).  Such a candidate is the optimum iff the
      KKT sign condition holds for the fixed variable: the minimizer of J in that variable, the other
      one held, lies on or beyond its bound.  The candidate violating it least (0 for the optimum)
      is taken.  Comparing objective values instead fails in floating point when the moment term
      (w_M r^2, up to ~1e18 for a demand far beyond the authority) swamps the preference terms.
    """
    # Unconstrained minimizer, v* + W^-1 c w_M (m - c'v*) / (1 + w_M c'W^-1 c) (Sherman-Morrison);
    # equal to v* up to rounding whenever both authorities are nonzero.
    r_star = p.m - p.c1 * p.de_star - p.c2 * p.s_star
    gain = C.wm * r_star / (1.0 + C.wm * (p.c1 * p.c1 / C.w1 + p.c2 * p.c2 / C.w2))
    de_u = p.de_star + gain * p.c1 / C.w1
    s_u = p.s_star + gain * p.c2 / C.w2
    inside = ops.and_(ops.and_(de_u >= p.de_lo, de_u <= p.de_hi), ops.and_(s_u >= p.s_lo, s_u <= p.s_hi))

    candidates = []  # (delta_e, s, KKT violation as a fraction of the position limit)
    for de_fixed, side in ((p.de_lo, 1.0), (p.de_hi, -1.0)):
        _, s_free = _line_minimizers(C, p, de_fixed, 0.0)
        s_c = ops.fmin(ops.fmax(s_free, p.s_lo), p.s_hi)
        de_free, _ = _line_minimizers(C, p, 0.0, s_c)
        candidates.append((de_fixed, s_c, ops.fmax(side * (de_free - de_fixed), 0.0) / C.de_max))
    for s_fixed, side in ((p.s_lo, 1.0), (p.s_hi, -1.0)):
        de_free, _ = _line_minimizers(C, p, 0.0, s_fixed)
        de_c = ops.fmin(ops.fmax(de_free, p.de_lo), p.de_hi)
        _, s_free = _line_minimizers(C, p, de_c, 0.0)
        candidates.append((de_c, s_fixed, ops.fmax(side * (s_free - s_fixed), 0.0) / C.s_max))
    best_de, best_s, best_v = candidates[0]
    for de_c, s_c, v in candidates[1:]:
        better = v < best_v
        best_de, best_s = ops.where(better, de_c, best_de), ops.where(better, s_c, best_s)
        best_v = ops.where(better, v, best_v)
    return ops.where(inside, de_u, best_de), ops.where(inside, s_u, best_s)


def _saturation_flags(ops, C: _Constants, p: _Problem, de, s):
    """(elevator, nozzle): on a bound that binds (see the module docstring), as booleans / SX."""
    de_free, s_free = _line_minimizers(C, p, de, s)
    tol_e, tol_s = _BOUND_TOL * C.de_max, _BOUND_TOL * C.s_max
    sat_e = ops.or_(ops.and_(de >= p.de_hi - tol_e, de_free > p.de_hi + tol_e),
                    ops.and_(de <= p.de_lo + tol_e, de_free < p.de_lo - tol_e))
    sat_n = ops.or_(ops.and_(s >= p.s_hi - tol_s, s_free > p.s_hi + tol_s),
                    ops.and_(s <= p.s_lo + tol_s, s_free < p.s_lo - tol_s))
    return sat_e, sat_n


def _command(ops, C: _Constants, p: _Problem, de, s, dynamic_pressure, thrust):
    """Deflections clipped into the box (so never out of limits) and the moment they give (eq. (2), nominal c_e)."""
    de = ops.fmin(ops.fmax(de, p.de_lo), p.de_hi)
    s = ops.fmin(ops.fmax(s, p.s_lo), p.s_hi)
    # asin(sin(phi_hi)) may differ from phi_hi by an ulp: clip in phi as well.
    phi = ops.fmin(ops.fmax(ops.asin(s), p.phi_lo), p.phi_hi)
    achieved = dynamic_pressure * C.effectiveness_per_qbar * de + thrust * C.nozzle_arm * ops.sin(phi)
    return de, phi, achieved


# --------------------------------------------------------------------------------------
# Exact solution: NumPy and CasADi
# --------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class ExactAllocationResult:
    """Output of :func:`exact_allocation`; every array has the broadcast shape of the inputs.

    Attributes
    ----------
    delta_e, phi : ndarray
        Commanded deflections, rad, inside the position and rate box.
    achieved_moment : ndarray
        q_bar S c_bar c_e delta_e + T l sin(phi), N m (eq. (2), nominal c_e).
    moment_error : ndarray
        achieved_moment - delta_M, N m.
    saturated_elevator, saturated_nozzle : ndarray of bool
        The variable is on a binding bound of the box (module docstring).
    """

    delta_e: np.ndarray
    phi: np.ndarray
    achieved_moment: np.ndarray
    moment_error: np.ndarray
    saturated_elevator: np.ndarray
    saturated_nozzle: np.ndarray


def _check_inputs_array(delta_M, kappa, dynamic_pressure, thrust, delta_e_prev, phi_prev, dt):
    arrays = []
    for name, value, lo, hi, unit in (("delta_M", delta_M, -math.inf, math.inf, "N m"), ("kappa", kappa, 0.0, 1.0, ""),
                                      ("dynamic_pressure", dynamic_pressure, 0.0, math.inf, "Pa"),
                                      ("thrust", thrust, 0.0, math.inf, "N"),
                                      ("delta_e_prev", delta_e_prev, -math.inf, math.inf, "rad"),
                                      ("phi_prev", phi_prev, -math.inf, math.inf, "rad"),
                                      ("dt", dt, 0.0, math.inf, "s")):
        a = _check_array(name, value, lo, hi, unit)
        if np.isinf(a).any():
            raise InputRangeError(f"{name} must be finite; valid range [{lo:g}, {hi:g}] {unit}".rstrip())
        arrays.append(a)
    if (arrays[-1] <= 0).any():
        raise InputRangeError("dt must be > 0; valid range (0, inf) s")
    try:
        return np.broadcast_arrays(*arrays)
    except ValueError as e:
        raise InputRangeError(f"the arguments do not broadcast: {e}") from None


def exact_allocation(delta_M, kappa, dynamic_pressure, thrust, delta_e_prev, phi_prev, dt,
                     params: VehicleParams = VehicleParams(),
                     settings: QPAllocatorSettings = QPAllocatorSettings()) -> ExactAllocationResult:
    """Exact solution of the allocation QP by active-set enumeration, vectorized over arrays of problems.

    Independent of OSQP; the same enumeration as :func:`exact_allocation_function`.

    Parameters
    ----------
    delta_M : array_like
        Commanded control moment Delta M (eq. (34)), N m, finite.
    kappa : array_like
        Preferred nozzle share of Delta M, in [0, 1] (eq. (35)).
    dynamic_pressure : array_like
        q_bar, Pa, finite and >= 0.
    thrust : array_like
        T, N, finite and >= 0.
    delta_e_prev : array_like
        Elevator deflection of the previous sample, rad, finite (may lie outside the limits).
    phi_prev : array_like
        Nozzle deflection of the previous sample, rad, finite (may lie outside the limits).
    dt : array_like
        Sample period, s, finite and > 0 (sets the rate box).
    params : VehicleParams
        S, c_bar, nominal c_e, l and the position limits.
    settings : QPAllocatorSettings
        Rate limits, limit overrides, weights and guards (the OSQP fields are not used).

    Returns
    -------
    ExactAllocationResult

    Raises
    ------
    InputRangeError
        If an argument is NaN, infinite or out of range (the message names it), or the arguments
        do not broadcast.
    """
    C = _constants(params, settings)
    dM, k, qbar, T, de0, phi0, h = _check_inputs_array(delta_M, kappa, dynamic_pressure, thrust,
                                                       delta_e_prev, phi_prev, dt)
    p = _problem(_NP, C, dM, k, qbar, T, de0, phi0, h)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # unused where() branches
        de, s = _enumerate(_NP, C, p)
        sat_e, sat_n = _saturation_flags(_NP, C, p, de, s)
        de, phi, achieved = _command(_NP, C, p, de, s, qbar, T)
    return ExactAllocationResult(np.asarray(de, float), np.asarray(phi, float), np.asarray(achieved, float),
                                 np.asarray(achieved - dM, float), np.asarray(sat_e, bool), np.asarray(sat_n, bool))


def exact_allocation_function(params: VehicleParams = VehicleParams(),
                              settings: QPAllocatorSettings = QPAllocatorSettings()) -> ca.Function:
    """CasADi SX Function of the exact QP allocation; code-generatable.  Built once per argument pair.

    Only arithmetic, ``if_else``, ``fmin`` and ``fmax`` on the inputs (no Python branching on
    values), so it can be embedded in a ``mapaccum`` closed loop and generated as C.

    Parameters
    ----------
    params : VehicleParams
        S, c_bar, nominal c_e, l and the position limits.
    settings : QPAllocatorSettings
        Rate limits, limit overrides, weights and guards (the OSQP fields are not used).

    Returns
    -------
    casadi.Function
        ``qp_allocation_exact(delta_M, kappa, dynamic_pressure, thrust, delta_e_prev, phi_prev, dt)
        -> (delta_e, phi, achieved_moment, saturated_elevator, saturated_nozzle)``

        * inputs as for :func:`exact_allocation`, scalars (use ``.map(n)`` over 1 x n rows);
        * ``delta_e``, ``phi`` (rad): the QP solution, inside the position and rate box;
        * ``achieved_moment`` (N m): eq. (2) with the nominal c_e;
        * ``saturated_elevator``, ``saturated_nozzle``: 1.0 when the variable sits on a binding bound
          of the box (module docstring), else 0.0.

    Notes
    -----
    Generated C cannot raise: inputs are not validated here (NaN propagates, kappa is not clipped);
    validate upstream or use :func:`exact_allocation`.
    """
    # Positional call into the cache: lru_cache keys f(a) and f(a, default) differently.
    return _exact_allocation_function(params, settings)


@lru_cache(maxsize=32)
def _exact_allocation_function(params: VehicleParams, settings: QPAllocatorSettings) -> ca.Function:
    C = _constants(params, settings)
    names = ("delta_M", "kappa", "dynamic_pressure", "thrust", "delta_e_prev", "phi_prev", "dt")
    args = [ca.SX.sym(n) for n in names]
    p = _problem(_CA, C, *args)
    de, s = _enumerate(_CA, C, p)
    sat_e, sat_n = _saturation_flags(_CA, C, p, de, s)
    de, phi, achieved = _command(_CA, C, p, de, s, args[2], args[3])
    return ca.Function("qp_allocation_exact", args,
                       [de, phi, achieved, ca.if_else(sat_e, 1.0, 0.0), ca.if_else(sat_n, 1.0, 0.0)],
                       list(names), ["delta_e", "phi", "achieved_moment", "saturated_elevator", "saturated_nozzle"])
