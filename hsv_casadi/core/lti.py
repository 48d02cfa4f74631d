"""Offline LTI tools: Lyapunov matrix, DC gain, minimal realization, exact ZOH, L1 norm, filter cascades.

Plain NumPy/SciPy, run once at design time; their results enter the controllers as constants.
SciPy's ``expm`` and Lyapunov solver are called through :mod:`.linalg_memo` (the same bits, memoized
on disk), so that ``hsv simulate`` does not import SciPy.
Conventions: SI units; polynomials are 1-D arrays of coefficients, highest power of s first;
a state-space system is the tuple ``(A, B, C, D)`` of 2-D float arrays.  ``scipy.signal`` is
not imported (its import costs ~1 s of start-up): the controller-canonical form is built here.
"""
from __future__ import annotations

import math

import numpy as np

from . import linalg_memo
from .errors import InputRangeError
from .validation import check_matrix as _matrix, check_polynomial as _poly, check_positive as _positive
from .validation import check_dt, check_state_space as _state_space, check_vector as _vector

Poly = tuple[np.ndarray, np.ndarray]
StateSpace = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def check_hurwitz(name: str, A: np.ndarray) -> np.ndarray:
    eig = np.linalg.eigvals(A)
    if A.size and not np.max(eig.real) < 0:
        raise InputRangeError(f"{name} must be Hurwitz (all eigenvalues with negative real part); "
                              f"its eigenvalues are {np.array2string(eig, precision=4)}")
    return eig


def lyapunov_P(A_m, Q=None) -> np.ndarray:
    """Solution P of ``A_m^T P + P A_m = -Q`` (after eq. (15)).

    Parameters
    ----------
    A_m : (n, n) array_like or float
        Hurwitz reference-model matrix (eq. (13); scalar A_m,gamma and A_m,V for
        eqs. (23), (30)).
    Q : (n, n) array_like or float, optional
        Symmetric positive definite; the paper leaves it free, default identity.

    Returns
    -------
    (n, n) ndarray
        Symmetric positive definite P (symmetrised to remove rounding asymmetry).

    Raises
    ------
    InputRangeError (a ValueError)
        If A_m is not square or not Hurwitz, or Q is not symmetric positive definite.
    """
    A = _matrix("A_m", A_m)
    n = A.shape[0]
    if A.shape != (n, n):
        raise InputRangeError(f"A_m must be square, got shape {A.shape}")
    Q = np.eye(n) if Q is None else _matrix("Q", Q, (n, n))
    check_hurwitz("A_m", A)
    if not np.allclose(Q, Q.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(Q).max())):
        raise InputRangeError("Q must be symmetric")
    q_eig = np.linalg.eigvalsh(Q)
    if not q_eig.min() > 0:
        raise InputRangeError(f"Q must be positive definite; its smallest eigenvalue is {q_eig.min():g}")
    # SciPy solves a X + X a^H = q; with a = A_m^T and q = -Q that is A_m^T P + P A_m = -Q.
    P = linalg_memo.solve_continuous_lyapunov(A.T, -Q)
    return 0.5 * (P + P.T)


def feedforward_gain(A_m, b, c) -> float:
    """Feedforward gain ``k_g = -1 / (c^T A_m^{-1} b)`` (defined after eq. (16)).

    It makes the reference model's DC gain from ``k_g r`` to ``y = c^T x`` one;
    e.g. eq. (13) gives ``k_g,theta = -e1 = 1.3``, the numerator of eq. (22).

    Parameters
    ----------
    A_m : (n, n) array_like or float
        Reference-model matrix (nonsingular).
    b, c : (n,) array_like or float
        Input and output vectors.

    Returns
    -------
    float

    Raises
    ------
    InputRangeError
        If A_m is singular or ``c^T A_m^{-1} b = 0`` (no DC gain to invert).
    """
    A = _matrix("A_m", A_m)
    n = A.shape[0]
    if A.shape != (n, n):
        raise InputRangeError(f"A_m must be square, got shape {A.shape}")
    b, c = _vector("b", b, n), _vector("c", c, n)
    try:
        dc = float(c @ np.linalg.solve(A, b))
    except np.linalg.LinAlgError:
        raise InputRangeError("A_m is singular; k_g = -1/(c^T A_m^-1 b) is undefined") from None
    if dc == 0.0 or not math.isfinite(dc):
        raise InputRangeError(f"c^T A_m^-1 b = {dc:g}; k_g = -1/(c^T A_m^-1 b) is undefined")
    return -1.0 / dc


# ---------------------------------------------------------------------------
# Filters and realizations
# ---------------------------------------------------------------------------

