"""Building blocks of the three L1 adaptive loops (paper eqs. (12)-(33)).

Each loop of the paper (pitch eqs. (12)-(20), flight-path angle eqs. (21)-(26),
velocity eqs. (27)-(33)) is made of the same pieces, provided here:

========================  ===========================================================
piece                     functions
========================  ===========================================================
adaptation law (15)       :func:`projection`, :func:`projected_update`,
                          :func:`projected_update_function` (CasADi, code-generatable)
Lyapunov matrix P         :func:`lyapunov_P`
feedforward gain k_g      :func:`feedforward_gain`
filters D(s), C(s)        :func:`D_theta` (20), :func:`D_gamma` (26), :func:`D_V` (33),
                          :func:`C_filter` (17)
realization, ZOH          :func:`tf_to_minimal_ss`, :func:`discretize`
L1-norm condition (18)    :func:`l1_norm`, :func:`G_theta`, :func:`l1_condition`
========================  ===========================================================

The run-time pieces (the projection-based update) are CasADi expressions, so
they embed in larger SX/MX graphs and export to C unchanged.  The design-time
pieces (Lyapunov, filters, L1 norm) are plain NumPy/SciPy: they run once,
offline, and their results enter the controller as constants.

Conventions: SI units and radians; polynomials are 1-D arrays of coefficients,
highest power of s first (the NumPy / ``scipy.signal`` convention); a
state-space system is the tuple ``(A, B, C, D)`` of 2-D float arrays.
"""
from __future__ import annotations

import math
from numbers import Real
from typing import NamedTuple, Optional, Union

import casadi as ca
import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.signal

from .errors import InputRangeError

Symbolic = Union[ca.SX, ca.MX, ca.DM]
Scalar = Union[float, Symbolic]
Poly = tuple[np.ndarray, np.ndarray]
StateSpace = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]

# Design numbers of the paper.
E1_THETA = -1.3  # 1/s^2, eq. (13)
E2_THETA = -1.8  # 1/s, eq. (13)
K_THETA = 3.0  # eq. (20)
OMEGA_C_THETA = 6.0  # rad/s, eq. (20)
K_GAMMA = 12.0  # eq. (26)
OMEGA_C_GAMMA = 1.2  # rad/s, eq. (26)
K_V = 0.1  # eq. (33)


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


# ---------------------------------------------------------------------------
# Input checks
# ---------------------------------------------------------------------------

def _is_number(v) -> bool:
    return isinstance(v, (Real, np.number)) and not isinstance(v, (bool, np.bool_))


def _finite(name: str, v) -> float:
    if not _is_number(v):
        raise InputRangeError(f"{name} must be a real number, got {v!r}")
    x = float(v)
    if not math.isfinite(x):
        raise InputRangeError(f"{name} must be finite, got {x}")
    return x


def _positive(name: str, v) -> float:
    x = _finite(name, v)
    if not x > 0:
        raise InputRangeError(f"{name} must be > 0, got {x:g}")
    return x


def _bounds(theta_min, theta_max) -> tuple[float, float]:
    lo, hi = _finite("theta_min", theta_min), _finite("theta_max", theta_max)
    if not lo < hi:
        raise InputRangeError(f"theta_min ({lo:g}) must be < theta_max ({hi:g})")
    return lo, hi


def _matrix(name: str, a, shape: Optional[tuple[Optional[int], Optional[int]]] = None) -> np.ndarray:
    """``a`` as a finite 2-D float array (scalars become 1x1); ``None`` in ``shape`` is free."""
    m = np.asarray(a, dtype=float)
    if m.ndim < 2:
        m = m.reshape(1, -1) if m.ndim == 1 else m.reshape(1, 1)
    if m.ndim != 2:
        raise InputRangeError(f"{name} must be a matrix, got an array of shape {m.shape}")
    if shape is not None:
        for axis, want in enumerate(shape):
            if want is not None and m.shape[axis] != want:
                raise InputRangeError(f"{name} must have shape {tuple('n' if s is None else s for s in shape)} "
                                      f"consistent with the other matrices, got {m.shape}")
    if not np.all(np.isfinite(m)):
        raise InputRangeError(f"{name} has non-finite entries")
    return m


