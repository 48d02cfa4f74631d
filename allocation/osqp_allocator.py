"""The allocation QP of :mod:`allocation.qp` solved by OSQP: one problem set up once, updated and warm-started.

The problem data (box, preferred split, scaling, saturation flags) and the exact active-set
solution live in :mod:`allocation.qp`; this module only drives OSQP on them (see the "Solvers"
section of that module's docstring for the accuracy and fallback behaviour).
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from hsv_casadi.core.errors import InputRangeError
from hsv_casadi.core.params import VehicleParams

from .closed_form import closed_form_allocation_function
from .qp import (_BOUND_TOL, _PY, QPAllocatorSettings, _command, _constants, _enumerate, _line_minimizers, _problem,
                 _saturation_flags)

__all__ = ["QPAllocationResult", "QPAllocator"]


@dataclass(frozen=True)
class QPAllocationResult:
    """Output of :meth:`QPAllocator.allocate`.

    Attributes
    ----------
    delta_e, phi : float
        Commanded deflections, rad; always inside the position and rate box.
    achieved_moment : float
        q_bar S c_bar c_e delta_e + T l sin(phi), N m (eq. (2), nominal c_e).
    moment_error : float
        achieved_moment - delta_M, N m.
    status : str
        OSQP's status text (``"solved"`` unless ``fallback``).
    fallback : bool
        True if OSQP did not solve and the safe command (clipped eq. (35), then clipped to the
        rate box) was returned.
    iterations : int
        OSQP ADMM iterations.
    saturated_elevator, saturated_nozzle : bool
        On a binding bound (module docstring); for the fallback: eq. (35) was clipped.
    repaired : bool
        OSQP said "solved" but its answer failed the KKT check; the exact solution was returned.
    """

    delta_e: float
    phi: float
    achieved_moment: float
    moment_error: float
    status: str
    fallback: bool
    iterations: int
    saturated_elevator: bool
    saturated_nozzle: bool
    repaired: bool = False


class _NullWriter:
    """Swallows text (stands in for sys.stdout while OSQP solves)."""

    def write(self, text: str) -> int:
        return len(text)

    def flush(self) -> None:
        pass


_NULL = _NullWriter()
_OSQP_SOLVED = osqp.SolverStatus.OSQP_SOLVED


def _polish_and_verify(C, p, de: float, s: float, P_q) -> tuple:
    """(delta_e, s, verified): the minimizer on the active set of (de, s), and whether it satisfies KKT.

    A variable equal to a bound of its box is held there, the others minimize J exactly
    (closed form).  The result is the unique minimizer of the strictly convex J iff every free
    variable lies inside its box and, for every held one, the minimizer of J in that variable
    (the other held) lies on or beyond its bound (no descent into the box), both to 1e-9 of the
    position limit.
    """
    P00, P01, P11, q0, q1 = P_q
    e_held = de == p.de_lo or de == p.de_hi
    s_held = s == p.s_lo or s == p.s_hi
    if not (e_held or s_held):
        det = P00 * P11 - P01 * P01  # P v = -q: the empty-active-set polish
        de, s = (-q0 * P11 + q1 * P01) / det, (-q1 * P00 + q0 * P01) / det
    elif e_held and not s_held:
        s = _line_minimizers(C, p, de, s)[1]
    elif s_held and not e_held:
        de = _line_minimizers(C, p, de, s)[0]
    tol_e, tol_s = _BOUND_TOL * C.de_max, _BOUND_TOL * C.s_max
    de_free, s_free = _line_minimizers(C, p, de, s)

    def kkt(v, free, lo, hi, held, tol):
        if lo == hi:
            return v == lo
        if not held:
            return lo - tol <= v <= hi + tol
        return free >= hi - tol if v == hi else free <= lo + tol

    verified = kkt(de, de_free, p.de_lo, p.de_hi, e_held, tol_e) and kkt(s, s_free, p.s_lo, p.s_hi, s_held, tol_s)
    return de, s, verified


def _scalar(name: str, value, lo: float, hi: float, unit: str, lo_open: bool = False) -> float:
    """``float(value)`` or :class:`InputRangeError` naming ``name`` and the valid range (fast scalar path)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputRangeError(f"{name} must be a real number, got {value!r}") from None
    if not (math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi):
        bracket = "(" if lo_open else "["
        raise InputRangeError(f"{name} = {v!r} {unit} is outside the valid range {bracket}{lo:g}, {hi:g}] {unit} "
                              f"(finite)".replace("  ", " "))
    return v


