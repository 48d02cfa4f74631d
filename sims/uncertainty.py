"""Time-varying aerodynamic uncertainty multipliers of Table 1 / eq. (42).

The paper states only that the multipliers are "time-varying" and that each "obeys a
continuous normal distribution" with the Table 1 bounds as "three sigma limits".  The
time structure is therefore an assumption of this module: each multiplier is

    eps_i(t) = clip(1 + x_i(t), lo_i, hi_i),

with x_i a zero-mean, band-limited Gaussian process of standard deviation
sigma_i = (hi_i - lo_i) / 6: white noise through two identical first-order lags of time
constant T = tau / 2 (a second-order Gauss-Markov process).  Its autocorrelation is
(1 + |lag| / T) exp(-|lag| / T), its integral time scale is tau (``correlation_time``), and
its spectrum falls at 40 dB/decade above 1 / (2 pi T) Hz, so the multipliers are smooth
(differentiable) rather than rough like a first-order (Ornstein-Uhlenbeck) process, whose
high-frequency content would drive the actuators with noise the paper's figures do not show.

The two-state process is discretized exactly on t_k = k dt (transition exp(A dt) and the
exact noise covariance by Van Loan's method), starts from its stationary distribution, and
is run by two ``lfilter`` passes (the transition matrix is triangular): no Python loop per
sample.  Clipping at 3 sigma affects a fraction erfc(3 / sqrt 2) ~ 0.27 % of the samples
(:func:`clipped_fraction` counts them).
"""
from __future__ import annotations

import ctypes
import itertools
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Optional

import numpy as np

from hsv_casadi.core.codegen import CompilationError, library_by_key
from hsv_casadi.core.errors import InputRangeError
from hsv_casadi.core.linalg_memo import expm, solve_continuous_lyapunov  # SciPy's, memoized (start-up time)
from hsv_casadi.core.params import UNCERTAINTY_NAMES
from hsv_casadi.control.references import time_grid
from hsv_casadi.core.params import sourced as _f
from hsv_casadi.core.uncertain import PAPER_PARAMETERS, check_parameter_set, parameter_bounds

#: Number of multipliers of the paper's set (a settings object's own: ``len(settings.parameters)``).
NP = len(UNCERTAINTY_NAMES)


@dataclass(frozen=True)
class UncertaintySettings:
    """Statistics of the multipliers of a parameter set; columns in the order of ``parameters``.

    ``bounds`` None (the default) takes the registry's bounds of ``parameters``
    (:mod:`hsv_casadi.core.uncertain`; Table 1 for the paper's five).
    """

    bounds: Optional[tuple[tuple[float, float], ...]] = _f(None, "-", "Table 1 error bounds (None: the registry's "
                                                           "bounds of the parameters)")
    n_sigma: float = _f(3.0, "-", "Table 1 header and Section 4.1: the bounds are three-sigma limits")
    mean: float = _f(1.0, "-", "eq. (42): multiplicative uncertainties with unity nominal values")
    correlation_time: float = _f(10.0, "s", "assumption (paper: only 'time-varying'): integral time scale of "
                                             "the process; slower than the pitch loop (~1 s), faster than the "
                                             "~100 s reference maneuvers, so the multipliers wander within every maneuver; "
                                             "math.inf ('constant'): each multiplier holds the value the process of "
                                             "the same seed starts at")
    parameters: tuple[str, ...] = _f(PAPER_PARAMETERS, "-", "the uncertain parameters (core/uncertain.py registry "
                                     "names; default the paper's five, order of eq. (42))")

    def __post_init__(self) -> None:
        names = check_parameter_set(self.parameters)
        object.__setattr__(self, "parameters", names)
        n = len(names)
        bounds = parameter_bounds(names) if self.bounds is None else self.bounds
        try:
            b = tuple((float(lo), float(hi)) for lo, hi in bounds)
        except (TypeError, ValueError):
            raise InputRangeError(f"bounds must be {n} pairs (lo, hi), got {self.bounds!r}") from None
        if len(b) != n:
            raise InputRangeError(f"bounds must have {n} pairs, one per {', '.join(names)}; got {len(b)}")
        for name, v, lo in (("n_sigma", self.n_sigma, 0.0), ("correlation_time", self.correlation_time, 0.0)):
            infinite_ok = name == "correlation_time" and v == math.inf  # a constant realization
            if not (isinstance(v, (int, float)) and (math.isfinite(v) or infinite_ok) and v > lo):
                extra = " or inf (constant)" if name == "correlation_time" else ""
                raise InputRangeError(f"{name} must be a finite number > 0{extra}, got {v!r}")
        if not (isinstance(self.mean, (int, float)) and math.isfinite(self.mean)):
            raise InputRangeError(f"mean must be finite, got {self.mean!r}")
        for name, (lo, hi) in zip(names, b):
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise InputRangeError(f"bounds of {name} must be finite with lo < hi, got [{lo}, {hi}]")
            # sigma = (hi - lo) / (2 n_sigma) is the 3-sigma reading of Table 1 only for a box centred on the mean.
            if abs(0.5 * (lo + hi) - self.mean) > 1e-12:
                raise InputRangeError(f"bounds of {name} [{lo}, {hi}] are not symmetric about the mean {self.mean}")
        object.__setattr__(self, "bounds", b)

    @property
    def n_parameters(self) -> int:
        """Number of multipliers (columns of a realization)."""
        return len(self.parameters)

    @property
    def lower(self) -> np.ndarray:
        """Lower bounds, shape (n_parameters,)."""
        return np.array([lo for lo, _ in self.bounds])

    @property
    def upper(self) -> np.ndarray:
        """Upper bounds, shape (n_parameters,)."""
        return np.array([hi for _, hi in self.bounds])

    @property
    def sigma(self) -> np.ndarray:
        """Standard deviations (hi - lo) / (2 n_sigma), shape (n_parameters,)."""
        return (self.upper - self.lower) / (2.0 * self.n_sigma)


