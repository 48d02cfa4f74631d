"""The benchmark's hand-written NumPy reference: the closed loop as a Python user would write it.

The speed-up requirement judges the generated flight against "a plain numpy RK4 implementation of the
same closed loop (what a Python user would write)".  This module is that implementation, written by hand from
the paper's equations and the project's design objects, not generated from the CasADi graph:

* the plant, eqs. (1)-(5) with the Table 1 multipliers, as ``dynamics(x, u, p)`` and ``rk4_step``
  (classical RK4 over the controller period, ``substeps`` steps, input and multipliers held);
* the reference filters (38)-(41) and the kappa filter (36)-(37), exact-ZOH matrix recursions;
* each of the three L1 loops: the control law (16)/(25)/(32) from the D(s) state, the projection
  adaptation laws (15)/(24)/(31) (projected Euler step, saturated), the predictor (14)/(23)/(30)
  and D(s) advanced by their ZOH matrices;
* the throttle clip, the moment (34) and the clipped closed-form allocation (35).

It is written the way a competent NumPy user would: states and matrices are ``np.ndarray``, one
function per block, matrix-vector products with ``@``, ``np.sin``/``np.exp``/``np.clip``; the
constants and the discretized matrices come from the project's design objects
(:func:`~hsv_casadi.control.controller.build_controller`, :mod:`hsv_casadi.control.design`,
``VehicleParams``/``AeroCoefficients``) and are computed once, before the loop.  Nothing is made
deliberately slow (no per-step allocation of big arrays, no per-step re-design, no CasADi call in
the loop) and nothing is micro-optimised (no flattening to scalars, no code generation).

Its purpose is the benchmark reference of the speed-up requirement (``hsv bench``: ``numpy_handwritten_reference``)
and an independent cross-check of the generated step: ``tests/test_numpy_reference.py`` checks it
against :func:`sims.closed_loop.closed_loop_function` step by step and over a short flight.  It
covers the paper's controller with the default options (``l1``, closed-form allocator, truncated or
instantaneous norm, ``error`` velocity reference, ``applied`` adaptation input).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hsv_casadi.control.controller import Controller, build_controller
from hsv_casadi.control.kappa_filter import kappa_filter_state_space
from hsv_casadi.control.references import command_steps, discretize_reference_filters
from hsv_casadi.core.lti import discretize, zoh_discretize
from hsv_casadi.core.model import NX
from hsv_casadi.core.uncertain import PAPER_PARAMETERS, UNCERTAIN_PARAMETERS, check_parameter_set
from sims.scenarios import SCENARIOS, SimulationOptions
from trim import trim


#: The model terms a multiplier can scale, in the order :meth:`NumpyClosedLoop.dynamics` unpacks them.
_TERMS = ("C_L", "C_D", "C_M_alpha", "C_M_q", "c_e", "C_T", "mass")


@dataclass(frozen=True)
class LoopMatrices:
    """One L1 loop's run-time constants: ZOH predictor and D(s) matrices, P b, gains, projection sets."""

    n: int  # loop state size
    Ad_p: np.ndarray  # predictor x_hat_next = Ad_p x_hat + Bd_p eta
    Bd_p: np.ndarray
    Ad_D: np.ndarray  # D(s): z_next = Ad_D z + Bd_D (eta - k_g r), u = -k C_D z
    Bd_D: np.ndarray
    C_D: np.ndarray
    Pb: np.ndarray
    k_g: float
    feedback_gain: float
    adaptation_gain: float
    bounds: dict  # "omega" / "chi" / "sigma" -> (lo, hi)
    epsilon: float
    slices: dict  # "x_hat", "omega", ... -> slice of the loop's own state


def loop_matrices(ctrl: Controller, name: str) -> LoopMatrices:
    """The constants of loop ``name`` of ``ctrl``, from its design (discretized as the controller does)."""
    ls = ctrl.loops[name]
    design, dt = ls.design, ls.dt
    A_m, b, _ = design.matrices()
    Ad_p, Bd_p, _, _ = discretize(A_m, b, np.eye(design.n), np.zeros((design.n, 1)), dt)
    A_D, B_D, C_D = ls.D_realization
    Ad_D, Bd_D, _, _ = discretize(A_D, B_D, C_D, np.zeros((1, 1)), dt)
    B = design.bounds
    return LoopMatrices(design.n, Ad_p, Bd_p.ravel(), Ad_D, Bd_D.ravel(), C_D.ravel(), (ls.P @ b).ravel(),
                        float(ls.k_g), float(design.feedback_gain), float(design.adaptation_gain),
                        {"omega": B.omega, "chi": B.chi, "sigma": B.sigma}, float(B.epsilon), dict(ls.layout))