class QPAllocator:
    """Rate- and position-limited allocation solved by OSQP (one problem, set up once).

    Parameters
    ----------
    params : VehicleParams
        S, c_bar, nominal c_e, l and the position limits.
    settings : QPAllocatorSettings
        Rate limits, limit overrides, weights and OSQP settings.

    Attributes
    ----------
    params : VehicleParams
        The vehicle the problem was set up for (as given).
    settings : QPAllocatorSettings
        Its settings (as given).
    solve_count : int
        Calls of :meth:`allocate` (each one OSQP solve).
    fallback_count : int
        Calls that returned the safe fallback command.
    repair_count : int
        Calls where OSQP reported "solved" but its point, polished on its active set, failed the KKT
        check; the exact active-set solution (:mod:`allocation.qp`) was returned instead.
    solver : osqp.OSQP
        The one OSQP problem (set up in the constructor, only updated afterwards).

    Notes
    -----
    Not thread-safe: one OSQP workspace, and ``sys.stdout`` is swapped during each solve when
    ``settings.suppress_solver_output`` (OSQP 1.x prints "Polishing not needed ..." through
    Python's stdout even with ``verbose=False``, osqp issue 785).

    Authorities many orders of magnitude apart (e.g. T l ~ 1e-6 N m, just above the zero-authority
    guard, next to E de_max ~ 1e7 N m) make s* = kappa Delta M / (T l) huge and the QP too badly
    scaled for OSQP; it then typically reaches ``max_iter`` and the fallback is returned.  Flight
    values (T >= 1e3 N, q_bar >= 1e2 Pa) and exact zeros are fine; the exact solvers handle all.
    """

    def __init__(self, params: VehicleParams = VehicleParams(),
                 settings: QPAllocatorSettings = QPAllocatorSettings()):
        self.params = params
        self.settings = settings
        self._C = _constants(params, settings)
        # Safe command: eq. (35) clipped to the effective position limits (reused, not re-derived).
        self._closed_form = closed_form_allocation_function(
            params.replace(elevator_limit=self._C.de_max, nozzle_limit=self._C.phi_max), settings.guards)
        self.solve_count = 0
        self.fallback_count = 0
        self.repair_count = 0
        # P upper triangle, CSC order [P00, P01, P11]; dense pattern fixed so that update(Px=...) fits.
        P = sp.csc_matrix((np.array([1.0, 0.5, 1.0]), np.array([0, 0, 1]), np.array([0, 1, 3])), shape=(2, 2))
        A = sp.csc_matrix((np.ones(2), np.array([0, 1]), np.array([0, 1, 2])), shape=(2, 2))
        self.solver = osqp.OSQP()
        self.solver.setup(P=P, q=np.zeros(2), A=A, l=-np.ones(2), u=np.ones(2), verbose=False,
                          eps_abs=settings.eps_abs, eps_rel=settings.eps_rel, max_iter=settings.max_iter,
                          polishing=settings.polish, scaled_termination=settings.scaled_termination,
                          warm_starting=True)  # polishing: osqp 1.x name of 'polish'

    def allocate(self, delta_M, kappa, dynamic_pressure, thrust, delta_e_prev, phi_prev, dt) -> QPAllocationResult:
        """Solve one allocation QP (OSQP ``update`` + warm-started ``solve``).

        Parameters
        ----------
        delta_M : float
            Commanded control moment Delta M (eq. (34)), N m, finite.
        kappa : float
            Preferred nozzle share of Delta M, in [0, 1] (eq. (35)).
        dynamic_pressure : float
            q_bar, Pa, finite and >= 0.
        thrust : float
            T, N, finite and >= 0.
        delta_e_prev : float
            Elevator deflection of the previous sample, rad, finite (may lie outside the limits).
        phi_prev : float
            Nozzle deflection of the previous sample, rad, finite (may lie outside the limits).
        dt : float
            Sample period, s, finite and > 0.

        Returns
        -------
        QPAllocationResult
            Always inside the position and rate box, also on fallback.

        Raises
        ------
        InputRangeError
            If an argument is NaN, infinite or out of range; the message names it.
        """
        inf = math.inf
        dM = _scalar("delta_M", delta_M, -inf, inf, "N m")
        k = _scalar("kappa", kappa, 0.0, 1.0, "")
        qbar = _scalar("dynamic_pressure", dynamic_pressure, 0.0, inf, "Pa")
        T = _scalar("thrust", thrust, 0.0, inf, "N")
        de0 = _scalar("delta_e_prev", delta_e_prev, -inf, inf, "rad")
        phi0 = _scalar("phi_prev", phi_prev, -inf, inf, "rad")
        h = _scalar("dt", dt, 0.0, inf, "s", lo_open=True)
        C = self._C
        p = _problem(_PY, C, dM, k, qbar, T, de0, phi0, h)

        # J = 1/2 v'Pv + q'v + const with P = 2 (w_M c c' + diag(w1, w2)), q = -2 (w_M m c + W v*).
        P00 = 2.0 * (C.wm * p.c1 * p.c1 + C.w1)
        P01 = 2.0 * C.wm * p.c1 * p.c2
        P11 = 2.0 * (C.wm * p.c2 * p.c2 + C.w2)
        q0 = -2.0 * (C.wm * p.m * p.c1 + C.w1 * p.de_star)
        q1 = -2.0 * (C.wm * p.m * p.c2 + C.w2 * p.s_star)
        lo, hi = np.array([p.de_lo, p.s_lo]), np.array([p.de_hi, p.s_hi])
        self.solver.update(Px=np.array([P00, P01, P11]), q=np.array([q0, q1]), l=lo, u=hi)
        if self.settings.suppress_solver_output:
            saved, sys.stdout = sys.stdout, _NULL
            try:
                res = self.solver.solve(raise_error=False)  # explicit: the status is checked below
            finally:
                sys.stdout = saved
        else:
            res = self.solver.solve(raise_error=False)
        self.solve_count += 1

        info = res.info
        x = res.x
        ok = info.status_val == _OSQP_SOLVED and x is not None and math.isfinite(x[0]) and math.isfinite(x[1])
        repaired = False
        if ok:
            de, s = float(x[0]), float(x[1])
            # Snap to bounds within the tolerance: that is OSQP's active set.
            tol_e, tol_s = _BOUND_TOL * C.de_max, _BOUND_TOL * C.s_max
            de = p.de_lo if de <= p.de_lo + tol_e else p.de_hi if de >= p.de_hi - tol_e else de
            s = p.s_lo if s <= p.s_lo + tol_s else p.s_hi if s >= p.s_hi - tol_s else s
            # ADMM leaves ~eps * cond(P) in the weak direction, and OSQP's own polish may be skipped, fail,
            # or start from a wrong active set: polish on that active set here and accept the point only if
            # it passes the KKT check (then it is the unique minimizer); otherwise return the exact
            # active-set solution and count it.
            de, s, verified = _polish_and_verify(C, p, de, s, (P00, P01, P11, q0, q1))
            if not verified:
                repaired = True
                self.repair_count += 1
                de, s = _enumerate(_PY, C, p)
            sat_e, sat_n = _saturation_flags(_PY, C, p, de, s)
            de, phi, achieved = _command(_PY, C, p, de, s, qbar, T)
        else:
            self.fallback_count += 1
            de_cf, phi_cf, _, _, se, sn = (float(o) for o in self._closed_form(dM, k, qbar, T))
            # Clipped eq. (35) is inside the position box; clip it into the rate box as well.
            de = min(max(de_cf, p.de_lo), p.de_hi)
            phi = min(max(phi_cf, p.phi_lo), p.phi_hi)
            achieved = qbar * C.effectiveness_per_qbar * de + T * C.nozzle_arm * math.sin(phi)
            sat_e, sat_n = se > 0.5 or de != de_cf, sn > 0.5 or phi != phi_cf
        # The clip in _command guarantees this; a violated limit must never leave the allocator silently.
        if not (p.de_lo <= de <= p.de_hi and p.phi_lo <= phi <= p.phi_hi):
            raise AssertionError(f"allocation outside its box: delta_e = {de!r} not in [{p.de_lo!r}, {p.de_hi!r}] "
                                 f"or phi = {phi!r} not in [{p.phi_lo!r}, {p.phi_hi!r}]")
        return QPAllocationResult(de, phi, achieved, achieved - dM, str(info.status), not ok, int(info.iter),
                                  bool(sat_e), bool(sat_n), repaired)
