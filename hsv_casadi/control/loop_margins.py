"""Classical and disk margins of one SISO loop transfer L, continuous or sampled (one code path for all).

``L`` is given as a state-space ``(A, B, C, D)`` and closed with negative unity feedback, so the
margins are read off 1 + L = 0.  Frequency response by direct solves of (sI - A) or (zI - A) on a
log-spaced grid (to the Nyquist frequency pi/dt for a sampled loop), crossings refined by Brent's
method on the exact response:

* gain margin: 1/|L| at a phase crossover (arg L = -180 deg); of several, the one closest to 1 in
  log terms (python-control's ``margin`` convention).  Below 1 it is a gain-*reduction* margin (an
  open loop with unstable poles needs at least that much gain);
* phase margin: mod(arg L, 360 deg) - 180 deg at a gain crossover (|L| = 1); of several, the
  smallest in magnitude; the crossover frequency is that one's;
* time-delay margin: the smallest pure delay that puts a gain crossover on -180 deg,
  min_i mod(PM_i, 360 deg) / omega_i, s; for a sampled loop also the largest whole number of
  periods N with the loop z^-N L still stable, checked by the eigenvalues of the delayed loop;
* disk margin (balanced, skew 0; Seiler, Packard & Gahinet 2020): alpha = 1 / max_w |S - 1/2|,
  S = 1/(1 + L); the loop tolerates simultaneous gain and phase changes in the disk of that size
  (gain in [(2 - alpha)/(2 + alpha), (2 + alpha)/(2 - alpha)] or phase +-2 atan(alpha/2)).

A loop that is unstable closed has no margins: ``closed_loop_stable`` is False and every margin NaN.
Closed-loop poles within 1e-9 of s = 0 (z = 1) are neutral, not unstable: the height mode of a level
trim is a family of neighbouring trims (docs/FIDELITY.md, Linearization).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Optional

import numpy as np

#: A closed-loop pole this close to s = 0 (z = 1) is neutral (a family of trims), not unstable.
NEUTRAL_TOLERANCE = 1e-9
#: Poles within this of s = 0 (z = 1) whose deviations sum to within NEUTRAL_TOLERANCE are one defective neutral
#: eigenvalue (a chain of integrators, e.g. with an outer loop frozen): round-off splits a k-fold Jordan block into a
#: ring of radius ~eps^(1/k) (measured 3e-9 for a double pole at z = 1 of a 43-state loop) while the block's trace,
#: the ring's sum, stays exact to round-off.  1e-7 at a 1-ms period is |s| = 1e-4 1/s (time to double > 1.9 h).
NEUTRAL_CLUSTER_RADIUS = 1e-7
_GRID_POINTS = 4000
#: Delayed loops up to this many periods are checked by their eigenvalues (an n + N square matrix).
MAX_CHECKED_PERIODS = 500


@dataclass(frozen=True)
class LoopMargins:
    """Margins of one loop (SI; angles in rad).  NaN where the closed loop is unstable.

    Attributes
    ----------
    gain_margin : float
        Factor on L at the phase crossover (inf if there is none).
    phase_margin : float
        rad, at ``gain_crossover`` (inf if |L| never crosses 1).
    phase_crossover, gain_crossover : float
        rad/s (nan if none).
    delay_margin : float
        s: the smallest destabilizing pure delay (inf if no gain crossover).
    delay_periods : int or None
        Sampled loop: the largest whole number of periods of delay it tolerates; None if continuous.
    disk_margin : float
        alpha of the balanced disk (>= 2: any gain increase; inf if L = 0).
    disk_gain_margin_db : float
        20 log10((2 + alpha)/(2 - alpha)), dB (inf for alpha >= 2).
    disk_phase_margin : float
        2 atan(alpha / 2), rad.
    delay_periods_checked : bool
        ``delay_periods`` confirmed by the eigenvalues of the delayed loop (N stable, N + 1 not); done
        up to :data:`MAX_CHECKED_PERIODS` (above it the count is the exact Nyquist bound alone).
    closed_loop_stable : bool
        Every closed-loop pole inside the stability region (neutral poles allowed).
    open_loop_unstable_poles : int
        Poles of L outside the stability region.
    dt : float or None
        Sample time, s; None for a continuous loop.
    """

    gain_margin: float
    phase_margin: float
    phase_crossover: float
    gain_crossover: float
    delay_margin: float
    delay_periods: Optional[int]
    disk_margin: float
    disk_gain_margin_db: float
    disk_phase_margin: float
    delay_periods_checked: bool
    closed_loop_stable: bool
    open_loop_unstable_poles: int
    dt: Optional[float] = None

    @property
    def gain_margin_db(self) -> float:
        """20 log10 of the gain margin, dB (negative: a gain-reduction margin)."""
        return 20 * math.log10(self.gain_margin) if self.gain_margin > 0 else float("nan")

    def to_dict(self) -> dict:
        """JSON-ready (angles in deg as ``*_deg`` besides the rad values)."""
        d = asdict(self)
        d.update(gain_margin_db=self.gain_margin_db, phase_margin_deg=math.degrees(self.phase_margin),
                 disk_phase_margin_deg=math.degrees(self.disk_phase_margin))
        return d


def response_function(A, B, C, D, dt: Optional[float] = None):
    """``omega -> L`` of a SISO ``(A, B, C, D)`` at s = j omega (``dt`` None) or z = exp(j omega dt).

    Each frequency solves M x = B with M = sI - A, or for a sampled loop M = (z - 1) I - (A - I)
    with z - 1 = expm1(j omega dt) (its poles crowd z = 1: this keeps their distance to 1 to
    relative precision).  A margin search evaluates L on thousands of frequencies of one loop, so A
    is reduced once to its complex Schur form and a frequency costs a triangular back-substitution
    (n^2) rather than a dense solve (n^3).  The orthogonal reduction blurs the exact structure of A
    (the integrators' neutral, defective poles at z = 1), so the Schur solution takes two steps of
    iterative refinement on M itself, and where the last still moves L by more than
    :data:`_CONVERGED` (the lowest frequencies, near that cluster) the frequency is solved densely.
    """
    from scipy.linalg import schur  # noqa: PLC0415 - margins only

    A = np.atleast_2d(np.asarray(A, float))
    n = A.shape[0] if A.size else 0
    d = complex(np.asarray(D).item())
    if n == 0:
        return lambda omega: np.full(np.atleast_1d(np.asarray(omega, float)).shape, d)
    b = np.reshape(np.asarray(B, float), (-1,)).astype(complex)
    c = np.reshape(np.asarray(C, float), (-1,))
    F = (A if dt is None else A - np.eye(n)).astype(complex)  # M = sigma I - F
    T, Q = schur(F, output="complex")
    Qh, c, abs_c = Q.conj().T, c.astype(complex), np.abs(c)  # one dtype: mixed products skip BLAS

    def schur_solve(sigma, R):  # (sigma I - F) X = R, one column per frequency
        Y = Qh @ R
        for k in range(n - 1, -1, -1):
            Y[k] = (Y[k] + T[k, k + 1:] @ Y[k + 1:]) / (sigma - T[k, k])
        return Q @ Y

    def L(omega) -> np.ndarray:
        omega = np.atleast_1d(np.asarray(omega, float))
        sigma = 1j * omega if dt is None else np.expm1(1j * omega * dt)
        X = schur_solve(sigma, np.repeat(b[:, None], sigma.size, axis=1))
        for _ in range(_REFINEMENTS):
            step = schur_solve(sigma, b[:, None] - (sigma * X - F @ X))
            X += step
        out = c @ X
        # Against the size of the terms of c x (not |L|, which cancels to round-off at high frequency).
        dense = ~(np.abs(c @ step) <= _CONVERGED * (abs_c @ np.abs(X)))
        if dense.any():
            M = sigma[dense, None, None] * np.eye(n)[None] - F[None]
            out[dense] = np.linalg.solve(M, np.broadcast_to(b[:, None], (int(dense.sum()), n, 1)))[..., 0] @ c
        return out + d

    return L


#: Refinement steps of :func:`response_function` (measured on the l1 loops: the first moves L by up
#: to 1e-6, the second by <= 1e-11 above 1e-4 rad/s), and the change of L by the last, relative to the size of the terms
#: of C x, above which a frequency is solved densely (after the step the error is about that change
#: times the step's contraction).
_REFINEMENTS = 2
_CONVERGED = 1e-9


def frequency_response(A, B, C, D, omega, dt: Optional[float] = None) -> np.ndarray:
    """L at s = j omega (``dt`` None) or z = exp(j omega dt), for a SISO ``(A, B, C, D)`` (:func:`response_function`)."""
    return response_function(A, B, C, D, dt)(omega)


def neutral_poles(poles, dt: Optional[float] = None) -> np.ndarray:
    """Mask of the neutral poles: within :data:`NEUTRAL_TOLERANCE` of s = 0 (``dt`` None) or z = 1, or together
    one round-off-split defective neutral eigenvalue (:data:`NEUTRAL_CLUSTER_RADIUS`)."""
    d = np.asarray(poles) - (0.0 if dt is None else 1.0)
    neutral = np.abs(d) <= NEUTRAL_TOLERANCE
    ring = np.abs(d) <= NEUTRAL_CLUSTER_RADIUS
    if np.count_nonzero(ring) > 1 and abs(d[ring].sum()) <= NEUTRAL_TOLERANCE:
        neutral = neutral | ring
    return neutral


def _unstable(poles: np.ndarray, dt: Optional[float]) -> np.ndarray:
    outside = poles.real > 0 if dt is None else np.abs(poles) > 1.0
    return outside & ~neutral_poles(poles, dt)


def closed_loop_poles(A, B, C, D) -> np.ndarray:
    """Poles of the loop closed with negative unity feedback (D must be scalar, 1 + D != 0)."""
    A, B, C = np.atleast_2d(A), np.reshape(B, (-1, 1)), np.reshape(C, (1, -1))
    d = float(np.asarray(D).item())
    return np.linalg.eigvals(A - B @ C / (1.0 + d)) if A.size else np.zeros(0)


def is_stable(poles, dt: Optional[float] = None) -> bool:
    """Every pole in the open left half plane (``dt`` None) or the open unit disc, neutral poles allowed."""
    return not bool(np.any(_unstable(np.asarray(poles), dt)))


def delayed_loop_stable(A, B, C, D, periods: int) -> bool:
    """Whether the sampled loop z^-periods L (a pure delay of whole periods at its input) is stable closed."""
    A, B, C = np.atleast_2d(A), np.reshape(B, (-1, 1)), np.reshape(C, (1, -1))
    n, N = A.shape[0], int(periods)
    if N == 0:
        return is_stable(closed_loop_poles(A, B, C, D), dt=1.0)
    # States [x; d_1..d_N]: d_1 = v(k-1), ..., the plant sees d_N; v = -(C x + D d_N).
    Ab = np.zeros((n + N, n + N))
    Ab[:n, :n] = A
    Ab[:n, n + N - 1:] = B
    Ab[n + 1:n + N, n:n + N - 1] = np.eye(N - 1)
    Ab[n, :n] = -C[0]
    Ab[n, n + N - 1] -= float(np.asarray(D).item())
    return is_stable(np.linalg.eigvals(Ab), dt=1.0)


def is_zero_loop(A, B, C, D) -> bool:
    """L = 0 identically: D = 0 and every Markov parameter C A^k B (k < n) exactly 0.

    The controller's command at a break it does not drive (the nozzle at kappa = 0) weights only
    states the input never reaches, so the products are exact zeros, not round-off; the frequency
    scan would evaluate 0 at 4000 frequencies (each by the dense solve, the Schur refinement having
    nothing to converge against) to find no crossover.
    """
    if float(np.asarray(D).item()) != 0.0:
        return False
    v, c = np.reshape(np.asarray(B, float), (-1,)), np.reshape(np.asarray(C, float), (-1,))
    for _ in range(max(np.atleast_2d(A).shape[0], 1)):
        if c @ v != 0.0:
            return False
        v = A @ v
    return True


def _grid(A, dt: Optional[float]) -> np.ndarray:
    poles = np.linalg.eigvals(A) if A.size else np.zeros(0)
    if dt is None:
        s = np.abs(poles[~neutral_poles(poles)])
        hi = 1e3 * max(1.0, s.max() if s.size else 1.0)
        lo = 1e-5 * min(1.0, s.min() if s.size else 1.0)
        return np.logspace(math.log10(lo), math.log10(hi), _GRID_POINTS)
    nyquist = math.pi / dt
    return np.logspace(math.log10(nyquist) - 9, math.log10(nyquist), _GRID_POINTS)[:-1]


def _refine(fun, w: np.ndarray, values: np.ndarray) -> list:
    from scipy.optimize import brentq  # noqa: PLC0415 - margins only

    roots = []
    for k in np.nonzero(np.diff(np.sign(values)) != 0)[0]:
        if np.isfinite(values[k]) and np.isfinite(values[k + 1]):
            roots.append(brentq(fun, w[k], w[k + 1], xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200))
    return roots


def loop_margins(A, B, C, D=0.0, dt: Optional[float] = None) -> LoopMargins:
    """Gain, phase, delay and disk margins of L = C (sI - A)^-1 B + D (or z for ``dt``), module doc.

    Parameters
    ----------
    A, B, C, D : array_like
        SISO state space of L.
    dt : float, optional
        Sample time, s, of a sampled loop; None (default) for a continuous one.
    """
    from scipy.optimize import minimize_scalar  # noqa: PLC0415 - margins only

    A = np.atleast_2d(np.asarray(A, float))
    A = A if A.size else np.zeros((0, 0))
    L = response_function(A, B, C, D, dt)
    open_unstable = int(np.sum(_unstable(np.linalg.eigvals(A), dt))) if A.size else 0
    stable = is_stable(closed_loop_poles(A, B, C, D), dt)
    nan = float("nan")
    if not stable:
        return LoopMargins(nan, nan, nan, nan, nan, None, nan, nan, nan, False, False, open_unstable, dt)
    if is_zero_loop(A, B, C, D):  # no crossover, |S - 1/2| = 1/2 everywhere: the scan's own answer, exactly
        return LoopMargins(math.inf, math.inf, nan, nan, math.inf, None, 2.0, math.inf, 2 * math.atan(1.0), False,
                           True, open_unstable, dt)
    w = _grid(A, dt)
    Lw = L(w)
    with np.errstate(divide="ignore"):
        logmag = np.log(np.abs(Lw))
    gain_x = _refine(lambda v: float(np.log(np.abs(L(v)[0]))), w, logmag)
    phase_x = [v for v in _refine(lambda v: float(L(v)[0].imag), w, Lw.imag) if L(v)[0].real < 0]
    gm, w_pc = float("inf"), nan
    if phase_x:
        gms = np.array([1.0 / abs(L(v)[0]) for v in phase_x])
        k = int(np.argmin(np.abs(np.log(gms))))
        gm, w_pc = float(gms[k]), float(phase_x[k])
    pm, w_gc, delay, periods, checked = float("inf"), nan, float("inf"), None, False
    if gain_x:
        pms = np.array([np.remainder(np.angle(L(v)[0]), 2 * np.pi) - np.pi for v in gain_x])
        k = int(np.argmin(np.abs(pms)))
        pm, w_gc = float(pms[k]), float(gain_x[k])
        delay = float(min(np.remainder(p, 2 * np.pi) / v for p, v in zip(pms, gain_x)))
    if dt is not None:
        periods, checked = _delay_periods(A, B, C, D, delay, dt)
    # Disk margin: the peak of |S - 1/2| over the grid, refined between the neighbours of the peak.
    dist = np.abs(1.0 / (1.0 + Lw) - 0.5)
    k = int(np.argmax(dist))
    peak = dist[k]
    if 0 < k < w.size - 1:
        res = minimize_scalar(lambda v: -abs(1.0 / (1.0 + L(v)[0]) - 0.5), bounds=(w[k - 1], w[k + 1]),
                              method="bounded", options={"xatol": 1e-12 * w[k]})
        peak = max(peak, -res.fun)
    alpha = float(1.0 / peak) if peak > 0 else float("inf")
    dgm = 20 * math.log10((2 + alpha) / (2 - alpha)) if alpha < 2 else float("inf")
    return LoopMargins(gm, pm, w_pc, w_gc, delay, periods, alpha, dgm, 2 * math.atan(alpha / 2), checked, True,
                       open_unstable, dt)


def _delay_periods(A, B, C, D, delay: float, dt: float) -> tuple:
    """``(N, checked)``: the largest N with z^-N L stable closed, and whether its eigenvalues confirmed it.

    A delay changes only the phase of L, so the Nyquist curve of z^-N L first passes through -1 at a
    gain crossover, when N dt reaches the delay margin: N = ceil(delay / dt) - 1.  Up to
    :data:`MAX_CHECKED_PERIODS` that count is confirmed (and corrected) by the eigenvalues of the
    delayed loop, N stable and N + 1 unstable.
    """
    if not math.isfinite(delay):
        return None, False  # no gain crossover: no delay destabilizes the loop through one
    N = max(int(math.ceil(delay / dt - 1e-9)) - 1, 0)
    if N > MAX_CHECKED_PERIODS:
        return N, False
    for _ in range(16):  # the formula is exact up to round-off; step to the eigenvalue boundary
        if not delayed_loop_stable(A, B, C, D, N):
            if N == 0:
                return 0, True
            N -= 1
        elif delayed_loop_stable(A, B, C, D, N + 1):
            N += 1
        else:
            return N, True
    return N, False