def _vector(name: str, v, n: int) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.size != n:
        raise InputRangeError(f"{name} must have {n} entries, got {a.size}")
    if not np.all(np.isfinite(a)):
        raise InputRangeError(f"{name} has non-finite entries")
    return a


def _poly(name: str, p) -> np.ndarray:
    a = np.atleast_1d(np.asarray(p, dtype=float))
    if a.ndim != 1 or not np.all(np.isfinite(a)):
        raise InputRangeError(f"{name} must be a 1-D array of finite polynomial coefficients")
    a = np.trim_zeros(a, "f")
    if a.size == 0:
        raise InputRangeError(f"{name} is the zero polynomial")
    return a


def _state_space(A, B, C, D) -> StateSpace:
    """Check an (A, B, C, D) tuple; a system without states has A of shape (0, 0)."""
    A = np.asarray(A, dtype=float)
    n = 0 if A.size == 0 else _matrix("A", A).shape[0]
    A = _matrix("A", A, (n, n)) if n else np.zeros((0, 0))
    D = _matrix("D", D)
    p, m = D.shape
    if n:
        B = np.asarray(B, dtype=float)
        B = _matrix("B", B.reshape(n, -1) if B.ndim == 1 else B, (n, m))
        C = _matrix("C", C, (p, n))
    else:
        B, C = np.zeros((0, m)), np.zeros((p, 0))
    return A, B, C, D


# ---------------------------------------------------------------------------
# Projection-based adaptation, eqs. (15), (24), (31)
# ---------------------------------------------------------------------------

def projection(theta: Scalar, y: Scalar, theta_min: float, theta_max: float, epsilon: float) -> Scalar:
    r"""Smooth projection operator Proj(theta, y) for a scalar estimate, eqs. (15), (24), (31).

    The operator of Hovakimyan & Cao (L1 Adaptive Control Theory, SIAM 2010,
    Definition B.3) with the convex function of that book, re-centred on the
    interval ``[theta_min, theta_max]``.  With centre
    ``theta_c = (theta_max + theta_min)/2`` and half-width
    ``delta = (theta_max - theta_min)/2``,

    .. math::  f(\theta) = \frac{(1+\epsilon)(\theta-\theta_c)^2 - \delta^2}{\epsilon\,\delta^2},
               \qquad
               \mathrm{Proj}(\theta, y) = \begin{cases} y - f(\theta)\,y & f(\theta) > 0
               \ \text{and}\ y f'(\theta) > 0,\\ y & \text{otherwise.}\end{cases}

    (For a scalar the book's ``grad f grad f^T / |grad f|^2`` is 1, and
    ``sign f' = sign(theta - theta_c)``.)

    Sets: ``f = 0`` at ``|theta - theta_c| = delta/sqrt(1+epsilon)`` and ``f = 1`` at
    ``|theta - theta_c| = delta``, so

    * inner set ``Omega_0 = {f <= 0} = [theta_c - delta/sqrt(1+eps), theta_c + delta/sqrt(1+eps)]``:
      ``Proj = y`` there (the law is the plain gradient law);
    * outer set ``Omega_1 = {f <= 1} = [theta_min, theta_max]``: on its boundary an
      outward ``y`` is scaled by ``1 - f = 0``, so the solution of the continuous
      law ``theta_dot = Gamma Proj(theta, y)`` started in ``[theta_min, theta_max]``
      stays in ``[theta_min, theta_max]`` for all time (exact integration; see
      :func:`projected_update` for the discrete-time safeguard).
    * for every ``theta*`` in ``Omega_0``: ``(theta - theta*) (Proj(theta, y) - y) <= 0``,
      the property the Lyapunov proof of eq. (15) uses.

    ``epsilon`` sets the width of the boundary layer ``Omega_1 \ Omega_0``,
    ``delta (1 - 1/sqrt(1+epsilon))`` on each side.

    Parameters
    ----------
    theta, y : float or casadi SX/MX/DM scalar
        Current estimate and the unprojected update direction (e.g.
        ``-x_tilde^T P b Delta M_c`` in eq. (15)).
    theta_min, theta_max : float
        Bounds of the estimate, ``theta_min < theta_max``.
    epsilon : float
        Boundary-layer parameter, > 0.

    Returns
    -------
    float if ``theta`` and ``y`` are numbers, else a CasADi expression built from
    ``if_else`` and ``logic_and`` only (code-generatable, no branching in Python).
    """
    lo, hi = _bounds(theta_min, theta_max)
    eps = _positive("epsilon", epsilon)
    numeric = _is_number(theta) and _is_number(y)
    if numeric:
        theta, y = _finite("theta", theta), _finite("y", y)
    out = _projection_expr(theta, y, lo, hi, eps)
    return float(out) if numeric else out


