"""Reference trajectories of Section 4.1: step commands shaped by F_V (eq. (38)) and F_gamma (eq. (39)).

The commanded speed and flight-path angle are piecewise constant (:func:`command_steps`);
each passes through a third-order filter (first-order lag times second-order low-pass,
constants of eqs. (40)-(41)), discretized exactly for sample-and-hold inputs.  The filter
states give the references and their exact time derivatives (V_r_dot is needed by eq. (28)):

    V_r = C z_V,   V_r_dot = C A z_V + C B V_c   (C B = 0 here, so V_r_dot = z_V[2]).

Commands are sampled at t_k = k dt and held for one period, so a step at a time that is
not a multiple of dt takes effect at the next sample.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from hsv_casadi.core.lti import cascade_filter_state_space, simulate_zoh, zoh_discretize
from hsv_casadi.core.errors import InputRangeError
from hsv_casadi.core.units import DEG
from hsv_casadi.core.validation import FLIGHT_PATH_RANGE, POSITIVE, SPEED_RANGE, check_dt, check_fields, check_scalar
from hsv_casadi.core.params import NOMINAL_SPEED
from hsv_casadi.core.params import sourced as _f




@dataclass(frozen=True)
class ReferenceFilterSettings:
    """Constants of the command filters F_V (eq. (38)) and F_gamma (eq. (39))."""

    omega_c1: float = _f(0.1, "rad/s", "eq. (40): omega_c1 = 0.1 (F_V first-order factor)", POSITIVE)
    omega_c2: float = _f(0.02, "rad/s", "eq. (40): omega_c2 = 0.02 (F_V second-order factor)", POSITIVE)
    epsilon_c1: float = _f(0.8, "-", "eq. (40): epsilon_c1 = 0.8", POSITIVE)
    omega_c3: float = _f(0.2, "rad/s", "eq. (41): omega_c3 = 0.2 (F_gamma first-order factor)", POSITIVE)
    omega_c4: float = _f(0.03, "rad/s", "eq. (41): omega_c4 = 0.03 (F_gamma second-order factor)", POSITIVE)
    epsilon_c2: float = _f(0.9, "-", "eq. (41): epsilon_c2 = 0.9", POSITIVE)

    def __post_init__(self) -> None:
        check_fields(self, "reference filter setting")


def velocity_filter_state_space(settings: ReferenceFilterSettings = ReferenceFilterSettings()):
    """Continuous (A, B, C, D) of F_V(s), eq. (38); states [lag output, V_r, V_r_dot].

    Parameters
    ----------
    settings : ReferenceFilterSettings
        omega_c1, omega_c2, epsilon_c1 of eq. (40) are used.
    """
    return cascade_filter_state_space(settings.omega_c1, settings.omega_c2, settings.epsilon_c1)


def flight_path_filter_state_space(settings: ReferenceFilterSettings = ReferenceFilterSettings()):
    """Continuous (A, B, C, D) of F_gamma(s), eq. (39); states [lag output, gamma_r, gamma_r_dot].

    Parameters
    ----------
    settings : ReferenceFilterSettings
        omega_c3, omega_c4, epsilon_c2 of eq. (41) are used.
    """
    return cascade_filter_state_space(settings.omega_c3, settings.omega_c4, settings.epsilon_c2)


def discretize_reference_filters(dt: float, settings: ReferenceFilterSettings = ReferenceFilterSettings()) -> dict:
    """Exact-ZOH matrices of both filters for sample period ``dt`` (s).

    Parameters
    ----------
    dt : float
        Sample period, s, > 0.
    settings : ReferenceFilterSettings
        Constants of eqs. (40)-(41).

    Returns
    -------
    dict
        ``{"V": (Ad, Bd, C, A, B), "gamma": (Ad, Bd, C, A, B)}``; A, B are the continuous
        matrices needed for the exact derivative C A z + C B u.
    """
    out = {}
    for key, (A, B, C, _) in (("V", velocity_filter_state_space(settings)),
                              ("gamma", flight_path_filter_state_space(settings))):
        Ad, Bd = zoh_discretize(A, B, dt)
        out[key] = (Ad, Bd, C, A, B)
    return out


def _step_tuple(name: str, values) -> tuple[float, ...]:
    try:
        t = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise InputRangeError(f"{name} must be a sequence of numbers, got {values!r}") from None
    if not all(math.isfinite(v) for v in t):
        raise InputRangeError(f"{name} must be finite, got {t}")
    return t


@dataclass(frozen=True)
class ReferenceScenario:
    """Initial values and step commands of Section 4.1 (SI units, radians).

    Step ``i`` of a channel adds ``*_step_sizes[i]`` to the command from ``*_step_times[i]`` on
    (inclusive).  Times are in s, >= 0 and non-decreasing.
    """

    V0: float = _f(NOMINAL_SPEED, "m/s", "Sections 2 and 4.1: trimmed cruise V = 4590.28 m/s (initial condition)")
    gamma0: float = _f(0.0, "rad", "Section 2: trimmed cruise gamma = 0 rad")
    V_step_times: tuple[float, ...] = _f((100.0,), "s", "Section 4.1: velocity step at t = 100 s")
    V_step_sizes: tuple[float, ...] = _f((500.0,), "m/s", "Section 4.1: +500 m/s")
    gamma_step_times: tuple[float, ...] = _f((100.0, 350.0, 600.0), "s", "Section 4.1: t = 100, 350, 600 s")
    gamma_step_sizes: tuple[float, ...] = _f((0.8 * DEG, -1.1 * DEG, 0.3 * DEG), "rad",
                                             "Section 4.1: +0.8, -1.1, +0.3 deg (sum 0)")

    def __post_init__(self) -> None:
        check_scalar("V0", self.V0, *SPEED_RANGE, "m/s")
        check_scalar("gamma0", self.gamma0, *FLIGHT_PATH_RANGE, "rad")
        for ch in ("V", "gamma"):
            times = _step_tuple(f"{ch}_step_times", getattr(self, f"{ch}_step_times"))
            sizes = _step_tuple(f"{ch}_step_sizes", getattr(self, f"{ch}_step_sizes"))
            if len(times) != len(sizes):
                raise InputRangeError(f"{ch}_step_times ({len(times)}) and {ch}_step_sizes ({len(sizes)}) "
                                      "must have the same length")
            if any(t < 0 for t in times) or any(b < a for a, b in zip(times, times[1:])):
                raise InputRangeError(f"{ch}_step_times must be >= 0 s and non-decreasing, got {times}")
            object.__setattr__(self, f"{ch}_step_times", times)  # normalize lists to hashable tuples
            object.__setattr__(self, f"{ch}_step_sizes", sizes)


def command_steps(t, scenario: ReferenceScenario = ReferenceScenario()):
    """Piecewise-constant commands V_c(t) (m/s) and gamma_c(t) (rad) of Section 4.1, vectorized over ``t`` (s).

    Right-continuous: at a step time the new value applies.

    Parameters
    ----------
    t : array_like
        Times, s, any shape, no NaN.
    scenario : ReferenceScenario
        Initial values and steps.

    Returns
    -------
    V_c, gamma_c : ndarray
        Same shape as ``t``.
    """
    t = np.asarray(t, dtype=float)
    if np.isnan(t).any():
        raise InputRangeError("t has NaN entries; valid range [0, inf) s")

    return (step_sum(t, scenario.V0, scenario.V_step_times, scenario.V_step_sizes),
            step_sum(t, scenario.gamma0, scenario.gamma_step_times, scenario.gamma_step_sizes))


def step_sum(t, initial: float, times, sizes) -> np.ndarray:
    """``initial`` plus ``sizes[i]`` from ``times[i]`` on (``t >= times[i]``), at every ``t`` (vectorized).

    The active steps are added one by one in their given order, then to ``initial``: each value
    depends on its own ``t`` only.  (A matrix product ``(t >= T) @ sizes`` sums in an order that
    BLAS picks by the array's length, so with five or more steps the same ``t`` could round
    differently in different chunks.)  For the paper's scenarios the two agree bit for bit
    (checked at every step of the 800-s flights when this replaced the product).
    """
    t = np.asarray(t, dtype=float)
    if not times:
        return np.full(t.shape, float(initial))
    active = np.zeros(t.shape)
    for when, size in zip(times, sizes):
        active = active + np.where(t >= when, float(size), 0.0)
    return float(initial) + active


def time_grid(duration: float, dt: float) -> np.ndarray:
    """t_k = k dt for k = 0..N with N dt <= duration (to 1e-9 relative): the shared simulation grid."""
    dt = check_dt(dt)
    duration = check_scalar("duration", duration, 0.0, math.inf, "s")
    n = int(math.floor(duration / dt * (1 + 1e-12) + 1e-9)) + 1
    return np.arange(n) * dt


@dataclass(frozen=True, eq=False)
class ReferenceTrajectory:
    """Reference history on t_k = k dt.  Arrays have shape (n,) except the filter states (n, 3)."""

    t: np.ndarray
    V_c: np.ndarray
    gamma_c: np.ndarray
    V_r: np.ndarray
    V_r_dot: np.ndarray
    gamma_r: np.ndarray
    gamma_r_dot: np.ndarray
    z_V: np.ndarray
    z_gamma: np.ndarray


def reference_initial_state(scenario: ReferenceScenario = ReferenceScenario(),
                            settings: ReferenceFilterSettings = ReferenceFilterSettings()):
    """Filter states (z_V, z_gamma) in steady state on (V0, gamma0): [V0, V0, 0] and [gamma0, gamma0, 0].

    Written out rather than solved from A z + B u = 0 so that V_r(0) = V0 to the last bit.

    Parameters
    ----------
    scenario : ReferenceScenario
        Supplies V0 and gamma0.
    settings : ReferenceFilterSettings
        Accepted for symmetry: the equilibrium of a unit-DC-gain cascade does not depend on it.
    """
    return (np.array([scenario.V0, scenario.V0, 0.0]), np.array([scenario.gamma0, scenario.gamma0, 0.0]))


def reference_trajectory(t_grid_dt: float, duration: float, scenario: ReferenceScenario = ReferenceScenario(),
                         settings: ReferenceFilterSettings = ReferenceFilterSettings()) -> ReferenceTrajectory:
    """Whole reference history of Section 4.1, eqs. (38)-(41), vectorized (no per-step Python loop).

    Parameters
    ----------
    t_grid_dt : float
        Sample period dt of the grid t_k = k dt, s.
    duration : float
        Last grid time (inclusive, rounded down to the grid), s.
    scenario : ReferenceScenario
    settings : ReferenceFilterSettings

    Returns
    -------
    ReferenceTrajectory
        Filters start in steady state on (V0, gamma0); the sample-k outputs are those of
        :func:`reference_step_function` applied to z_k and the commands at t_k.
    """
    t = time_grid(duration, t_grid_dt)
    V_c, gamma_c = command_steps(t, scenario)
    mats = discretize_reference_filters(t_grid_dt, settings)
    z0 = dict(zip(("V", "gamma"), reference_initial_state(scenario, settings)))
    out = {}
    for key, u, u0 in (("V", V_c, scenario.V0), ("gamma", gamma_c, scenario.gamma0)):
        Ad, Bd, C, A, B = mats[key]
        # Deviation from the initial equilibrium: exactly zero until the first step, and rounding
        # scales with the step sizes rather than with V0 (the absolute recursion drifts ~1e-10 m/s).
        dz = simulate_zoh(Ad, Bd, u - u0, np.zeros(3))
        out[key] = (z0[key] + dz, u0 + dz @ C[0], dz @ (C @ A)[0] + (u - u0) * (C @ B)[0, 0])
    return ReferenceTrajectory(t=t, V_c=V_c, gamma_c=gamma_c,
                               V_r=out["V"][1], V_r_dot=out["V"][2], gamma_r=out["gamma"][1],
                               gamma_r_dot=out["gamma"][2], z_V=out["V"][0], z_gamma=out["gamma"][0])


def reference_step_function(dt: float, settings: ReferenceFilterSettings = ReferenceFilterSettings()) -> ca.Function:
    """CasADi Function of one exact-ZOH step of F_V and F_gamma (eqs. (38)-(41)).  Built once per ``(dt, settings)``.

    Returns
    -------
    casadi.Function
        ``reference_step(z_V[3], z_gamma[3], V_c, gamma_c)
        -> (z_V_next[3], z_gamma_next[3], V_r, V_r_dot, gamma_r, gamma_r_dot)``:
        z_next = Ad z + Bd u; outputs at the current sample, y = C z and y_dot = C A z + C B u
        (m/s, m/s^2, rad, rad/s).
    """
    # Positional call into the cache: lru_cache keys f(a) and f(a, default) differently.
    return _reference_step_function(check_dt(dt), settings)


@lru_cache(maxsize=32)
def _reference_step_function(dt: float, settings: ReferenceFilterSettings) -> ca.Function:
    mats = discretize_reference_filters(dt, settings)
    z_V, z_g = ca.SX.sym("z_V", 3), ca.SX.sym("z_gamma", 3)
    V_c, g_c = ca.SX.sym("V_c"), ca.SX.sym("gamma_c")
    res = {}
    for key, z, u in (("V", z_V, V_c), ("gamma", z_g, g_c)):
        Ad, Bd, C, A, B = mats[key]
        res[key] = (ca.mtimes(ca.DM(Ad), z) + ca.DM(Bd) * u, ca.mtimes(ca.DM(C), z),
                    ca.mtimes(ca.DM(C @ A), z) + float((C @ B)[0, 0]) * u)
    return ca.Function("reference_step", [z_V, z_g, V_c, g_c],
                       [res["V"][0], res["gamma"][0], res["V"][1], res["V"][2], res["gamma"][1], res["gamma"][2]],
                       ["z_V", "z_gamma", "V_c", "gamma_c"],
                       ["z_V_next", "z_gamma_next", "V_r", "V_r_dot", "gamma_r", "gamma_r_dot"])
