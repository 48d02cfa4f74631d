"""Trim of the winged-cone vehicle at arbitrary (V, h, gamma) and allocation share kappa.

Trim means V_dot = gamma_dot = q_dot = 0 with q = 0, beta_dot = 0 and beta = beta_c
(eqs. (1), (4)).  The four unknowns are (alpha, beta, delta_e, phi); the fourth
equation fixes how the control moment Delta M of eq. (2) is shared:

* ``kappa`` mode: the nozzle supplies the fraction kappa of Delta M, i.e.
  T l sin(phi) = kappa Delta M, the split of eq. (35);
* ``fixed_elevator`` / ``fixed_nozzle``: one deflection is given.

The equations are solved by a CasADi Newton rootfinder with exact Jacobians,
built once per vehicle and mode.  A result is returned only if its relative
residual (each equation's residual over the sum of the magnitudes of its terms)
is below :data:`RESIDUAL_TOLERANCE`, its angle of attack is within the model's domain
(:data:`ALPHA_LIMIT`) and every input is within its limits; anything else raises
:class:`~hsv_casadi.core.errors.TrimInfeasibleError` with the cause, evaluated on the physical
branch (|alpha| <= ALPHA_LIMIT) by :mod:`trim.diagnosis`, never on a far root of the equations.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path
from typing import Optional, Sequence

import casadi as ca
import numpy as np

import hsv_casadi.core
from hsv_casadi.core.build_memo import exact_text, memoized_build, prime_fingerprint
from hsv_casadi.core.effectiveness import dynamic_pressure
from hsv_casadi.core.errors import InputRangeError, TrimInfeasibleError
from hsv_casadi.core.model import VehicleModel, term_multipliers, vehicle_model
from hsv_casadi.core.params import AeroCoefficients, VehicleParams, check_uncertainty
from hsv_casadi.core.uncertain import PAPER_PARAMETERS
from hsv_casadi.core.validation import check_finite_array, check_flight_condition, check_kappa, check_scalar

from .diagnosis import ALPHA_LIMIT, diagnose, physical_estimate, throttle_error, where

#: Largest accepted relative residual of a trim solution.
RESIDUAL_TOLERANCE = 1e-9
MODES = ("kappa", "fixed_elevator", "fixed_nozzle")


@dataclass(frozen=True)
class TrimPoint:
    """A verified trim solution (SI units, radians).

    ``x`` and ``u`` are the full state and input vectors (order of
    :data:`hsv_casadi.core.model.STATE_NAMES` / ``INPUT_NAMES``) and ``p`` the
    uncertainty multipliers the trim was computed for.
    """

    V: float
    h: float
    gamma: float
    kappa: float
    mode: str
    alpha: float
    beta: float
    delta_e: float
    phi: float
    theta: float
    dynamic_pressure: float
    thrust: float
    lift: float
    drag: float
    control_moment: float
    residual: float
    iterations: int
    x: tuple
    u: tuple
    p: tuple

    def to_dict(self) -> dict:
        """JSON-ready dictionary of every field."""
        d = asdict(self)
        d["x"], d["u"], d["p"] = list(self.x), list(self.u), list(self.p)
        return d

    @property
    def unknowns(self) -> np.ndarray:
        """(alpha, beta, delta_e, phi): a warm start for a neighbouring trim."""
        return np.array([self.alpha, self.beta, self.delta_e, self.phi])


def _state_input(z, V, h, gamma):
    alpha, beta, delta_e, phi = z[0], z[1], z[2], z[3]
    x = ca.vertcat(V, h, alpha, gamma, 0, beta, 0)
    u = ca.vertcat(beta, delta_e, phi)
    return x, u


@lru_cache(maxsize=64)
def _trim_functions(model: VehicleModel, mode: str):
    """Rootfinder and residual evaluator for one vehicle and one trim mode (built once)."""
    z = ca.SX.sym("z", 4)
    par = ca.SX.sym("par", 4 + model.n_parameters)  # V, h, gamma, kappa | fixed deflection, p
    V, h, gamma, share = par[0], par[1], par[2], par[3]
    p = par[4:]
    x, u = _state_input(z, V, h, gamma)
    xdot = model.dynamics(x, u, p)
    scales, elevator_moment, nozzle_moment, qSc = model.trim_terms(x, u, p)
    P = model.params
    g_local = P.gravitational_parameter / (h + P.earth_radius) ** 2
    if mode == "kappa":  # eq. (35): nozzle moment = kappa * Delta M
        fourth = ((1 - share) * nozzle_moment - share * elevator_moment) / qSc
        fourth_scale = scales[2] * P.pitch_inertia / qSc
    elif mode == "fixed_elevator":
        fourth, fourth_scale = z[2] - share, 1.0
    elif mode == "fixed_nozzle":
        fourth, fourth_scale = z[3] - share, 1.0
    else:
        raise InputRangeError(f"unknown trim mode {mode!r}; valid: {MODES}")
    # Nondimensional residual for Newton (forces / weight, moment coefficient).
    g = ca.vertcat(xdot[0] / g_local, xdot[3] * V / g_local, xdot[4] * P.pitch_inertia / qSc, fourth)
    relative = ca.vertcat(ca.fabs(xdot[0]) / scales[0], ca.fabs(xdot[3]) / scales[1],
                          ca.fabs(xdot[4]) / scales[2], ca.fabs(fourth) / fourth_scale)
    residual_fn = ca.Function(f"trim_residual_{mode}", [z, par], [g], ["z", "par"], ["g"])
    relative_fn = ca.Function(f"trim_relative_{mode}", [z, par], [relative])
    if ca.sprank(ca.jacobian(g, z)) < z.numel():
        # CasADi folds constants: one so small that a product of them underflows to zero (a sea-level density
        # of 5e-324 kg/m^3) leaves equations that no longer depend on the unknowns: an input, not a vehicle.
        raise InputRangeError("the trim equations do not depend on every unknown at these constants (a constant so "
                              "small that a product of constants underflows to zero?); check the vehicle and aero "
                              "values against their valid ranges (docs/FIDELITY.md)")
    solver = ca.rootfinder(f"trim_{mode}", "newton", residual_fn,
                           {"abstol": 1e-14, "abstolStep": 1e-15, "max_iter": 60, "error_on_fail": False,
                            "show_eval_warnings": False})  # a non-finite Jacobian is reported as a failed trim
    return solver, relative_fn


def _initial_guess(model: VehicleModel, V, h, gamma, kappa, p) -> np.ndarray:
    """Closed-form approximate trim: lift balances effective gravity, thrust balances drag (NaN if it has none)."""
    P, A = model.params, model.aero
    r = h + P.earth_radius
    qS = float(dynamic_pressure(V, h, P)) * P.reference_area
    if not (math.isfinite(qS) and qS > 0):  # no dynamic pressure (e.g. a density scale height in km)
        return np.full(4, np.nan)
    # NumPy scalars, as the entries of p always were; 1.0 for the terms outside the set (exact).
    e = {k: np.float64(v) for k, v in term_multipliers(p, model.parameters).items()}
    try:
        with np.errstate(all="ignore"):  # extreme constants: inf/NaN go on to the finiteness test
            g_eff = P.gravitational_parameter / r**2 - V**2 / r
            mass = P.mass * e["mass"]
            alpha = mass * g_eff * math.cos(gamma) / (qS * A.lift_alpha * e["C_L"])
            C_D = e["C_D"] * (A.drag_alpha2 * alpha**2 + A.drag_alpha * alpha + A.drag_zero)
            C_T = C_D + mass * P.gravitational_parameter * math.sin(gamma) / (r**2 * qS)
            C_fit = C_T / e["C_T"]  # the fit's value giving that thrust coefficient
            beta = (C_fit / A.thrust_lean_slope if C_fit < A.thrust_lean_slope
                    else (C_fit - A.thrust_rich_offset) / A.thrust_rich_slope)
            c_e = e["c_e"] * P.elevator_coefficient
            C_M = e["C_M_alpha"] * (A.moment_alpha2 * alpha**2 + A.moment_alpha * alpha + A.moment_zero) - c_e * alpha
            dM = -qS * P.mean_chord * C_M
            delta_e = (1 - kappa) * dM / (qS * P.mean_chord * c_e)
            phi = math.asin(max(-0.99, min(0.99, kappa * dM / (qS * C_T * P.nozzle_arm))))
    except (ArithmeticError, ValueError):  # ZeroDivisionError, OverflowError, asin(nan)
        return np.full(4, np.nan)
    return np.array([alpha, beta, delta_e, phi])


def trim(V: float, h: float, gamma: float = 0.0, kappa: float = 0.0, *,
         fix_elevator: Optional[float] = None, fix_nozzle: Optional[float] = None,
         uncertainty: Optional[Sequence[float]] = None,
         params: Optional[VehicleParams] = None, aero: Optional[AeroCoefficients] = None,
         initial_guess: Optional[Sequence[float]] = None, parameters: tuple = PAPER_PARAMETERS) -> TrimPoint:
    """Trim the vehicle at a flight condition.

    Parameters
    ----------
    V : float
        Speed, m/s.
    h : float
        Altitude, m (>= 0).
    gamma : float
        Flight-path angle, rad.
    kappa : float
        Share of the control moment Delta M supplied by the nozzle, in [0, 1]
        (eq. (35)); 0 is elevator only, 1 nozzle only.  Ignored when a
        deflection is fixed; the result then reports the effective share
        T l sin(phi) / Delta M (which may lie outside [0, 1]).
    fix_elevator, fix_nozzle : float, optional
        Hold delta_e (or phi), rad, at this value instead of splitting by kappa.
    uncertainty : sequence of floats, optional
        The multipliers of ``parameters`` in its order (Table 1's five, order of eq. (42), by default);
        nominal (all 1) by default.
    params, aero : optional
        Vehicle constants; the defaults of :mod:`hsv_casadi.core.params`.
    initial_guess : sequence of 4 floats, optional
        (alpha, beta, delta_e, phi) to start Newton from, e.g. a neighbouring
        trim (:attr:`TrimPoint.unknowns`); a closed-form estimate otherwise.
    parameters : sequence of str
        The uncertain parameters ``uncertainty`` holds (:mod:`hsv_casadi.core.uncertain`; default the paper's five).

    Returns
    -------
    TrimPoint

    Raises
    ------
    InputRangeError
        An argument is NaN or out of range.
    TrimInfeasibleError
        No admissible trim: throttle outside the C_T fit's range, a deflection
        beyond its limit, |kappa Delta M / (T l)| > 1, or no convergence.
    """
    return _trim(V, h, gamma, kappa, fix_elevator, fix_nozzle, uncertainty, params or VehicleParams(),
                 aero or AeroCoefficients(), initial_guess, parameters)


def memoized_trim(V: float, h: float, gamma: float = 0.0, kappa: float = 0.0, *,
                  params: Optional[VehicleParams] = None, aero: Optional[AeroCoefficients] = None) -> TrimPoint:
    """:func:`trim` of the nominal vehicle (no uncertainty, no fixed deflection, no initial guess), memoized on disk.

    The start of every ``hsv simulate`` and campaign run from the nominal trim: a later process
    with the same arguments, code and libraries reads the very same :class:`TrimPoint` instead of
    building the rootfinder (:mod:`hsv_casadi.core.build_memo`).  Errors are not memoized.  Sweeps
    (trim maps, uncertain trims) call :func:`trim` and leave no entries.

    Parameters
    ----------
    V, h, gamma, kappa :
        Speed (m/s), altitude (m), flight-path angle (rad) and nozzle share, as for :func:`trim`.
    params, aero : optional
        Vehicle constants; the defaults of :mod:`hsv_casadi.core.params`.
    """
    params, aero = params or VehicleParams(), aero or AeroCoefficients()
    args = (V, h, gamma, kappa, None, None, None, params, aero, None)
    key = _memo_key(args)
    if key is None:  # an argument without an exact text form (it may be invalid): solve, no memo
        return _trim(*args)
    return memoized_build("trim", key, BUILD_ROOTS, lambda: _trim(*args))


#: The packages whose code computes a trim (the key of its memo).
BUILD_ROOTS = (Path(__file__).resolve().parent, Path(hsv_casadi.core.__file__).resolve().parents[1])
prime_fingerprint(BUILD_ROOTS)  # the code as imported (hsv_casadi/core/build_memo.py)


def _memo_key(args: tuple) -> Optional[tuple]:
    """Exact text of :func:`trim`'s arguments (floats in hex), or None if one has none."""
    parts = []
    for a in args:
        if a is None:
            parts.append(repr(a))
        elif isinstance(a, (VehicleParams, AeroCoefficients)):
            text = exact_text(a, BUILD_ROOTS)  # every field exactly (repr is not, for NumPy scalars)
            if text is None:
                return None
            parts.append(text)
        elif isinstance(a, (int, float)) and not isinstance(a, bool):
            try:
                parts.append(float(a).hex())
            except OverflowError:
                return None
        else:
            return None
    return tuple(parts)


def _trim(V, h, gamma, kappa, fix_elevator, fix_nozzle, uncertainty, params, aero, initial_guess,
          parameters: tuple = PAPER_PARAMETERS) -> TrimPoint:
    model = vehicle_model(params, aero, parameters)
    V, h, gamma = check_flight_condition(V, h, gamma)
    n = model.n_parameters
    p = check_finite_array("uncertainty", (1.0,) * n if uncertainty is None else uncertainty, (n,))
    p = np.array(check_uncertainty(p, model.parameters))
    if fix_elevator is not None and fix_nozzle is not None:
        raise InputRangeError("give at most one of fix_elevator and fix_nozzle")
    if fix_elevator is not None:
        mode = "fixed_elevator"
        share = check_scalar("fix_elevator", fix_elevator, -params.elevator_limit, params.elevator_limit, "rad")
    elif fix_nozzle is not None:
        mode = "fixed_nozzle"
        share = check_scalar("fix_nozzle", fix_nozzle, -params.nozzle_limit, params.nozzle_limit, "rad")
    else:
        mode = "kappa"
        share = kappa = check_kappa(kappa)

    solver, relative_fn = _trim_functions(model, mode)
    par = np.concatenate([[V, h, gamma, share], p])
    starts = []
    if initial_guess is not None:
        starts.append(check_finite_array("initial_guess", initial_guess, (4,)))
    guess = _initial_guess(model, V, h, gamma, 0.0 if mode != "kappa" else kappa, p)
    if mode == "fixed_elevator":
        guess[2] = share
    elif mode == "fixed_nozzle":
        guess[3] = share
    starts.append(guess)

    z = _solve(solver, relative_fn, starts, par)
    if z is None:  # no root on the physical branch from the usual starts: try from the physical estimate
        estimate = physical_estimate(model, V, h, gamma, kappa if mode == "kappa" else 0.0, p)
        if estimate is not None:
            if mode == "fixed_elevator":
                estimate[2] = share
            elif mode == "fixed_nozzle":
                estimate[3] = share
            z = _solve(solver, relative_fn, [estimate], par)
    if z is None:
        diagnose(model, V, h, gamma, kappa, mode, share, p)  # raises, with numbers from the physical branch
        raise TrimInfeasibleError("no_convergence", f"trim did not converge to a relative residual <= "
                                  f"{RESIDUAL_TOLERANCE:g} at {where(V, h, gamma)} (mode {mode})")
    iterations = int(solver.stats().get("iter_count", -1))
    residual = float(np.max(np.asarray(relative_fn(z, par))))
    alpha, beta, delta_e, phi = (float(v) for v in z)
    phi = math.remainder(phi, 2 * math.pi) + 0.0  # + 0.0 turns -0.0 into 0.0
    if mode == "kappa" and abs(phi) > params.nozzle_limit:
        # A far branch (e.g. alpha moved to where the aerodynamic moment vanishes) may exist even
        # when the nozzle cannot supply kappa of the moment near the elevator-only trim: say so.
        _raise_if_no_nozzle_authority(model, V, h, gamma, kappa, p)
    _check_limits(params, alpha, beta, delta_e, phi, V, h, gamma)
    x = np.array([V, h, alpha, gamma, 0.0, beta, 0.0])
    u = np.array([beta, delta_e, phi])
    lift, drag, thrust, _, control_moment, dynamic_pressure = (float(v) for v in model.forces(x, u, p))
    if mode != "kappa":  # report the nozzle's effective share of Delta M
        nozzle_moment = thrust * params.nozzle_arm * math.sin(phi)
        kappa = nozzle_moment / control_moment if control_moment != 0 else 0.0
    return TrimPoint(V=V, h=h, gamma=gamma, kappa=kappa, mode=mode, alpha=alpha, beta=beta, delta_e=delta_e,
                     phi=phi, theta=alpha + gamma, dynamic_pressure=dynamic_pressure, thrust=thrust, lift=lift,
                     drag=drag, control_moment=control_moment, residual=residual, iterations=iterations,
                     x=tuple(x.tolist()), u=tuple(u.tolist()), p=tuple(p.tolist()))


def _solve(solver, relative_fn, starts, par) -> Optional[np.ndarray]:
    """The first Newton solution from ``starts`` that meets the tolerance with |alpha| <= ALPHA_LIMIT, or None."""
    for z0 in starts:
        if not np.all(np.isfinite(z0)):
            continue
        with np.errstate(all="ignore"):
            cand = np.asarray(solver(z0, par)).ravel()
            ok = np.all(np.isfinite(cand)) and float(np.max(np.asarray(relative_fn(cand, par)))) <= RESIDUAL_TOLERANCE
        if ok and abs(cand[0]) <= ALPHA_LIMIT:
            return cand
    return None


def _check_limits(params: VehicleParams, alpha, beta, delta_e, phi, V, h, gamma) -> None:
    if not params.throttle_min <= beta <= params.throttle_max:
        raise throttle_error(beta, alpha, params, V, h, gamma)
    if abs(delta_e) > params.elevator_limit:
        raise TrimInfeasibleError("elevator_limit", f"trim elevator delta_e = {math.degrees(delta_e):.3f} deg exceeds "
                                  f"its limit +-{math.degrees(params.elevator_limit):g} deg at {where(V, h, gamma)}")
    if abs(phi) > params.nozzle_limit:
        raise TrimInfeasibleError("nozzle_limit", f"trim nozzle phi = {math.degrees(phi):.3f} deg exceeds its limit "
                                  f"+-{math.degrees(params.nozzle_limit):g} deg at {where(V, h, gamma)}")


def _raise_if_no_nozzle_authority(model, V, h, gamma, kappa, p) -> None:
    """Raise ``nozzle_authority`` if |kappa Delta M / (T l)| >= 1 at the elevator-only trim (eq. (35))."""
    if kappa <= 0:
        return
    solver, relative_fn = _trim_functions(model, "kappa")
    par0 = np.concatenate([[V, h, gamma, 0.0], p])
    guess = _initial_guess(model, V, h, gamma, 0.0, p)
    if not np.all(np.isfinite(guess)):
        return
    z0 = np.asarray(solver(guess, par0)).ravel()
    if not (np.all(np.isfinite(z0)) and float(np.max(np.asarray(relative_fn(z0, par0)))) <= 1e-6
            and abs(z0[0]) <= ALPHA_LIMIT):
        return
    x, u = np.array([V, h, z0[0], gamma, 0, z0[1], 0]), np.array([z0[1], z0[2], 0.0])
    _, _, thrust, _, dM, _ = (float(v) for v in model.forces(x, u, p))
    ratio = kappa * dM / (thrust * model.params.nozzle_arm)
    if abs(ratio) >= 1:
        raise TrimInfeasibleError(
            "nozzle_authority", f"|kappa Delta M / (T l)| = {abs(ratio):.3g} > 1 at {where(V, h, gamma)}: "
            f"the nozzle cannot supply kappa = {kappa:g} of the trim moment (arcsin of eq. (35) undefined)")