def _projection_expr(theta, y, lo: float, hi: float, eps: float):
    # Halve before adding/subtracting so bounds near the float range cannot overflow.
    centre = 0.5 * hi + 0.5 * lo
    half_width = 0.5 * hi - 0.5 * lo
    # f in the normalised coordinate z = (theta - theta_c)/delta: same function, no delta**2 to overflow.
    z = (theta - centre) / half_width
    f = ((1.0 + eps) * z * z - 1.0) / eps
    # CasADi's if_else zeroes the untaken branch exactly (if_else_zero), so an inf/NaN there cannot leak out.
    return ca.if_else(ca.logic_and(f > 0, y * z > 0), y * (1.0 - f), y)


def projected_update(theta: Scalar, y: Scalar, gain: Scalar, dt: Scalar,
                     bounds: tuple[float, float], epsilon: float) -> Scalar:
    """One discrete-time step of ``theta_dot = gain * Proj(theta, y)``, eqs. (15), (24), (31).

    Returns ``sat(theta + dt * gain * Proj(theta, y))`` with ``sat`` the saturation
    to ``bounds = (theta_min, theta_max)``.

    The saturation is the discrete-time safeguard.  The continuous law keeps the
    estimate in ``[theta_min, theta_max]`` (see :func:`projection`), but its
    forward-Euler step can overshoot a bound by O(dt) -- with the paper's
    adaptation rates (Gamma = 3e4 to 1.5e5) already at moderate ``dt``.  The
    saturation changes the result only when the Euler step would leave the
    interval, so whenever the step lands inside (in particular for ``dt`` small
    enough that the continuous law's behaviour is resolved) the update is
    exactly forward Euler of the projection law.  With it the result lies in
    ``[theta_min, theta_max]`` for any finite inputs, any ``gain > 0`` and
    ``dt > 0``, including ``theta`` outside the bounds and steps that overflow
    to +-inf.

    Parameters
    ----------
    theta, y : float or casadi SX/MX/DM scalar
        Estimate and unprojected update direction, as in :func:`projection`.
    gain : float or casadi scalar
        Adaptation rate Gamma, > 0 (Gamma_theta = 150000 in eq. (20)).
    dt : float or casadi scalar
        Step, s, > 0.
    bounds : (float, float)
        ``(theta_min, theta_max)``.
    epsilon : float
        Boundary-layer parameter of :func:`projection`, > 0.

    Returns
    -------
    float if all of ``theta, y, gain, dt`` are numbers, else a CasADi expression.

    Notes
    -----
    In generated C code the saturation uses ``fmin``/``fmax``, which return the
    non-NaN operand: a NaN input yields a bound, not NaN.  The float path
    rejects non-finite inputs instead.
    """
    lo, hi = _bounds(*bounds)
    eps = _positive("epsilon", epsilon)
    numeric = all(_is_number(v) for v in (theta, y, gain, dt))
    if numeric:
        theta, y = _finite("theta", theta), _finite("y", y)
        gain, dt = _positive("gain", gain), _positive("dt", dt)
    elif _is_number(gain) or _is_number(dt):
        gain = _positive("gain", gain) if _is_number(gain) else gain
        dt = _positive("dt", dt) if _is_number(dt) else dt
    out = _projected_update_expr(theta, y, gain, dt, lo, hi, eps)
    return float(out) if numeric else out


def _projected_update_expr(theta, y, gain, dt, lo: float, hi: float, eps: float):
    # dt*(gain*p), not (dt*gain)*p: p == 0 then gives 0 even if dt*gain overflows (no inf*0 = NaN);
    # an overflow of gain*p gives +-inf, which the saturation maps to a bound.
    step = dt * (gain * _projection_expr(theta, y, lo, hi, eps))
    return ca.fmin(ca.fmax(theta + step, lo), hi)