def _staircase(A: np.ndarray, B: np.ndarray, tol: float) -> tuple[np.ndarray, int]:
    """Orthogonal Q whose first ``nc`` columns span the controllable subspace of (A, B).

    The controllability staircase (Van Dooren / Varga): an SVD of the current
    input block splits off the states it reaches; the coupling from those into
    the rest is the next input block.  Orthogonal steps only, so no powers of A
    (the Kalman matrix is hopelessly ill-conditioned for companion forms).
    """
    n = A.shape[0]
    Qt, At = np.eye(n), A.copy()
    threshold = tol * max(np.linalg.norm(A), np.linalg.norm(B), np.finfo(float).tiny)
    nc, block = 0, B
    while nc < n and block.size:
        U, s, _ = np.linalg.svd(block)
        r = int(np.sum(s > threshold))
        if r == 0:
            break
        T = np.eye(n)
        T[nc:, nc:] = U
        At, Qt = T.T @ At @ T, Qt @ T
        block = At[nc + r:, nc:nc + r]
        nc += r
    return Qt, nc


def _minimal(A: np.ndarray, B: np.ndarray, C: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Remove uncontrollable, then unobservable states (two staircases, the second on the dual)."""
    if A.shape[0] == 0:
        return A, B, C
    Qc, nc = _staircase(A, B, tol)
    A, B, C = (Qc.T @ A @ Qc)[:nc, :nc], (Qc.T @ B)[:nc], (C @ Qc)[:, :nc]
    if nc == 0:
        return A, B, C
    Qo, no = _staircase(A.T, C.T, tol)
    return (Qo.T @ A @ Qo)[:no, :no], (Qo.T @ B)[:no], (C @ Qo)[:, :no]


def _controller_canonical(num: np.ndarray, den: np.ndarray) -> StateSpace:
    """Controller-canonical realization of a proper SISO ``num/den`` (``scipy.signal.tf2ss``'s form and arithmetic)."""
    num, den = num / den[0], den / den[0]
    num = np.concatenate([np.zeros(den.size - num.size), num])
    k = den.size
    A = np.vstack([-den[1:].reshape(1, -1), np.eye(k - 2, k - 1)])
    B = np.eye(k - 1, 1)
    C = (num[1:] - num[0] * den[1:]).reshape(1, -1)
    return A, B, C, np.array([[num[0]]])


def tf_to_minimal_ss(num, den, tol: float = 1e-9) -> StateSpace:
    """Minimal state-space realization ``(A, B, C, D)`` of ``num(s)/den(s)``.

    :func:`_controller_canonical` gives the controller-canonical form, which is
    controllable but unobservable by one state per root common to ``num`` and
    ``den``.  Those states are then removed with an orthogonal observability
    staircase (and a controllability one, for generality), rank decisions at
    ``tol`` times the norm of the matrices.  This is used instead of cancelling
    roots numerically: roots of repeated factors such as ``(s + omega_c)^3`` in
    eqs. (20), (26) are only accurate to ~eps^(1/3), which makes a
    root-matching tolerance fragile.  The order of the result is the McMillan
    degree of the transfer function.

    Parameters
    ----------
    num, den : array_like
        Polynomial coefficients, highest power first; ``deg num <= deg den``.
    tol : float
        Relative rank tolerance of the staircase.

    Returns
    -------
    A (n, n), B (n, 1), C (1, n), D (1, 1) : ndarray
    """
    num, den = _poly("num", num), _poly("den", den)
    tol = _positive("tol", tol)
    if num.size > den.size:
        raise InputRangeError(f"num/den must be proper: deg num = {num.size - 1} > deg den = {den.size - 1}")
    if den.size == 1:  # static gain
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), (num / den[0]).reshape(1, 1)
    A, B, C, D = _controller_canonical(num, den)
    A, B, C = _minimal(A, B, C, tol)
    return A, B, C, D.reshape(1, 1)


def discretize(A, B, C, D, dt: float) -> StateSpace:
    """Exact zero-order-hold discretization ``(Ad, Bd, Cd, Dd)`` at step ``dt`` (s).

    ``expm([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]]``, i.e. ``Ad = e^{A dt}``,
    ``Bd = int_0^dt e^{A t} dt B``; C and D are unchanged.

    Parameters
    ----------
    A, B, C, D : array_like
        Continuous-time state-space matrices.
    dt : float
        Sample time, s, > 0.

    Returns
    -------
    Ad, Bd, Cd, Dd : ndarray
    """
    A, B, C, D = _state_space(A, B, C, D)
    dt = _positive("dt", dt)
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = linalg_memo.expm(M * dt)
    return E[:n, :n], E[:n, n:], C.copy(), D.copy()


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


def zoh_discretize(A: np.ndarray, B: np.ndarray, dt: float):
    """Exact zero-order-hold discretization (Ad, Bd) of x_dot = A x + B u: :func:`discretize`."""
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
