"""One L1 loop discretized at the controller period: predictor (14)/(23)/(30), laws (15)/(24)/(31), control (16)/(25)/(32)."""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from hsv_casadi.core.lti import discretize

from . import l1
from .design import LoopDesign


class Layout:
    """Named slices of a flat state vector."""

    def __init__(self, parts: list[tuple[str, int]]):
        self.slices, start = {}, 0
        for name, size in parts:
            self.slices[name] = slice(start, start + size)
            start += size
        self.size = start

    def split(self, v) -> dict:
        return {k: v[s] for k, s in self.slices.items()}

    def join(self, parts: dict):
        return ca.vertcat(*[parts[k] for k in self.slices])




@dataclass(frozen=True, eq=False)
class LoopStep:
    """One L1 loop discretized at ``dt``.

    ``command(s) -> u`` is the loop's output (16)/(25)/(32) for its state ``s``;
    ``step(s, x, r, u_applied) -> (s_next, eta_hat)`` advances the state given the measured loop
    state ``x``, the reference ``r`` and the input the plant actually received (``u`` itself
    when nothing clips it).  ``s`` holds (slices in ``layout``) the predictor ``x_hat``, the
    estimates ``omega``, ``chi``, ``sigma``, the D(s) state ``z`` and the running norm ``norm``.
    """

    design: LoopDesign
    dt: float
    step: ca.Function
    command: ca.Function
    layout: dict
    D_realization: tuple
    P: np.ndarray
    k_g: float


def loop_step(loop: LoopDesign, dt: float, norm: str = "truncated", gain_input: bool = False) -> LoopStep:
    """Build one loop's sampled-data step (eqs. (14)-(16), (23)-(25) or (30)-(32)), once per arguments.

    Parameters
    ----------
    loop : LoopDesign
        Design numbers of the loop.
    dt : float
        Controller period, s.
    norm : str
        ``"truncated"`` (sup of |x| over [0, t]) or ``"instantaneous"`` (|x(t)|) for ||x_t||_Loo.
    gain_input : bool
        If True, ``command`` takes a second input ``gain_scale`` multiplying the feedback gain k
        (a scheduled gain, :mod:`hsv_casadi.control.scheduled`); False (the paper's loops) keeps k constant.
    """
    return _loop_step(loop, float(dt), norm, bool(gain_input))  # positional: lru_cache keys f(a), f(a, default) apart


@lru_cache(maxsize=32)
def _loop_step(loop: LoopDesign, dt: float, norm: str, gain_input: bool = False) -> LoopStep:
    A_D, B_D, C_D, D_D = loop.filter_realization()
    if np.any(np.abs(D_D) > 0):
        raise ValueError(f"D(s) of the {loop.name} loop must be strictly proper")
    Am, b, _ = loop.matrices()
    Ad_p, Bd_p, _, _ = (ca.DM(M) for M in discretize(Am, b, np.eye(loop.n), np.zeros((loop.n, 1)), dt))
    Ad_D, Bd_D, Cd_D, _ = (ca.DM(M) for M in discretize(A_D, B_D, C_D, D_D, dt))
    P, k_g = loop.P, loop.k_g
    Pb = ca.DM(P @ b)
    layout = Layout([("x_hat", loop.n), ("omega", 1), ("chi", 1), ("sigma", 1), ("z", A_D.shape[0]), ("norm", 1)])
    s_sym = ca.SX.sym("s", layout.size)
    xm = ca.SX.sym("x", loop.n)
    r = ca.SX.sym("r")
    u_applied = ca.SX.sym("u_applied")
    s = layout.split(s_sym)
    u = -loop.feedback_gain * ca.mtimes(Cd_D, s["z"])  # (16)/(25)/(32); D strictly proper: no algebraic loop
    if gain_input:
        gain_scale = ca.SX.sym("gain_scale")
        command = ca.Function(f"l1_{loop.name}_scheduled_command", [s_sym, gain_scale], [gain_scale * u],
                              ["s", "gain_scale"], ["u"])
    else:
        command = ca.Function(f"l1_{loop.name}_command", [s_sym], [u], ["s"], ["u"])
    xnorm = ca.mmax(ca.fabs(xm))
    nrm = ca.fmax(s["norm"], xnorm) if norm == "truncated" else xnorm
    y = -ca.mtimes((s["x_hat"] - xm).T, Pb)  # -x_tilde^T P b of (15)/(24)/(31)
    B, G, eps = loop.bounds, loop.adaptation_gain, loop.bounds.epsilon
    # The laws and the predictor see the input the plant actually gets (u clipped by an actuator or
    # allocation limit), so that a saturated command does not corrupt the estimates (docs/FIDELITY.md).
    omega = l1.projected_update(s["omega"], y * u_applied, G, dt, B.omega, eps)
    chi = l1.projected_update(s["chi"], y * nrm, G, dt, B.chi, eps)
    sigma = l1.projected_update(s["sigma"], y, G, dt, B.sigma, eps)
    eta = omega * u_applied + chi * nrm + sigma  # with the updated estimates (semi-implicit Euler)
    nxt = {"x_hat": ca.mtimes(Ad_p, s["x_hat"]) + ca.mtimes(Bd_p, eta),  # predictor (14), exact ZOH
           "omega": omega, "chi": chi, "sigma": sigma,
           "z": ca.mtimes(Ad_D, s["z"]) + ca.mtimes(Bd_D, eta - k_g * r), "norm": nrm}
    fn = ca.Function(f"l1_{loop.name}_step", [s_sym, xm, r, u_applied], [layout.join(nxt), eta],
                     ["s", "x", "r", "u_applied"], ["s_next", "eta_hat"])
    return LoopStep(loop, dt, fn, command, dict(layout.slices), (A_D, B_D, C_D), P, k_g)