def projected_update_function(bounds: tuple[float, float], epsilon: float,
                              name: str = "l1_projected_update") -> ca.Function:
    """:func:`projected_update` as a CasADi Function ``(theta, y, gain, dt) -> theta_next``.

    SX scalars in and out; ``bounds`` and ``epsilon`` are compiled in as
    constants, so the Function exports to C with ``casadi.CodeGenerator``.

    Parameters
    ----------
    bounds : (float, float)
        ``(theta_min, theta_max)`` of the estimate.
    epsilon : float
        Boundary-layer parameter of :func:`projection`, > 0.
    name : str
        Name of the Function (and of the generated C function).

    Returns
    -------
    casadi.Function
        Inputs ``theta, y, gain, dt``, output ``theta_next``.
    """
    lo, hi = _bounds(*bounds)
    eps = _positive("epsilon", epsilon)
    theta, y, gain, dt = (ca.SX.sym(s) for s in ("theta", "y", "gain", "dt"))
    return ca.Function(name, [theta, y, gain, dt], [_projected_update_expr(theta, y, gain, dt, lo, hi, eps)],
                       ["theta", "y", "gain", "dt"], ["theta_next"])


# ---------------------------------------------------------------------------
# Reference model, Lyapunov matrix, feedforward gain
# ---------------------------------------------------------------------------

def pitch_reference_model(e1: float = E1_THETA, e2: float = E2_THETA) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A_m_theta, b_theta, c_theta)`` of eqs. (12)-(13), state ``x = [theta, q]``.

    Parameters
    ----------
    e1 : float
        1/s^2; ``A_m[1, 0]`` (stiffness of the desired pitch dynamics), paper -1.3.
    e2 : float
        1/s; ``A_m[1, 1]`` (damping of the desired pitch dynamics), paper -1.8.

    Returns
    -------
    A_m (2, 2), b (2,), c (2,) : ndarray
        ``[[0, 1], [e1, e2]]``, ``[0, 1]``, ``[1, 0]``.
    """
    e1, e2 = _finite("e1", e1), _finite("e2", e2)
    return np.array([[0.0, 1.0], [e1, e2]]), np.array([0.0, 1.0]), np.array([1.0, 0.0])


def _check_hurwitz(name: str, A: np.ndarray) -> np.ndarray:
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
    _check_hurwitz("A_m", A)
    if not np.allclose(Q, Q.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(Q).max())):
        raise InputRangeError("Q must be symmetric")
    q_eig = np.linalg.eigvalsh(Q)
    if not q_eig.min() > 0:
        raise InputRangeError(f"Q must be positive definite; its smallest eigenvalue is {q_eig.min():g}")
    # SciPy solves a X + X a^H = q; with a = A_m^T and q = -Q that is A_m^T P + P A_m = -Q.
    P = scipy.linalg.solve_continuous_lyapunov(A.T, -Q)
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


def tf_to_minimal_ss(num, den, tol: float = 1e-9) -> StateSpace:
    """Minimal state-space realization ``(A, B, C, D)`` of ``num(s)/den(s)``.

    ``scipy.signal.tf2ss`` gives the controller-canonical form, which is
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
    A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in scipy.signal.tf2ss(num, den))
    if den.size == 1:  # static gain: tf2ss returns a dummy state
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), D.reshape(1, 1)
    A, B, C = _minimal(A, B, C, tol)
    return A, B, C, D.reshape(1, 1)


def D_theta(omega_c: float = OMEGA_C_THETA) -> Poly:
    """D_theta(s) = omega_c^2 (3 s + omega_c) / (s (s + omega_c)^3), eq. (20).

    Parameters
    ----------
    omega_c : float
        rad/s, > 0; the paper's omega_c,theta = 6.

    Returns
    -------
    num, den : ndarray
        Coefficients, highest power first (orders 1 and 4).
    """
    w = _positive("omega_c", omega_c)
    return np.array([3.0 * w**2, w**3]), np.array([1.0, 3.0 * w, 3.0 * w**2, w**3, 0.0])


def D_gamma(omega_c: float = OMEGA_C_GAMMA) -> Poly:
    """D_gamma(s) of eq. (26).

    ``(s^2 + 2 s + 5) / (s^3 + 20 s^2 + 200 s) * (3 omega_c^2 s + omega_c^3) / (s + omega_c)^3``.

    Parameters
    ----------
    omega_c : float
        rad/s, > 0; the paper's omega_c,gamma = 1.2.

    Returns
    -------
    num, den : ndarray
        Coefficients, highest power first (orders 3 and 6).
    """
    w = _positive("omega_c", omega_c)
    num = np.polymul([1.0, 2.0, 5.0], [3.0 * w**2, w**3])
    den = np.polymul([1.0, 20.0, 200.0, 0.0], [1.0, 3.0 * w, 3.0 * w**2, w**3])
    return num, den