def sample_uncertainty(duration: float, dt: float, seed, settings: UncertaintySettings = UncertaintySettings()):
    """Seeded time histories of the multipliers of ``settings.parameters`` on t_k = k dt (see module docstring).

    Parameters
    ----------
    duration : float
        Last grid time (inclusive, rounded down to the grid), s, >= 0.
    dt : float
        Sample period, s, > 0 (the discretization is exact for any dt).
    seed : int or numpy.random.SeedSequence
        Passed to ``numpy.random.default_rng``; equal seeds give identical samples, and a longer
        duration with the same seed and dt extends the same history (draws are row-major in time).
        The draws of a seed depend on the number of multipliers: a set of six is a different
        realization, not the paper's five plus a column.
    settings : UncertaintySettings

    Returns
    -------
    t : ndarray, shape (n,)
    values : ndarray, shape (n, n_parameters)
        Columns in the order of ``settings.parameters``, clipped to their bounds.
    """
    t, values = sample_uncertainty_batch(duration, dt, [seed], settings)
    return t, values[0]


def sample_uncertainty_batch(duration: float, dt: float, seeds, settings: UncertaintySettings = UncertaintySettings()):
    """:func:`sample_uncertainty` for many seeds at once: the same draws per seed, one recursion for all.

    Bit for bit the single-seed results (every operation is per column; checked by a test).

    Parameters
    ----------
    duration, dt, settings :
        As :func:`sample_uncertainty`.
    seeds : sequence of int
        One realization per seed.

    Returns
    -------
    t : ndarray, shape (n,)
    values : ndarray, shape (len(seeds), n, n_parameters)
    """
    seeds = list(seeds)
    if any(s is None for s in seeds):
        raise InputRangeError("seed must be given (an int >= 0 or a SeedSequence) so that samples are reproducible")
    t = time_grid(duration, dt)
    n, b, NP = t.size, len(seeds), settings.n_parameters
    w = np.concatenate([np.random.default_rng(s).standard_normal((n, 2, NP)) for s in seeds], axis=2)
    sigma, lower, upper = (np.tile(v, b) for v in (settings.sigma, settings.lower, settings.upper))
    if settings.correlation_time == math.inf:
        # The stationary start does not depend on tau (unit variance, fixed state correlation), so a
        # constant realization holds exactly the t = 0 values of every finite-tau process of this seed.
        _, _, L0 = _second_order_matrices(float(dt), 10.0)
        x2 = np.einsum("ij,jn->in", L0, w[0])[1]
        values = np.clip(settings.mean + np.tile(x2, (n, 1)) * sigma, lower, upper)
        return t, values.reshape(n, b, NP).transpose(1, 0, 2)
    Ad, L, L0 = _second_order_matrices(float(dt), settings.correlation_time)
    e = np.einsum("ij,kjn->kin", L, w)
    e[0] = np.einsum("ij,jn->in", L0, w[0])
    a = Ad[0, 0]
    x1 = _first_order_recursion(a, e[:, 0, :])
    drive = e[:, 1, :].copy()
    drive[1:] += Ad[1, 0] * x1[:-1]
    x2 = _first_order_recursion(a, drive)
    values = np.clip(settings.mean + x2 * sigma, lower, upper)
    return t, values.reshape(n, b, NP).transpose(1, 0, 2)


