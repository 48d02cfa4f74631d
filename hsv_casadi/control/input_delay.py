"""A pure delay of whole controller periods on the actuator commands, inside the generated step (issue 22).

``delayed(ctrl, N)`` is ``ctrl`` with a shift register of the last N commands appended to its state:
the step computes u_k as before, and the plant receives u_{k-N}.  Everything that runs a controller
(the compiled flight, the VM chunks, the exports) sees an ordinary controller with 3 N more states,
so the delay is in the generated code.  The register starts full of the trim input (the vehicle
has been flying the trim command).  N = 0 returns the controller itself: a zero delay is the same
object, the same graph and the same bits.

What it checks: the time-delay margin of :mod:`hsv_casadi.control.loop_analysis` (``hsv simulate
--input-delay``; docs/FIDELITY.md compares the nonlinear runs with the linear prediction).
"""
from __future__ import annotations

import dataclasses
import math
from functools import lru_cache

import casadi as ca

from hsv_casadi.core.errors import InputRangeError

from .controller import Controller

#: The longest input delay accepted, s (far beyond every loop's delay margin).
MAX_INPUT_DELAY = 10.0


def delay_periods(seconds: float, dt: float) -> int:
    """The delay in whole controller periods; a delay that is not a whole number of periods is refused."""
    if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and 0 <= seconds <= MAX_INPUT_DELAY):
        raise InputRangeError(f"input delay = {seconds!r} s is not valid; valid range [0, {MAX_INPUT_DELAY:g}] s "
                              f"in whole controller periods ({dt:g} s)")
    n = int(round(seconds / dt))
    if abs(n * dt - seconds) > 1e-9 * max(1.0, seconds):
        raise InputRangeError(f"input delay = {seconds:g} s is not a whole number of controller periods "
                              f"(dt = {dt:g} s); valid: k * {dt:g} s, e.g. {n * dt:g} s")
    return n


def delayed(ctrl: Controller, periods: int) -> Controller:
    """``ctrl`` whose commands reach the plant ``periods`` controller periods late (module doc)."""
    if periods == 0:
        return ctrl
    if not (isinstance(periods, int) and periods > 0):
        raise ValueError(f"periods must be a whole number >= 0, got {periods!r}")
    return _delayed(ctrl, periods)


@lru_cache(maxsize=16)
def _delayed(ctrl: Controller, periods: int) -> Controller:
    nc, N = ctrl.n_state, periods
    c = ca.SX.sym("c", nc + 3 * N)
    x = ca.SX.sym("x", 7)
    V_c, gamma_c, kappa_c = ca.SX.sym("V_c"), ca.SX.sym("gamma_c"), ca.SX.sym("kappa_c")
    c_next, u, aux = ctrl.step(c[:nc], x, V_c, gamma_c, kappa_c)
    line = c[nc:]  # [u_{k-1}; u_{k-2}; ...; u_{k-N}]
    step = ca.Function(f"{ctrl.step.name()}_delay{N}", [c, x, V_c, gamma_c, kappa_c],
                       [ca.vertcat(c_next, u, line[:3 * (N - 1)]), line[3 * (N - 1):], aux],
                       ["c", "x", "V_c", "gamma_c", "kappa_c"], ["c_next", "u", "aux"])
    x0, u0 = ca.SX.sym("x0", 7), ca.SX.sym("u0", 3)
    k0, V0, g0 = ca.SX.sym("kappa0"), ca.SX.sym("V0"), ca.SX.sym("gamma0")
    init = ca.Function(f"{ctrl.init.name()}_delay{N}", [x0, u0, k0, V0, g0],
                       [ca.vertcat(ctrl.init(x0, u0, k0, V0, g0), ca.repmat(u0, N, 1))],
                       ["x0", "u0", "kappa0", "V0", "gamma0"], ["c0"])
    layout = {**ctrl.layout, "input_delay": slice(nc, nc + 3 * N)}
    return dataclasses.replace(ctrl, step=step, init=init, layout=layout)