def D_V() -> Poly:
    """D_V(s) = 1/s, eq. (33).

    Returns
    -------
    num, den : ndarray
        ``[1]``, ``[1, 0]``.
    """
    return np.array([1.0]), np.array([1.0, 0.0])


def C_filter(k: float, D_num, D_den, *, F_num=(1.0,), F_den=(1.0,), dc_tol: float = 1e-12) -> Poly:
    """Low-pass filter C(s) = k F(s) D(s) / (1 + k F(s) D(s)), eq. (17); returns (num, den).

    The paper takes F = F_M = 1 for the pitch loop (eq. (12)); that is the
    default.  ``F_num``, ``F_den`` let the outer loops include their actuator
    dynamics (eqs. (22), (29)) if wanted.

    Parameters
    ----------
    k : float
        Feedback gain, > 0 (k_theta = 3, k_gamma = 12, k_V = 0.1 in eqs. (20), (26), (33)).
    D_num, D_den : array_like
        Strictly proper D(s), e.g. from :func:`D_theta`, :func:`D_gamma`, :func:`D_V`.
    F_num, F_den : array_like
        Proper actuator dynamics F(s); default 1.
    dc_tol : float
        Allowed ``|C(0) - 1|``.

    Returns
    -------
    num, den : ndarray
        ``k F_num D_num`` and ``F_den D_den + k F_num D_num``, highest power first
        (not reduced; use :func:`tf_to_minimal_ss` for a minimal realization).

    Raises
    ------
    InputRangeError
        If ``k <= 0``, D is not strictly proper, F is not proper, or the result
        violates what eq. (17) requires of C: stable (all poles in the open left
        half plane) with ``C(0) = 1`` (to ``dc_tol``), i.e. D has an integrator.
    """
    k = _positive("k", k)
    Dn, Dd = _poly("D_num", D_num), _poly("D_den", D_den)
    Fn, Fd = _poly("F_num", F_num), _poly("F_den", F_den)
    if Dn.size >= Dd.size:
        raise InputRangeError("D(s) must be strictly proper (eq. (16))")
    if Fn.size > Fd.size:
        raise InputRangeError("F(s) must be proper")
    num = k * np.polymul(Fn, Dn)
    den = np.polyadd(np.polymul(Fd, Dd), num)
    poles = np.roots(den)
    if poles.size and not np.max(poles.real) < 0:
        raise InputRangeError(f"C(s) of eq. (17) is unstable for k = {k:g}: poles "
                              f"{np.array2string(poles, precision=4)}")
    dc = np.polyval(num, 0.0) / np.polyval(den, 0.0)
    if abs(dc - 1.0) > dc_tol:
        raise InputRangeError(f"C(0) = {dc:.15g}, eq. (17) requires C(0) = 1 (D(s) needs an integrator)")
    return num, den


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
    E = scipy.linalg.expm(M * dt)
    return E[:n, :n], E[:n, n:], C.copy(), D.copy()


# ---------------------------------------------------------------------------
# L1 norm and condition (18)
# ---------------------------------------------------------------------------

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
        _check_hurwitz("the minimal part of A (finite L1 norm)", A)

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


def G_theta(e1: float = E1_THETA, e2: float = E2_THETA, k: float = K_THETA,
            omega_c: float = OMEGA_C_THETA) -> StateSpace:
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

    Returns
    -------
    A (6, 6), B (6, 1), C (2, 6), D (2, 1) : ndarray
        Outputs ``[theta, q]``.
    """
    A_m, b, _ = pitch_reference_model(e1, e2)
    _check_hurwitz("A_m,theta", A_m)
    Cn, Cd = C_filter(k, *D_theta(omega_c))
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
    holds = None
    if L_chi is not None:
        L = _finite("L_chi", L_chi)
        if L < 0:
            raise InputRangeError(f"L_chi must be >= 0, got {L:g}")
        holds = bool(g * L < 1.0)
    return L1Condition(g, 1.0 / g, holds)