def _first_order_recursion(a: float, x: np.ndarray) -> np.ndarray:
    """y_k = x_k + a y_{k-1}, y_{-1} = 0, down axis 0 of a 2-D ``x`` (every column on its own).

    Compiled (``templates/first_order_recursion.c``, 0.1 ms instead of ~27 ms for 8001 x 5 samples);
    without a C compiler, the NumPy loop :func:`_first_order_recursion_numpy`.  Both give the same bits.
    """
    try:
        fn = _compiled_recursion()
    except CompilationError:
        return _first_order_recursion_numpy(a, x)
    x = np.ascontiguousarray(x, dtype=float)
    y = np.empty_like(x)
    fn(float(a), x.ctypes.data, x.shape[0], x.shape[1], y.ctypes.data)
    return y


_RECURSION_C = Path(__file__).with_name("templates") / "first_order_recursion.c"


@lru_cache(maxsize=1)
def _compiled_recursion():
    source = _RECURSION_C.read_text()
    lib = library_by_key("hsv_first_order_recursion", (source,), lambda: source,
                         lambda path: ctypes.CDLL(str(path)))
    fn = lib.hsv_first_order_recursion
    fn.restype = None
    fn.argtypes = [ctypes.c_double, ctypes.c_void_p, ctypes.c_longlong, ctypes.c_longlong, ctypes.c_void_p]
    return fn


def _first_order_recursion_numpy(a: float, x: np.ndarray) -> np.ndarray:
    """The recursion as a NumPy loop over time samples (every column at once): the definition.

    Bit for bit what ``scipy.signal.lfilter([1], [1, -a], x, axis=0)`` returns (checked by a test),
    without importing ``scipy.signal`` (about 1 s of start-up, most of ``hsv simulate``'s).
    """
    y = np.empty_like(x)
    prev = np.zeros(x.shape[1:])
    for k in range(x.shape[0]):
        prev = x[k] + a * prev
        y[k] = prev
    return y


#: Largest dt / T at which Van Loan's matrix exponential is used (its step covariance agrees with the
#: closed form to ~2e-14 there; at dt / T = 10 it is off by 5e-6, at 20 by 100 %: exp(dt / T) overflows
#: the cancellation).  Beyond it the closed form of :func:`_closed_form_step` is the discretization.
VAN_LOAN_MAX_STEP_RATIO = 2.0


def _second_order_matrices(dt: float, tau: float):
    """Transition matrix and Cholesky factors of the step and stationary covariances (unit output variance).

    Exact for every accepted time scale: Van Loan's method up to dt / T = :data:`VAN_LOAN_MAX_STEP_RATIO`
    (every time scale of the paper's studies, tau >= 0.1 s on the 0.1-s grid, with the bits it always
    gave), the closed form beyond, where the samples decorrelate within one step.
    """
    T = tau / 2.0
    if dt / T > VAN_LOAN_MAX_STEP_RATIO:
        Ad, Qd = _closed_form_step(dt, T)
        return Ad, _psd_factor(Qd), _psd_factor(np.array([[2.0, 1.0], [1.0, 1.0]]))
    A = np.array([[-1.0 / T, 0.0], [1.0 / T, -1.0 / T]])
    G = np.array([[1.0], [0.0]])
    P_inf = solve_continuous_lyapunov(A, -G @ G.T)
    scale = 1.0 / math.sqrt(P_inf[1, 1])  # noise intensity giving var(x2) = 1
    Gs = G * scale
    # Van Loan: expm([[-A, G G^T], [0, A^T]] dt) gives the exact discrete covariance.
    M = np.block([[-A, Gs @ Gs.T], [np.zeros((2, 2)), A.T]]) * dt
    E = expm(M)
    Ad = E[2:, 2:].T
    Qd = Ad @ E[:2, 2:]
    Qd = 0.5 * (Qd + Qd.T)
    return Ad, _psd_factor(Qd), _psd_factor(P_inf * scale**2)


