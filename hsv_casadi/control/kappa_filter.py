"""The kappa filter F_p(s) of eqs. (36)-(37): the nozzle share moves smoothly between modes.

A first-order lag in series with a critically damped second-order low-pass (the same structure
as the reference filters, :func:`hsv_casadi.core.lti.cascade_filter_state_space`), discretized
exactly for sample-and-hold inputs.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from hsv_casadi.core.errors import InputRangeError
from hsv_casadi.core.lti import cascade_filter_state_space, simulate_zoh, zoh_discretize
from hsv_casadi.core.params import sourced as _f
from hsv_casadi.core.validation import check_array as _check_array
from hsv_casadi.core.validation import POSITIVE, check_dt, check_fields



@dataclass(frozen=True)
class KappaFilterSettings:
    """Constants of the kappa filter F_p(s), eq. (36).

    With damping >= 1 both factors of F_p have non-negative impulse responses, so the step
    response is monotone (no overshoot) and the output is a weighted average of past inputs
    (weights >= 0 summing to 1): from a steady state in [0, 1] and for any command in [0, 1]
    the filtered kappa stays in [0, 1].  The ZOH discretization inherits this (its pulse
    response is the difference of consecutive samples of the monotone step response).  The
    step function clips to [0, 1] anyway, against rounding and damping < 1.
    """

    omega_first: float = _f(1.0, "rad/s", "eq. (37): omega_p1 = 1", POSITIVE)
    omega_second: float = _f(0.2, "rad/s", "eq. (37): omega_p2 = 0.2", POSITIVE)
    damping: float = _f(1.0, "-", "eq. (37): epsilon_p = 1 (critically damped)", POSITIVE)

    def __post_init__(self) -> None:
        check_fields(self, "kappa filter setting")


def kappa_filter_state_space(settings: KappaFilterSettings = KappaFilterSettings()):
    """Continuous (A, B, C, D) of F_p(s), eq. (36); 3 states, DC gain 1 (see :func:`cascade_filter_state_space`).

    Parameters
    ----------
    settings : KappaFilterSettings
        omega_p1, omega_p2, epsilon_p of eq. (37).
    """
    return cascade_filter_state_space(settings.omega_first, settings.omega_second, settings.damping)


def kappa_filter_steady_state(kappa: float) -> np.ndarray:
    """Filter state in equilibrium at ``kappa`` (in [0, 1]): [kappa, kappa, 0]."""
    k = _check_array("kappa", kappa, 0.0, 1.0)
    if k.ndim:
        raise InputRangeError(f"kappa must be a scalar here, got shape {k.shape}")
    return np.array([float(k), float(k), 0.0])  # exact; solving A z + B u = 0 would round


def kappa_filter_step_function(dt: float, settings: KappaFilterSettings = KappaFilterSettings()) -> ca.Function:
    """CasADi Function of one exact-ZOH step of F_p(s), eqs. (36)-(37).  Built once per ``(dt, settings)``.

    Parameters
    ----------
    dt : float
        Sample period, s, > 0.
    settings : KappaFilterSettings

    Returns
    -------
    casadi.Function
        ``kappa_filter_step(z[3], kappa_cmd) -> (z_next[3], kappa_filtered)`` with
        z_next = Ad z + Bd kappa_cmd and kappa_filtered = clip(C z, 0, 1), the filter output at
        the current sample (it does not depend on kappa_cmd because F_p is strictly proper).
    """
    return _kappa_filter_step_function(check_dt(dt), settings)


@lru_cache(maxsize=32)
def _kappa_filter_step_function(dt: float, settings: KappaFilterSettings) -> ca.Function:
    A, B, C, _ = kappa_filter_state_space(settings)
    Ad, Bd = zoh_discretize(A, B, dt)
    z = ca.SX.sym("z", 3)
    u = ca.SX.sym("kappa_cmd")
    z_next = ca.mtimes(ca.DM(Ad), z) + ca.DM(Bd) * u
    y = ca.mtimes(ca.DM(C), z)
    return ca.Function("kappa_filter_step", [z, u], [z_next, ca.fmin(ca.fmax(y, 0.0), 1.0)],
                       ["z", "kappa_cmd"], ["z_next", "kappa_filtered"])


def filter_kappa(kappa_cmd, dt: float, kappa0: float | None = None,
                 settings: KappaFilterSettings = KappaFilterSettings()) -> np.ndarray:
    """Filtered kappa for a whole command history (vectorized; same recursion as the step function).

    Parameters
    ----------
    kappa_cmd : array_like, shape (n,)
        Commanded kappa at t_k = k dt, each in [0, 1].
    dt : float
        Sample period, s.
    kappa0 : float, optional
        Initial steady value of the filter; default ``kappa_cmd[0]``.
    settings : KappaFilterSettings

    Returns
    -------
    ndarray, shape (n,)
        clip(C z_k, 0, 1).
    """
    u = _check_array("kappa_cmd", kappa_cmd, 0.0, 1.0)
    if u.ndim != 1 or u.size == 0:
        raise InputRangeError(f"kappa_cmd must be a non-empty 1-D array, got shape {u.shape}")
    A, B, C, _ = kappa_filter_state_space(settings)
    Ad, Bd = zoh_discretize(A, B, dt)
    k0 = float(u[0] if kappa0 is None else _check_array("kappa0", kappa0, 0.0, 1.0))
    # Deviation from the initial equilibrium [k0, k0, 0] (exact before the first change).
    return np.clip(k0 + simulate_zoh(Ad, Bd, u - k0, np.zeros(3)) @ C[0], 0.0, 1.0)
