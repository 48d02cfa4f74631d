"""Run-time pieces of the paper's L1 loops: the projection-based adaptation law (15), (24), (31).

CasADi expressions (they embed in larger SX/MX graphs and export to C unchanged) with float
fast paths.  Design numbers are in :mod:`hsv_casadi.control.design`; the loop assembly in
:mod:`hsv_casadi.control.loop`.
"""
from __future__ import annotations

from typing import Union

import casadi as ca

from hsv_casadi.core.validation import check_bounds as _bounds, check_finite_number as _finite
from hsv_casadi.core.validation import check_positive as _positive, is_number as _is_number

Symbolic = Union[ca.SX, ca.MX, ca.DM]
Scalar = Union[float, Symbolic]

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

