"""The L1 norm of a stable LTI system (the integral of the absolute impulse response), for condition (18).

Design-time only (``hsv l1-check``): it imports ``scipy.optimize``, which the simulation path does not need.
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np
import scipy.linalg
import scipy.optimize

from .errors import InputRangeError
from .lti import _minimal, check_hurwitz
from .validation import check_positive as _positive
from .validation import check_state_space as _state_space


_TAYLOR_TERMS = 24  # with ||A h|| <= 1/4, the remainder 4^-24/24! is far below rounding
_CHUNK = 512  # steps per vectorised block


def l1_norm(A, B, C, D, t_final: Optional[float] = None, *, rtol: float = 1e-10, atol: float = 1e-14,
            max_steps: int = 2_000_000, tol: float = 1e-9) -> float:
    r"""L1 norm (peak-to-peak gain) of a stable LTI system.

    SISO: ``||G||_L1 = int_0^inf |g(t)| dt + |D|`` with ``g(t) = C e^{At} B``.
    MIMO: the induced infinity-norm, ``max_i sum_j ||G_ij||_L1`` (max over outputs
    of the sum over inputs of the entries' L1 norms).

    Parameters
    ----------
    A, B, C, D : array_like
        State-space matrices; A of shape (0, 0) for a static gain.
    t_final : float, optional
        If given, integrate over ``[0, t_final]`` only and add no tail (the
        finite-horizon norm); A then need not be Hurwitz.
    rtol, atol : float
        Tail tolerance (relative to the norm, absolute).
    max_steps : int
        Guard against (nearly) marginally stable systems.
    tol : float
        Rank tolerance of the minimal-realization step.

    Returns
    -------
    float

    Raises
    ------
    InputRangeError
        If the minimal part of A is not Hurwitz (infinite L1 norm) and no
        ``t_final`` is given, or ``max_steps`` is exceeded.

    Notes
    -----
    Hidden (uncontrollable/unobservable) modes are removed first (they do not
    contribute and may be unstable); A is then diagonally balanced and the
    impulse response is propagated exactly on a grid of step
    ``h = 0.25/||A||_2``.  On each step the integral of g is exact
    (``C int_0^h e^{At} dt x_k`` from one matrix exponential).  Where g changes
    sign between grid points, the zero is located on the step's Taylor series
    (24 terms, converged to rounding since ``||A h|| <= 1/4``) and the two parts
    are integrated exactly.  The only quadrature error left is a pair of sign
    changes inside one step (a lobe narrower than the fastest time scale
    ``1/||A||``), which is not detected.

    Truncation: with ``alpha = min(-Re lambda(A))`` and W_i solving
    ``(A + alpha/2)^T W_i + W_i (A + alpha/2) = -c_i^T c_i``, Cauchy-Schwarz gives
    the rigorous tail bound

    .. math:: \int_T^\infty |c_i e^{At} b_j|\,dt \le \sqrt{x_j(T)^T W_i\, x_j(T) / \alpha},
              \quad x_j(T) = e^{AT} b_j.

    Integration stops at the first block end T where the summed bounds are
    ``<= rtol * ||G||_L1 + atol`` for every output, so the result is low by at
    most that (plus rounding).
    """
    A, B, C, D = _state_space(A, B, C, D)
    rtol, atol = _positive("rtol", rtol), _positive("atol", atol)
    if t_final is not None:
        t_final = _positive("t_final", t_final)
    static = np.abs(D).sum(axis=1)
    A, B, C = _minimal(A, B, C, _positive("tol", tol))
    n, p, m = A.shape[0], C.shape[0], B.shape[1]
    if n == 0 or p == 0 or m == 0:
        return float(static.max()) if static.size else 0.0
    eig = np.linalg.eigvals(A)
    if t_final is None:
        check_hurwitz("the minimal part of A (finite L1 norm)", A)

    # Diagonal balancing keeps ||A|| -- hence the step count -- from being set by bad scaling.
    A, T = scipy.linalg.matrix_balance(A, permute=False)
    t = np.diag(T)
    B, C = B / t[:, None], C * t[None, :]
    h = 0.25 / max(np.linalg.norm(A, 2), np.finfo(float).tiny)
    if t_final is not None:
        total_steps = max(1, math.ceil(t_final / h))
        if total_steps > max_steps:
            raise InputRangeError(f"t_final = {t_final:g} s needs {total_steps} steps of {h:g} s, "
                                  f"more than max_steps = {max_steps}")
        h = t_final / total_steps
    else:
        total_steps = max_steps
        alpha = -float(np.max(eig.real))
        As = A + 0.5 * alpha * np.eye(n)
        W = [scipy.linalg.solve_continuous_lyapunov(As.T, -np.outer(C[i], C[i])) for i in range(p)]

    M = np.zeros((2 * n, 2 * n))
    M[:n, :n], M[:n, n:] = A * h, np.eye(n) * h
    E = scipy.linalg.expm(M)
    Phi, Gam = E[:n, :n], E[:n, n:]  # e^{Ah}, int_0^h e^{At} dt
    powers = np.empty((_CHUNK + 1, n, n))
    powers[0] = np.eye(n)
    for j in range(_CHUNK):
        powers[j + 1] = Phi @ powers[j]
    CG, Ah = C @ Gam, A * h

    acc = np.zeros((p, m))
    x0 = B.copy()
    done = 0
    while done < total_steps:
        K = min(_CHUNK, total_steps - done)
        X = np.einsum("kab,bj->kaj", powers[:K + 1], x0)  # (K+1, n, m) states at the grid points
        G = np.einsum("ia,kaj->kij", C, X)  # (K+1, p, m) impulse response
        I = np.einsum("ia,kaj->kij", CG, X[:-1])  # (K, p, m) exact integral over each step
        crossing = G[:-1] * G[1:] < 0
        acc += np.where(crossing, 0.0, np.abs(I)).sum(axis=0)
        for k, i, j in zip(*np.nonzero(crossing)):
            acc[i, j] += _split_step(Ah, C[i], X[k, :, j], I[k, i, j], h)
        x0 = X[K]
        done += K
        if t_final is None:
            tail = np.array([[math.sqrt(max(float(x0[:, j] @ W[i] @ x0[:, j]), 0.0) / alpha) for j in range(m)]
                             for i in range(p)]).sum(axis=1)
            if np.all(tail <= rtol * float((acc.sum(axis=1) + static).max()) + atol):
                break
    else:
        if t_final is None:
            raise InputRangeError(f"l1_norm did not reach its tail tolerance in max_steps = {max_steps} steps "
                                  f"(slowest decay rate {alpha:g} 1/s)")
    return float((acc.sum(axis=1) + static).max())


def _split_step(Ah: np.ndarray, c: np.ndarray, x: np.ndarray, integral: float, h: float) -> float:
    """int |c e^{A tau} x| over one step [0, h] on which the sign changes once."""
    coef = np.empty(_TAYLOR_TERMS)  # g(u h) = sum coef_j u^j, u in [0, 1]
    v = x.copy()
    for j in range(_TAYLOR_TERMS):
        coef[j] = c @ v
        v = Ah @ v / (j + 1)
    g = np.polynomial.Polynomial(coef)
    g0, g1 = g(0.0), g(1.0)
    if not g0 * g1 < 0:  # rounding disagrees with the grid values about the sign change
        return abs(integral)
    u = scipy.optimize.brentq(g, 0.0, 1.0, xtol=1e-15, rtol=4 * np.finfo(float).eps)
    left = h * g.integ()(u)
    return abs(left) + abs(integral - left)
