"""Design numbers of the paper's three L1 loops and the design-time analysis of the pitch loop.

One place for every loop design number (eqs. (13), (20), (21)-(26), (27)-(33)): the reference
models, the filters D(s) and C(s) (17), the projection sets, and the L1-norm condition (18)
with G_theta of eq. (19) is checked by :mod:`hsv_casadi.control.l1_check`.  Everything here is offline
NumPy; the run-time laws are in :mod:`hsv_casadi.control.l1`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from hsv_casadi.core.errors import InputRangeError
from hsv_casadi.core.lti import Poly, feedforward_gain, lyapunov_P, tf_to_minimal_ss
from hsv_casadi.core.validation import check_finite_number as _finite, check_polynomial as _poly
from hsv_casadi.core.validation import check_positive as _positive

# Design numbers of the paper.
E1_THETA = -1.3  # 1/s^2, eq. (13)
E2_THETA = -1.8  # 1/s, eq. (13)
K_THETA = 3.0  # eq. (20)
OMEGA_C_THETA = 6.0  # rad/s, eq. (20)
K_GAMMA = 12.0  # eq. (26)
OMEGA_C_GAMMA = 1.2  # rad/s, eq. (26)
K_V = 0.1  # eq. (33)
GAMMA_THETA = 150000.0  # adaptation gain, pitch loop (Section 4)
A_M_GAMMA = -0.24  # 1/s, desired flight-path dynamics, eq. (21)
B_GAMMA = 0.03  # eq. (21)
GAMMA_GAMMA = 120000.0  # adaptation gain, flight-path loop (Section 4)
A_M_V = -0.09  # 1/s, desired velocity dynamics, eq. (27)
B_V = 0.3  # eq. (27)
GAMMA_V = 30000.0  # adaptation gain, velocity loop (Section 4)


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


def D_gamma(omega_c: float = OMEGA_C_GAMMA, pole_speed: float = 1.0) -> Poly:
    """D_gamma(s) of eq. (26).

    ``(s^2 + 2 s + 5) / (s^3 + 20 s^2 + 200 s) * (3 omega_c^2 s + omega_c^3) / (s + omega_c)^3``.

    ``pole_speed`` p (beyond the paper) moves the pole pair s^2 + 20 s + 200 (14.1 rad/s, damping 0.707)
    to p times its natural frequency, damping kept, and scales the numerator by p^2 so that D is unchanged
    well below the pair (its integrator gain and the mid-band -20 dB/decade): the factor becomes
    ``p^2 (s^2 + 2 s + 5) / (s^3 + 20 p s^2 + 200 p^2 s)``.

    Parameters
    ----------
    omega_c : float
        rad/s, > 0; the paper's omega_c,gamma = 1.2.
    pole_speed : float
        -, > 0; 1 is the paper's D_gamma.

    Returns
    -------
    num, den : ndarray
        Coefficients, highest power first (orders 3 and 6).
    """
    w = _positive("omega_c", omega_c)
    p = _positive("pole_speed", pole_speed)
    num = np.polymul([p * p, 2.0 * p * p, 5.0 * p * p], [3.0 * w**2, w**3])
    den = np.polymul([1.0, 20.0 * p, 200.0 * p * p, 0.0], [1.0, 3.0 * w, 3.0 * w**2, w**3])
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



# Loop designs: the paper's numbers, one place.

@dataclass(frozen=True)
class EstimateBounds:
    """Projection sets of the three estimates of one loop (paper silent; see docs/FIDELITY.md)."""

    omega: tuple[float, float]
    chi: tuple[float, float]
    sigma: tuple[float, float]
    epsilon: float = 0.1


@dataclass(frozen=True)
class LoopDesign:
    """Design numbers of one L1 loop.  Matrices are nested tuples (hashable, so Functions cache)."""

    name: str
    A_m: tuple
    b: tuple
    c: tuple
    Q: tuple
    adaptation_gain: float
    feedback_gain: float
    D_num: tuple
    D_den: tuple
    bounds: EstimateBounds

    @property
    def n(self) -> int:
        return len(self.b)

    def matrices(self):
        A = np.array(self.A_m, dtype=float).reshape(self.n, self.n)
        b = np.array(self.b, dtype=float).reshape(self.n, 1)
        c = np.array(self.c, dtype=float).reshape(1, self.n)
        return A, b, c

    @property
    def P(self) -> np.ndarray:
        A, _, _ = self.matrices()
        return lyapunov_P(A, np.array(self.Q, dtype=float).reshape(self.n, self.n))

    @property
    def k_g(self) -> float:
        A, b, c = self.matrices()
        return feedforward_gain(A, b.ravel(), c.ravel())

    def filter_realization(self):
        """Minimal realization (A, B, C, D) of D(s)."""
        return tf_to_minimal_ss(np.array(self.D_num), np.array(self.D_den))


def pitch_loop(bounds: Optional[EstimateBounds] = None) -> LoopDesign:
    """Inner loop, eqs. (12)-(20): e1 = -1.3, e2 = -1.8, Gamma = 150000, k = 3, omega_c = 6.

    Parameters
    ----------
    bounds : EstimateBounds, optional
        Projection sets of omega_hat, chi_hat, sigma_hat (default: the project's choice, docs/FIDELITY.md).
    """
    num, den = D_theta(OMEGA_C_THETA)
    A_m, b, c = pitch_reference_model(E1_THETA, E2_THETA)
    return LoopDesign("pitch", tuple(tuple(float(v) for v in row) for row in A_m), tuple(map(float, b)), tuple(map(float, c)), ((1.0, 0.0), (0.0, 1.0)),
                      GAMMA_THETA, K_THETA, tuple(num), tuple(den),
                      bounds or EstimateBounds(omega=(0.5, 2.0), chi=(-1.9, 1.9), sigma=(-1.0, 1.0)))


def flight_path_loop(bounds: Optional[EstimateBounds] = None) -> LoopDesign:
    """Flight-path loop, eqs. (21)-(26): A_m = -0.24, b = 0.03, Gamma = 120000, k = 12, omega_c = 1.2.

    Parameters
    ----------
    bounds : EstimateBounds, optional
        Projection sets of omega_hat, chi_hat, sigma_hat (default: the project's choice, docs/FIDELITY.md).
    """
    num, den = D_gamma(OMEGA_C_GAMMA)
    return LoopDesign("flight_path", ((A_M_GAMMA,),), (B_GAMMA,), (1.0,), ((1.0,),), GAMMA_GAMMA, K_GAMMA,
                      tuple(num), tuple(den),
                      bounds or EstimateBounds(omega=(0.1, 5.0), chi=(-2.0, 2.0), sigma=(-10.0, 10.0)))


def velocity_loop(bounds: Optional[EstimateBounds] = None) -> LoopDesign:
    """Velocity loop, eqs. (27)-(33): A_m = -0.09, b = 0.3, Gamma = 30000, k = 0.1, D = 1/s.

    Parameters
    ----------
    bounds : EstimateBounds, optional
        Projection sets of omega_hat, chi_hat, sigma_hat (default: the project's choice, docs/FIDELITY.md).
    """
    num, den = D_V()
    return LoopDesign("velocity", ((A_M_V,),), (B_V,), (1.0,), ((1.0,),), GAMMA_V, K_V, tuple(num), tuple(den),
                      bounds or EstimateBounds(omega=(5.0, 100.0), chi=(-10.0, 10.0), sigma=(-200.0, 200.0)))