class NumpyClosedLoop:
    """One closed-loop period ``(X, w) -> X_next`` of the paper's L1 controller and the plant, in NumPy.

    ``X = [x (7 plant states); c (controller state)]``, ``w = [V_c, gamma_c, kappa_c, p]`` (``p``: the
    multipliers of ``parameters``, the paper's five by default), as for
    :func:`hsv_casadi.control.closed_loop_function.closed_loop_function`.

    Parameters
    ----------
    ctrl : Controller
        The paper's controller (``kind == "l1"``, closed-form allocator); supplies the design, the
        vehicle constants, the period and the state layout.
    substeps : int
        RK4 steps per controller period.
    parameters : sequence of str
        The plant's uncertain parameters (registry names of :mod:`hsv_casadi.core.uncertain`).
    """

    def __init__(self, ctrl: Controller, substeps: int = 1, parameters: tuple = PAPER_PARAMETERS):
        S = ctrl.settings
        if ctrl.step.name() != "l1_controller_step" or S.allocator != "closed-form" or S.adaptation_input != "applied":
            raise ValueError("the NumPy reference implements the paper's l1 controller with the closed-form "
                             "allocator and applied adaptation input only")
        self.params, self.aero, self.dt, self.substeps = ctrl.params, ctrl.aero, S.dt, int(substeps)
        self.truncated_norm = S.norm == "truncated"
        self.velocity_reference_is_error = S.velocity_reference == "error"
        self.layout = {k: ctrl.layout[k] for k in ("ref", "kappa", "velocity", "flight_path", "pitch")}
        self.loops = {name: loop_matrices(ctrl, name) for name in ("velocity", "flight_path", "pitch")}
        ref = discretize_reference_filters(S.dt)
        self.ref = {key: (Ad, Bd.ravel(), C.ravel(), (C @ A).ravel(), float((C @ B)[0, 0]))
                    for key, (Ad, Bd, C, A, B) in ref.items()}
        A, B, C, _ = kappa_filter_state_space()
        Ad, Bd = zoh_discretize(A, B, S.dt)
        self.kappa = (Ad, Bd.ravel(), C.ravel())
        self.c_next = np.zeros(ctrl.n_state)  # filled in place each step
        # Where each model term's multiplier sits in p (None: not in the set, factor 1).
        at = {UNCERTAIN_PARAMETERS[n].term: i for i, n in enumerate(check_parameter_set(parameters))}
        self.term_index = tuple(at.get(t) for t in _TERMS)

    # --- plant, eqs. (1)-(5) ------------------------------------------------------------------
    def thrust_coefficient(self, beta):
        A = self.aero
        return A.thrust_lean_slope * beta if beta < 1 else A.thrust_rich_offset + A.thrust_rich_slope * beta

    def dynamics(self, x, u, p):
        """dx/dt of eqs. (1) and (4) with the multipliers ``p`` (order of the parameter set)."""
        P, A = self.params, self.aero
        V, h, alpha, gamma, q, beta, beta_dot = x
        beta_c, delta_e, phi = u
        eps_CL, eps_CD, eps_CMa, eps_CMq, eps_CMde, eps_CT, eps_m = (1.0 if i is None else p[i] for i in self.term_index)
        rho = P.sea_level_density * np.exp(-h / P.density_scale_height)  # eq. (3)
        qS = 0.5 * rho * V**2 * P.reference_area
        r = h + P.earth_radius
        c_e = eps_CMde * P.elevator_coefficient
        C_L = eps_CL * A.lift_alpha * alpha  # eq. (5)
        C_D = eps_CD * (A.drag_alpha2 * alpha**2 + A.drag_alpha * alpha + A.drag_zero)
        C_M_alpha = eps_CMa * (A.moment_alpha2 * alpha**2 + A.moment_alpha * alpha + A.moment_zero)
        damping = A.pitch_damping_alpha2 * alpha**2 + A.pitch_damping_alpha * alpha + A.pitch_damping_zero
        C_M_q = eps_CMq * q * P.mean_chord / (2 * V) * damping
        C_M_de0 = -c_e * alpha
        lift, drag, thrust = qS * C_L, qS * C_D, qS * (eps_CT * self.thrust_coefficient(beta))  # eq. (2)
        control_moment = qS * P.mean_chord * c_e * delta_e + thrust * P.nozzle_arm * np.sin(phi)
        moment = qS * P.mean_chord * (C_M_alpha + C_M_de0 + C_M_q) + control_moment
        mu, m = P.gravitational_parameter, eps_m * P.mass
        V_dot = (thrust * np.cos(alpha + phi) - drag) / m - mu * np.sin(gamma) / r**2  # eq. (1)
        gamma_dot = (lift + thrust * np.sin(alpha + phi)) / (m * V) - (mu - V**2 * r) * np.cos(gamma) / (V * r**2)
        wn, zeta = P.engine_natural_frequency, P.engine_damping
        beta_ddot = -2 * zeta * wn * beta_dot - wn**2 * beta + wn**2 * beta_c  # eq. (4)
        return np.array([V_dot, V * np.sin(gamma), q - gamma_dot, gamma_dot, moment / P.pitch_inertia, beta_dot,
                         beta_ddot])

    def rk4_step(self, x, u, p):
        """The plant over one controller period: ``substeps`` classical RK4 steps, ``u`` and ``p`` held."""
        h = self.dt / self.substeps
        for _ in range(self.substeps):
            k1 = self.dynamics(x, u, p)
            k2 = self.dynamics(x + h / 2 * k1, u, p)
            k3 = self.dynamics(x + h / 2 * k2, u, p)
            k4 = self.dynamics(x + h * k3, u, p)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x

    # --- reference and kappa filters, eqs. (36)-(41) --------------------------------------------
    def reference_filter(self, key, z, command):
        """``(z_next, y, y_dot)`` of F_V or F_gamma: exact ZOH, y = C z, y_dot = C A z + C B u."""
        Ad, Bd, C, CA, CB = self.ref[key]
        return Ad @ z + Bd * command, C @ z, CA @ z + CB * command

    def kappa_filter(self, z, kappa_c):
        """``(z_next, kappa_f)`` of F_p: exact ZOH, output clipped to [0, 1]."""
        Ad, Bd, C = self.kappa
        return Ad @ z + Bd * kappa_c, np.clip(C @ z, 0.0, 1.0)

    # --- one L1 loop, eqs. (14)-(16), (23)-(25), (30)-(32) --------------------------------------
    @staticmethod
    def loop_command(lm: LoopMatrices, s):
        """u = -k C_D z (D(s) strictly proper: no algebraic loop)."""
        return -lm.feedback_gain * (lm.C_D @ s[lm.slices["z"]])

    @staticmethod
    def projection(theta, y, bounds, epsilon):
        """Proj(theta, y) of Hovakimyan & Cao on [lo, hi] (see :func:`hsv_casadi.control.l1.projection`)."""
        lo, hi = bounds
        z = (theta - (0.5 * hi + 0.5 * lo)) / (0.5 * hi - 0.5 * lo)
        f = ((1.0 + epsilon) * z * z - 1.0) / epsilon
        return y * (1.0 - f) if (f > 0 and y * z > 0) else y

    def adapt(self, lm: LoopMatrices, theta, y, which):
        """One projected Euler step of theta_dot = Gamma Proj(theta, y), saturated to the bounds."""
        lo, hi = lm.bounds[which]
        step = self.dt * (lm.adaptation_gain * self.projection(theta, y, lm.bounds[which], lm.epsilon))
        return np.clip(theta + step, lo, hi)

    def loop_step(self, lm: LoopMatrices, s, xm, r, u_applied, out):
        """Advance one loop's state ``s`` into ``out``: laws, then predictor and D(s) with the new estimates."""
        sl = lm.slices
        x_hat, z = s[sl["x_hat"]], s[sl["z"]]
        xnorm = np.max(np.abs(xm))
        norm = max(s[sl["norm"]][0], xnorm) if self.truncated_norm else xnorm
        y = -((x_hat - xm) @ lm.Pb)  # -x_tilde^T P b
        omega = self.adapt(lm, s[sl["omega"]][0], y * u_applied, "omega")
        chi = self.adapt(lm, s[sl["chi"]][0], y * norm, "chi")
        sigma = self.adapt(lm, s[sl["sigma"]][0], y, "sigma")
        eta = omega * u_applied + chi * norm + sigma  # semi-implicit Euler: the updated estimates
        out[sl["x_hat"]] = lm.Ad_p @ x_hat + lm.Bd_p * eta
        out[sl["omega"]], out[sl["chi"]], out[sl["sigma"]] = omega, chi, sigma
        out[sl["z"]] = lm.Ad_D @ z + lm.Bd_D * (eta - lm.k_g * r)
        out[sl["norm"]] = norm

    # --- allocation, eqs. (34)-(35) ------------------------------------------------------------
    def allocate(self, delta_M, kappa, qbar, thrust):
        """Clipped closed form (35): ``(delta_e, phi)``; an effector without authority gets 0."""
        P = self.params
        nozzle_authority = thrust * P.nozzle_arm
        sin_phi = kappa * delta_M / nozzle_authority if nozzle_authority > 1e-6 else 0.0
        phi = np.clip(np.arcsin(np.clip(sin_phi, -1.0, 1.0)), -P.nozzle_limit, P.nozzle_limit)
        effectiveness = qbar * P.reference_area * P.mean_chord * P.elevator_coefficient
        delta_e = (1 - kappa) * delta_M / effectiveness if effectiveness > 1e-6 else 0.0
        return np.clip(delta_e, -P.elevator_limit, P.elevator_limit), phi

    # --- the whole period ----------------------------------------------------------------------
    def controller_step(self, c, x, V_c, gamma_c, kappa_c):
        """``(c_next, u)``: the L1 controller's next state and the command [beta_c, delta_e, phi] held for dt."""
        P, A, L, lm = self.params, self.aero, self.layout, self.loops
        V, h, alpha, gamma, q = x[:5]
        ref = c[L["ref"]]
        c_next = self.c_next
        zV_next, V_r, V_r_dot = self.reference_filter("V", ref[:3], V_c)
        zg_next, gamma_r, _ = self.reference_filter("gamma", ref[3:], gamma_c)
        c_next[L["ref"]] = np.concatenate([zV_next, zg_next])
        c_next[L["kappa"]], kappa_f = self.kappa_filter(c[L["kappa"]], kappa_c)
        s_V, s_g, s_q = c[L["velocity"]], c[L["flight_path"]], c[L["pitch"]]
        beta_c_raw = self.loop_command(lm["velocity"], s_V)
        theta_c = self.loop_command(lm["flight_path"], s_g)
        delta_M_c = self.loop_command(lm["pitch"], s_q)
        beta_c = np.clip(beta_c_raw, P.throttle_min, P.throttle_max)
        qbar = 0.5 * (P.sea_level_density * np.exp(-h / P.density_scale_height)) * V**2  # nominal model
        thrust = qbar * P.reference_area * self.thrust_coefficient(beta_c)
        delta_e, phi = self.allocate(P.pitch_inertia * delta_M_c, kappa_f, qbar, thrust)
        allocated = (qbar * P.reference_area * P.mean_chord * P.elevator_coefficient * delta_e
                     + thrust * P.nozzle_arm * np.sin(phi))
        r_V = 0.0 if self.velocity_reference_is_error else V_r
        self.loop_step(lm["velocity"], s_V, np.array([V - V_r]), r_V, beta_c, c_next[L["velocity"]])
        self.loop_step(lm["flight_path"], s_g, np.array([gamma]), gamma_r, theta_c, c_next[L["flight_path"]])
        self.loop_step(lm["pitch"], s_q, np.array([alpha + gamma, q]), theta_c, allocated / P.pitch_inertia,
                       c_next[L["pitch"]])
        return c_next, np.array([beta_c, delta_e, phi])

    def step(self, X, w):
        """``X_next`` after one controller period (a new array; ``X`` is not changed)."""
        x, c = X[:NX], X[NX:]
        c_next, u = self.controller_step(c, x, w[0], w[1], w[2])
        return np.concatenate([self.rk4_step(x, u, w[3:]), c_next])


