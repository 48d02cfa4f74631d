"""The L1-norm condition (18) of the pitch loop: ||G_theta||_L1 L_chi < 1 with G_theta of eq. (19).

Design-time analysis (``hsv l1-check``), kept apart from the controller so that a simulation does not
import its solver dependencies.
"""
from __future__ import annotations

from typing import NamedTuple, Optional

import numpy as np

from hsv_casadi.core.errors import InputRangeError
from hsv_casadi.core.l1_norm import l1_norm
from hsv_casadi.core.lti import StateSpace, check_hurwitz, tf_to_minimal_ss
from hsv_casadi.core.validation import check_finite_number as _finite

from .design import E1_THETA, E2_THETA, K_THETA, OMEGA_C_THETA, C_filter, D_theta, pitch_loop, pitch_reference_model


class L1Condition(NamedTuple):
    """Result of :func:`l1_condition`.

    Attributes
    ----------
    g_norm : float
        ||G_theta||_L1 of eq. (19).
    max_L_chi : float
        1 / ||G_theta||_L1: condition (18) holds for every L_chi strictly below it.
    holds : bool or None
        Whether (18), ||G_theta||_L1 L_chi < 1, holds for the L_chi given; None if none was given.
    """

    g_norm: float
    max_L_chi: float
    holds: Optional[bool]


def G_theta(e1: float = E1_THETA, e2: float = E2_THETA, k: float = K_THETA,
            omega_c: float = OMEGA_C_THETA, D: Optional[tuple] = None) -> StateSpace:
    """State space of ``G_theta(s) = H_theta(s) (1 - C_theta(s))``, eq. (19).

    ``H_theta = (s I - A_m,theta)^{-1} b_theta`` (eq. (13)) has two outputs, the
    responses of theta and q; so has G_theta (one input).  ``1 - C_theta`` is
    ``D_den / (D_den + k D_num)`` with D_theta of eq. (20) and F_M = 1; it is
    realized minimally and put in series before H_theta (order 4 + 2 = 6).

    Parameters
    ----------
    e1, e2 : float
        Reference model of eq. (13) (see :func:`pitch_reference_model`).
    k : float
        k_theta of eq. (20).
    omega_c : float
        omega_c,theta of eq. (20), rad/s.
    D : (num, den), optional
        D_theta(s) itself (a loop design's ``D_num``, ``D_den``) instead of eq. (20) at ``omega_c`` (which is then
        not used).

    Returns
    -------
    A (6, 6), B (6, 1), C (2, 6), D (2, 1) : ndarray
        Outputs ``[theta, q]``.
    """
    A_m, b, _ = pitch_reference_model(e1, e2)
    check_hurwitz("A_m,theta", A_m)
    Cn, Cd = C_filter(k, *(D_theta(omega_c) if D is None else D))
    Af, Bf, Cf, Df = tf_to_minimal_ss(np.polysub(Cd, Cn), Cd)
    nf = Af.shape[0]
    A = np.block([[Af, np.zeros((nf, 2))], [np.outer(b, Cf[0]), A_m]])
    B = np.vstack([Bf, b.reshape(2, 1) * Df[0, 0]])
    C = np.hstack([np.zeros((2, nf)), np.eye(2)])
    return A, B, C, np.zeros((2, 1))


def l1_condition(L_chi: Optional[float] = None, *, e1: float = E1_THETA, e2: float = E2_THETA,
                 k: float = K_THETA, omega_c: float = OMEGA_C_THETA) -> L1Condition:
    """The L1-norm condition ``||G_theta||_L1 L_chi < 1`` of eq. (18) for the pitch loop.

    Parameters
    ----------
    L_chi : float, optional
        Lipschitz-type bound L_chi of eq. (19), >= 0.
    e1, e2, k, omega_c :
        Design of eqs. (13), (20); defaults are the paper's (-1.3, -1.8, 3, 6).

    Returns
    -------
    L1Condition
        ``(g_norm, max_L_chi, holds)``; the inequality is strict, so ``max_L_chi``
        itself is a supremum, not an admissible value.
    """
    g = l1_norm(*G_theta(e1, e2, k, omega_c))
    return L1Condition(g, 1.0 / g, _holds(g, L_chi))


def _holds(g: float, L_chi: Optional[float]) -> Optional[bool]:
    if L_chi is None:
        return None
    L = _finite("L_chi", L_chi)
    if L < 0:
        raise InputRangeError(f"L_chi must be >= 0, got {L:g}")
    return bool(g * L < 1.0)


def loop_condition(loop, L_chi: Optional[float] = None) -> L1Condition:
    """:func:`l1_condition` of a pitch :class:`LoopDesign` as built: its A_m, k_theta and D_theta(s).

    G_theta (19) is the paper's structure: A_m = [[0, 1], [e1, e2]], b = [0, 1], c = [1, 0]; another raises
    InputRangeError."""
    A = np.array(loop.A_m)
    if A.shape != (2, 2) or tuple(A[0]) != (0.0, 1.0) or tuple(loop.b) != (0.0, 1.0) or tuple(loop.c) != (1.0, 0.0):
        raise InputRangeError(f"pitch loop: (18) is checked for A_m = [[0, 1], [e1, e2]], b = [0, 1], c = [1, 0]; "
                              f"got A_m = {A.tolist()}, b = {list(loop.b)}, c = {list(loop.c)}")
    g = l1_norm(*G_theta(A[1, 0], A[1, 1], loop.feedback_gain, D=(np.array(loop.D_num), np.array(loop.D_den))))
    return L1Condition(g, 1.0 / g, _holds(g, L_chi))


def pitch_loop_check(L_chi: Optional[float] = None, settings=None) -> dict:
    """``hsv l1-check`` for the paper's ``l1`` controller: condition (18) of its pitch loop.

    Parameters
    ----------
    L_chi : float, optional
        L_chi to check (default: the largest |bound| of the chi_hat projection set of the pitch loop).
    settings : ControllerSettings, optional
        Supplies the pitch loop design (default: the paper's).

    Returns
    -------
    dict
        ``document`` (JSON-ready numbers), ``lines`` (the text report) and ``passed``.
    """
    loop = pitch_loop() if settings is None else settings.pitch
    bound = L_chi if L_chi is not None else max(abs(b) for b in loop.bounds.chi)
    cond = loop_condition(loop, bound)
    doc = {"G_theta_L1_norm": cond.g_norm, "L_chi": bound, "L_chi_source": "--L-chi" if L_chi is not None
           else "projection bound of chi_hat (pitch loop)", "max_L_chi": cond.max_L_chi,
           "product": cond.g_norm * bound, "condition_18_holds": bool(cond.holds)}
    lines = ["L1-norm condition (18) of the pitch loop: ||G_theta||_L1 * L_chi < 1",
             f"  ||G_theta||_L1 = {cond.g_norm:.6f}   (G_theta = H_theta (1 - C_theta), eq. (19))",
             f"  L_chi          = {bound:g}   ({doc['L_chi_source']})",
             f"  product        = {doc['product']:.4f}  -> (18) {'holds' if cond.holds else 'FAILS'}",
             f"  largest admissible L_chi = {cond.max_L_chi:.4f}"]
    return {"document": doc, "lines": lines, "passed": bool(cond.holds)}