def _closed_form_step(dt: float, T: float):
    """(A_d, Q_d) of the two identical lags x1' = (w - x1) / T, x2' = (x1 - x2) / T over one step dt.

    With a = 1 / T: A_d = e^(-a dt) [[1, 0], [a dt, 1]]; the noise intensity g^2 = 4 a gives var(x2) = 1
    (stationary covariance [[2, 1], [1, 1]]), and Q_d = g^2 [[I0, a I1], [a I1, a^2 I2]] with
    I_k = integral over [0, dt] of s^k e^(-2 a s) ds.
    """
    a, h = 1.0 / T, dt
    decay = math.exp(-a * h)
    e2 = decay * decay
    i0 = -math.expm1(-2.0 * a * h) / (2.0 * a)
    i1 = (1.0 - e2 * (1.0 + 2.0 * a * h)) / (4.0 * a * a)
    i2 = (2.0 - e2 * (2.0 + 4.0 * a * h + 4.0 * a * a * h * h)) / (8.0 * a**3)
    g2 = 4.0 * a
    Ad = decay * np.array([[1.0, 0.0], [a * h, 1.0]])
    Qd = g2 * np.array([[i0, a * i1], [a * i1, a * a * i2]])
    return Ad, Qd


def _psd_factor(Q: np.ndarray) -> np.ndarray:
    """L with L L^T = Q for a symmetric positive semi-definite Q (Cholesky fails on tiny dt)."""
    vals, vecs = np.linalg.eigh(Q)
    return vecs * np.sqrt(np.clip(vals, 0.0, None))


def clipped_fraction(values, settings: UncertaintySettings = UncertaintySettings()) -> np.ndarray:
    """Fraction of samples of each multiplier lying on a bound (i.e. clipped), shape (n_parameters,).

    The unclipped process hits a bound exactly with probability 0, so this counts the clipping.

    Parameters
    ----------
    values : array_like, shape (n, n_parameters)
        Samples from :func:`sample_uncertainty`.
    settings : UncertaintySettings
        Supplies the bounds.
    """
    NP = settings.n_parameters
    v = np.asarray(values, dtype=float)
    if v.ndim != 2 or v.shape[1] != NP or v.shape[0] == 0:
        raise InputRangeError(f"values must have shape (n, {NP}) with n >= 1, got {v.shape}")
    return np.mean((v <= settings.lower) | (v >= settings.upper), axis=0)


def expected_clipped_fraction(settings: UncertaintySettings = UncertaintySettings()) -> float:
    """Stationary probability of a sample being clipped: P(|N(0, 1)| > n_sigma) = erfc(n_sigma / sqrt 2).

    Parameters
    ----------
    settings : UncertaintySettings
        Supplies n_sigma (3 for Table 1: 0.27 %).
    """
    return math.erfc(settings.n_sigma / math.sqrt(2.0))


def constant_uncertainty(values, n: int, settings: UncertaintySettings = UncertaintySettings(),
                         check_bounds: bool = True) -> np.ndarray:
    """Time-invariant history: ``values`` (one per multiplier, order of ``settings.parameters``) repeated ``n`` times.

    Parameters
    ----------
    values : array_like, shape (n_parameters,)
        The multipliers.
    n : int
        Number of samples, >= 1.
    settings : UncertaintySettings
        Supplies the bounds used by ``check_bounds``.
    check_bounds : bool
        Reject values outside the Table 1 box (default); False allows stress tests beyond it.

    Returns
    -------
    ndarray, shape (n, n_parameters)

    Raises
    ------
    InputRangeError
        On a wrong length, a non-finite value, ``n`` < 1, or (``check_bounds``) a value outside
        its Table 1 bounds; the message names the multiplier and its range.
    """
    v = np.asarray(values, dtype=float).reshape(-1)
    names = settings.parameters
    if v.size != len(names):
        raise InputRangeError(f"values must have {len(names)} entries ({', '.join(names)}), got {v.size}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InputRangeError(f"n must be an integer >= 1, got {n!r}")
    for name, x, (lo, hi) in zip(names, v, settings.bounds):
        if not math.isfinite(x):
            raise InputRangeError(f"{name} must be finite, got {x}")
        if check_bounds and not lo <= x <= hi:
            raise InputRangeError(f"{name} = {x:g} is outside its Table 1 range [{lo:g}, {hi:g}]")
    return np.tile(v, (int(n), 1))


def corners(settings: UncertaintySettings = UncertaintySettings()) -> np.ndarray:
    """The 2^n corners of the box of the n multipliers, shape (2^n, n), columns in the order of ``settings.parameters``.

    2^5 = 32 for the paper's five of Table 1.

    Rows follow ``itertools.product`` over (lo, hi): the first multiplier varies slowest.

    Parameters
    ----------
    settings : UncertaintySettings
        Supplies the bounds.
    """
    return np.array(list(itertools.product(*settings.bounds)))