def nominal_flight_setup(duration: float):
    """``(ctrl, X0, W, dt)`` of nominal ``paper-case2``: trim, controller at rest, one row of w per step."""
    scenario, options = SCENARIOS["paper-case2"], SimulationOptions(nominal=True)
    ref, schedule = scenario.reference, scenario.runs[0]
    ctrl = build_controller(options.controller, options.params, options.aero)
    point = trim(ref.V0, scenario.altitude, ref.gamma0, schedule.initial, params=options.params, aero=options.aero)
    X0 = np.concatenate([point.x, ctrl.initial_state(point.x, point.u, schedule.initial, ref.V0, ref.gamma0)])
    dt = options.controller.dt
    n = int(round(duration / dt))
    t = np.arange(n) * dt
    V_c, gamma_c = command_steps(t, ref)
    W = np.column_stack([V_c, gamma_c, schedule.value(t), np.ones((n, 5))])
    return ctrl, X0, W, dt


def time_numpy_loop(duration: float = 2.0) -> dict:
    """Fly nominal ``paper-case2`` for ``duration`` s with the hand-written NumPy loop; time it.

    Same flight and return keys as :func:`hsv_casadi.bench.python_reference.time_python_loop`:
    ``{"simulated_s", "steps", "wall_time_s", "cpu_time_s", "us_per_step", "final_state"}``.

    Parameters
    ----------
    duration : float
        Simulated time, s (the cost is linear in it: one identical step per period).
    """
    ctrl, X, W, dt = nominal_flight_setup(duration)
    loop = NumpyClosedLoop(ctrl)
    n = W.shape[0]
    c0, t0 = time.process_time(), time.perf_counter()
    for k in range(n):
        X = loop.step(X, W[k])
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"simulated_s": n * dt, "steps": n, "wall_time_s": wall, "cpu_time_s": cpu, "us_per_step": 1e6 * wall / n,
            "final_state": X}
