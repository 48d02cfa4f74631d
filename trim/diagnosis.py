"""Why a trim fails, told with numbers from the physical branch (|alpha| <= ALPHA_LIMIT).

Newton on the four trim equations can converge to far roots (alpha = 200 deg, throttle -335):
roots of the polynomials of eq. (5) far outside the range they were fitted on.  A failure is
therefore explained by a reduced trim that stays in the model's domain: for each alpha in
[0, ALPHA_LIMIT] (or its negative, for a negative effective weight) the thrust that holds V_dot = 0
with the nozzle at zero gives the throttle beta(alpha); the alpha at which lift plus the thrust's
normal component carries the effective weight m (g - V^2 / r) cos gamma is found by bisection.
The first limit met along that branch is reported: the throttle range, then the alpha limit, then
the elevator and nozzle limits (or the arcsin domain of eq. (35)).
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

from hsv_casadi.core.errors import TrimInfeasibleError
from hsv_casadi.core.model import VehicleModel, term_multipliers

#: Largest |alpha| (rad) a trim may have: the eq. (5) fits are Mach 15 cruise fits; 20 deg is well past
#: every trim the throttle range allows (beta = 2 is reached near alpha = 0.19 rad in level flight)
#: and inside the closed loop's divergence envelope (0.6 rad).  An assumption: docs/FIDELITY.md.
ALPHA_LIMIT = 0.35


def where(V, h, gamma) -> str:
    """The flight condition as text for messages (gamma shown in degrees)."""
    return f"V = {V:g} m/s, h = {h:g} m, gamma = {math.degrees(gamma):g} deg"


def throttle_error(beta: float, alpha: float, params, V, h, gamma, note: str = "") -> TrimInfeasibleError:
    """The ``throttle`` failure: beta outside [throttle_min, throttle_max] at a physical alpha."""
    side = (f"needed > throttle_max = {params.throttle_max:g}" if beta > params.throttle_max
            else f"needed < throttle_min = {params.throttle_min:g}")
    return TrimInfeasibleError("throttle", f"trim throttle beta = {beta:.4g} is outside the range of the C_T fit "
                               f"[{params.throttle_min:g}, {params.throttle_max:g}] ({side}) at {where(V, h, gamma)}, "
                               f"alpha = {math.degrees(alpha):.3f} deg{note}")


class _Branch:
    """Forces along the physical branch at one flight condition (nozzle at zero)."""

    def __init__(self, model: VehicleModel, V, h, gamma, p):
        self.model, self.V, self.h, self.gamma, self.p = model, V, h, gamma, np.asarray(p, dtype=float)
        self.e = {k: np.float64(v) for k, v in term_multipliers(self.p, model.parameters).items()}  # 1.0 outside the set
        P = model.params
        r = np.float64(h) + P.earth_radius  # NumPy floats: extreme constants give inf/NaN, not exceptions
        self.g_local = P.gravitational_parameter / r**2
        mass = P.mass * self.e["mass"]
        self.weight = mass * (self.g_local - V**2 / r) * math.cos(gamma)  # N, for lift + T sin(alpha)
        self.along = mass * self.g_local * math.sin(gamma)  # N, thrust must cover drag plus this
        self.qbar = self._forces(0.0, 0.0)[5]
        self.qS = self.qbar * P.reference_area

    def _forces(self, alpha, beta, delta_e=0.0, phi=0.0):
        x = [self.V, self.h, alpha, self.gamma, 0.0, beta, 0.0]
        return [np.float64(float(v)) for v in self.model.forces(x, [beta, delta_e, phi], self.p)]

    def throttle(self, C_T: float) -> float:
        """The beta whose C_T (eq. (5)) is ``C_T``; inf if the rich branch cannot reach it."""
        A = self.model.aero
        if C_T < A.thrust_lean_slope:
            return C_T / A.thrust_lean_slope
        return (C_T - A.thrust_rich_offset) / A.thrust_rich_slope if A.thrust_rich_slope > 0 else math.inf

    def at(self, alpha: float) -> tuple[float, float, float]:
        """(beta, thrust, normal force lift + T sin alpha) with V_dot = 0 at ``alpha``."""
        lift, drag = self._forces(alpha, 0.0)[:2]
        thrust = (drag + self.along) / math.cos(alpha)
        return self.throttle(thrust / self.qS / self.e["C_T"]), thrust, lift + thrust * math.sin(alpha)

    def alpha_needed(self) -> tuple[float, bool]:
        """(alpha, reached): the alpha carrying the weight, or the alpha limit and False if it cannot."""
        if self.weight == 0:
            return 0.0, True
        bound = math.copysign(ALPHA_LIMIT, self.weight)
        if self.at(bound)[2] / self.weight < 1:
            return bound, False
        lo, hi = 0.0, bound  # normal force - weight changes sign between them
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if self.at(mid)[2] / self.weight < 1:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi), True

    def control_moment_needed(self, alpha: float, beta: float) -> float:
        """Delta M that zeroes q_dot at ``alpha`` with q = 0: minus the pitching moment at zero deflections."""
        return -self._forces(alpha, beta)[3]


def physical_estimate(model: VehicleModel, V, h, gamma, kappa, p) -> Optional[np.ndarray]:
    """(alpha, beta, delta_e, phi) on the physical branch with the kappa split of eq. (35); None if there is none."""
    with np.errstate(all="ignore"):
        try:
            branch = _Branch(model, V, h, gamma, p)
            if not (math.isfinite(branch.qS) and branch.qS > 0):
                return None
            alpha, reached = branch.alpha_needed()
            beta, thrust, _ = branch.at(alpha)
            dM = branch.control_moment_needed(alpha, beta)
            E = branch.qS * model.params.mean_chord * model.params.elevator_coefficient * branch.e["c_e"]
            ratio = kappa * dM / (thrust * model.params.nozzle_arm) if thrust else 0.0
        except (ArithmeticError, ValueError):
            return None
    if not reached or not all(math.isfinite(v) for v in (alpha, beta, dM, ratio)) or not (math.isfinite(E) and E > 0):
        return None
    return np.array([alpha, beta, (1 - kappa) * dM / E, math.asin(max(-0.99, min(0.99, ratio)))])


def diagnose(model: VehicleModel, V, h, gamma, kappa, mode, share, p) -> None:
    """Raise the :class:`TrimInfeasibleError` of the first limit met on the physical branch; return if none is."""
    with np.errstate(all="ignore"):
        _diagnose(model, V, h, gamma, kappa, mode, share, p)


def _diagnose(model: VehicleModel, V, h, gamma, kappa, mode, share, p) -> None:
    P = model.params
    branch = _Branch(model, V, h, gamma, p)
    at = where(V, h, gamma)
    if not (math.isfinite(branch.qS) and branch.qS > 0):
        rho = branch.qbar / (0.5 * V**2)
        raise TrimInfeasibleError(
            "alpha_limit", f"no trim at {at}: the dynamic pressure is q_bar = {branch.qbar:.3g} Pa (air density "
            f"{rho:.3g} kg/m^3 = sea_level_density exp(-h / density_scale_height), density_scale_height = "
            f"{P.density_scale_height:g} m), so no lift can carry the weight")
    alpha, reached = branch.alpha_needed()
    beta, thrust, normal = branch.at(alpha)
    carried = "" if reached else (f" (the alpha limit, where lift and thrust "
                                  f"carry only {100 * normal / branch.weight:.3g} % of the effective weight)")
    if not P.throttle_min <= beta <= P.throttle_max:
        raise throttle_error(beta, alpha, P, V, h, gamma, carried)
    if not reached:
        raise TrimInfeasibleError(
            "alpha_limit", f"no trim within the model's domain at {at}: even at the alpha limit "
            f"+-{math.degrees(ALPHA_LIMIT):.4g} deg lift and thrust carry only {100 * normal / branch.weight:.3g} % "
            f"of the effective weight {abs(branch.weight):.4g} N (q_bar = {branch.qbar:.4g} Pa, throttle "
            f"beta = {beta:.4g})")
    dM = branch.control_moment_needed(alpha, beta)
    E = branch.qS * P.mean_chord * P.elevator_coefficient * float(branch.e["c_e"])
    nozzle_authority = thrust * P.nozzle_arm
    if mode == "kappa":
        delta_e, nozzle_moment = (1 - kappa) * dM / E, kappa * dM
    elif mode == "fixed_elevator":
        delta_e, nozzle_moment = share, dM - E * share
    else:
        delta_e, nozzle_moment = (dM - nozzle_authority * math.sin(share)) / E, nozzle_authority * math.sin(share)
    here = f"{at}, alpha = {math.degrees(alpha):.3f} deg"
    if abs(delta_e) > P.elevator_limit:
        raise TrimInfeasibleError("elevator_limit", f"trim elevator delta_e = {math.degrees(delta_e):.3f} deg exceeds "
                                  f"its limit +-{math.degrees(P.elevator_limit):g} deg at {here}")
    ratio = nozzle_moment / nozzle_authority
    if not abs(ratio) < 1:
        raise TrimInfeasibleError(
            "nozzle_authority", f"|nozzle moment / (T l)| = {abs(ratio):.3g} > 1 at {here}: the nozzle cannot "
            f"supply {'kappa = %g of ' % kappa if mode == 'kappa' else ''}the trim moment (arcsin of eq. (35) undefined)")
    if abs(math.asin(ratio)) > P.nozzle_limit:
        raise TrimInfeasibleError("nozzle_limit", f"trim nozzle phi = {math.degrees(math.asin(ratio)):.3f} deg exceeds "
                                  f"its limit +-{math.degrees(P.nozzle_limit):g} deg at {here}")
