"""The paper's three L1 adaptive loops and the allocation, as one sampled-data CasADi step.

Loops (all with the paper's design numbers):

* pitch (inner) loop, eqs. (12)-(20): state [theta, q], virtual input Delta M_c (rad/s^2);
* flight-path loop, eqs. (21)-(26): state gamma, virtual input theta_c (rad);
* velocity loop, eqs. (27)-(33): state V_e = V - V_r, input beta_c.

Each loop is the L1 architecture of Hovakimyan & Cao: the state predictor (14)/(23)/(30),
the projection-based adaptation laws (15)/(24)/(31), and the control law
u(s) = -k D(s) (eta_hat(s) - k_g r(s)) of (16)/(25)/(32), with
eta_hat = omega_hat u + chi_hat ||x_t|| + sigma_hat.

Discretization at the controller period ``dt`` (what the generated C will run):

1. u_k = -k C_D z_k (D(s) is strictly proper, so no algebraic loop);
2. x_tilde_k = x_hat_k - x_k; each estimate takes one projected Euler step
   (:func:`hsv_casadi.control.l1.projected_update`);
3. eta_hat_k is formed with the *updated* estimates (semi-implicit / symplectic Euler:
   with Gamma up to 1.5e5 the predictor-adaptation pair oscillates at ~270 rad/s and
   plain forward Euler would amplify it);
4. predictor and D(s) advance by their exact zero-order-hold discretizations.

The allocation turns Delta M = I_yy Delta M_c (eq. (34)) into delta_e and phi with the
closed form (35), using the kappa filtered by (36)-(37), the *nominal* model's dynamic
pressure rho(h) V^2 / 2 and thrust q_bar S C_T(beta_c) (the paper: "uses system state V,
control signal beta_c and Delta M'").
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Optional

import casadi as ca
import numpy as np

import allocation
import trim
from allocation.closed_form import closed_form_allocation_function
from allocation.qp import QPAllocatorSettings, exact_allocation_function
from hsv_casadi.core.build_memo import exact_text, memoized_build, prime_fingerprint
from hsv_casadi.core.effectiveness import delivered_moment, dynamic_pressure, thrust
from hsv_casadi.core.errors import InputRangeError
from hsv_casadi.core.model import vehicle_model
from hsv_casadi.core.options import ADAPTATION_INPUTS, ALLOCATORS, NORMS, VELOCITY_REFERENCES, check_choice
from hsv_casadi.core.params import AeroCoefficients, VehicleParams
from hsv_casadi.core.params import sourced as _f
from hsv_casadi.core.validation import check_scalar

from .design import LoopDesign, flight_path_loop, pitch_loop, velocity_loop
from .kappa_filter import kappa_filter_steady_state, kappa_filter_step_function
from .loop import Layout, loop_step
from .references import reference_step_function

#: The packages whose code builds a controller (the key of :func:`memoized_controller`; ``l1-scheduled`` trims).
BUILD_ROOTS = tuple(Path(m.__file__).resolve().parent for m in (allocation, trim)) + (Path(__file__).resolve().parents[1],)
prime_fingerprint(BUILD_ROOTS)  # the code as imported (hsv_casadi/core/build_memo.py)


@dataclass(frozen=True)
class ControllerSettings:
    """Everything that defines the sampled-data controller (hashable: it keys the Function cache)."""

    dt: float = _f(1e-3, "s", "assumption: 1 kHz; the pitch predictor/adaptation pair rings at ~270 rad/s (Gamma = 1.5e5)")
    norm: str = _f("truncated", "-", "||x_t||_Loo of (14): 'truncated' = sup over [0, t] (the book's definition) or 'instantaneous'")
    velocity_reference: str = _f("error", "-", "eq. (32): 'error' uses r = 0 for the error state V_e; 'literal' uses k_g V_r as printed")
    adaptation_input: str = _f("applied", "-", "paper silent: 'applied' feeds the laws and predictors the clipped "
                               "throttle and the delivered moment; 'commanded' the loops' own outputs")
    allocator: str = _f("closed-form", "-", "'closed-form': eq. (35) clipped; 'qp': position- and rate-limited QP "
                        "(allocation/qp.py), solved exactly in the step")
    qp: QPAllocatorSettings = field(default_factory=QPAllocatorSettings)
    pitch: LoopDesign = field(default_factory=pitch_loop)
    flight_path: LoopDesign = field(default_factory=flight_path_loop)
    velocity: LoopDesign = field(default_factory=velocity_loop)

    def __post_init__(self) -> None:
        check_scalar("controller dt", self.dt, 1e-6, 0.01, "s")
        check_choice("norm", self.norm, NORMS)
        check_choice("velocity_reference", self.velocity_reference, VELOCITY_REFERENCES)
        check_choice("adaptation_input", self.adaptation_input, ADAPTATION_INPUTS)
        check_choice("allocator", self.allocator, ALLOCATORS)


AUX_NAMES: tuple[str, ...] = (
    "V_r", "V_r_dot", "gamma_r", "gamma_r_dot", "theta_c", "delta_M_c", "kappa_f", "beta_c_unclipped",
    "delta_e_unclipped", "sin_phi_unclipped", "sat_throttle", "sat_elevator", "sat_nozzle",
    "pitch.omega", "pitch.chi", "pitch.sigma", "flight_path.omega", "flight_path.chi", "flight_path.sigma",
    "velocity.omega", "velocity.chi", "velocity.sigma", "model_dynamic_pressure", "model_thrust",
    "allocated_moment", "delta_e_prev", "phi_prev",
)


@dataclass(frozen=True, eq=False)  # hashed by identity: it is built once and cached
class Controller:
    """The compiled-once controller of one (vehicle, settings) pair.

    Attributes
    ----------
    step : casadi.Function
        ``(c[n_c], x[7], V_c, gamma_c, kappa_c) -> (c_next, u[3], aux[len(AUX_NAMES)])``:
        controller state, measured plant state [V, h, alpha, gamma, q, beta, beta_dot],
        commanded speed (m/s), flight-path angle (rad) and nozzle share; returns the next
        controller state, the actuator command [beta_c, delta_e, phi] held for ``dt``,
        and diagnostics named by :data:`AUX_NAMES`.
    layout : dict
        Name -> slice of the controller state vector.
    init : casadi.Function
        ``(x0[7], u0[3], kappa0, V0, gamma0) -> c0``: the state at rest on a trim.
    kind : str
        ``"l1"`` (the paper's loops) or ``"baseline"`` (fixed-gain PI, :mod:`hsv_casadi.control.baseline`).
    constant_parts : tuple of str
        Layout parts the step carries unchanged: design constants held as state (the baseline's
        gains), so that one step serves every design; a linearization leaves them out.
    """

    settings: ControllerSettings
    params: VehicleParams
    aero: AeroCoefficients
    step: ca.Function
    layout: dict
    loops: dict
    init: Optional[ca.Function] = None
    kind: str = "l1"
    constant_parts: tuple = ()

    @property
    def n_state(self) -> int:
        return self.step.size1_in(0)

    def constant_indices(self) -> np.ndarray:
        """Indices of the controller states in the ``constant_parts`` (sorted); :meth:`dynamic_indices` the rest."""
        return np.array(sorted({i for n in self.constant_parts for i in range(self.n_state)[self.layout[n]]}), dtype=int)

    def dynamic_indices(self) -> np.ndarray:
        """Indices of the controller states the step moves (every index but the ``constant_parts``)."""
        return np.setdiff1d(np.arange(self.n_state), self.constant_indices())

    def initial_state(self, x0, u0, kappa0: float, V0: float, gamma0: float) -> np.ndarray:
        """Controller state at rest on a trim (plant state ``x0``, input ``u0``, commands V0, gamma0, kappa0).

        For the L1 loops: predictors start on the measurement (eqs. (14), (23), (30)); omega_hat
        starts at the nominal input gain of each loop, chi_hat at 0, and sigma_hat so that the
        predictor is at rest; the D(s) states reproduce the trim commands.  See docs/FIDELITY.md.
        """
        kappa_filter_steady_state(kappa0)  # validates kappa0 in [0, 1]
        c0 = np.asarray(self.init(np.asarray(x0, float), np.asarray(u0, float), float(kappa0), float(V0),
                                  float(gamma0))).ravel()
        for name, ls in self.loops.items():
            for label in ("omega", "sigma"):
                value = float(c0[self.layout[f"{name}.{label}"]][0])
                lo, hi = getattr(ls.design.bounds, label)
                if not lo <= value <= hi:
                    raise InputRangeError(f"initial {name} {label}_hat = {value:.4g} lies outside its projection "
                                     f"bounds [{lo:g}, {hi:g}]; widen EstimateBounds.{label}")
        return c0


def build_controller(settings: ControllerSettings = ControllerSettings(), params: VehicleParams = VehicleParams(),
                     aero: AeroCoefficients = AeroCoefficients()) -> Controller:
    """Build the controller step Function once per (settings, params, aero).

    Parameters
    ----------
    settings : ControllerSettings
        Period, norm and eq. (32) options, the three loop designs.
    params, aero :
        The nominal vehicle the allocation's model uses.
    """
    return _build_controller(settings, params, aero)


def build_for_run(settings: ControllerSettings, params: VehicleParams, aero: AeroCoefficients, point=None,
                  kind_settings=None) -> Controller:
    """The registry's builder of ``l1`` (:mod:`hsv_casadi.core.registry`): the paper's controller; it needs no trim."""
    if kind_settings is not None:
        raise TypeError("the l1 controller has no settings of its own beyond ControllerSettings")
    return build_controller(settings, params, aero)


@dataclass(frozen=True, eq=False)
class FrontEnd:
    """Symbols and signals every controller shares: inputs, reference (38)-(41) and kappa (36)-(37) filters."""

    c: ca.SX
    x: ca.SX
    V_c: ca.SX
    gamma_c: ca.SX
    kappa_c: ca.SX
    parts: dict  # named slices of c
    nxt: dict  # next values of the filter slices
    V_r: ca.SX
    V_r_dot: ca.SX
    gamma_r: ca.SX
    gamma_r_dot: ca.SX
    kappa_f: ca.SX


def front_end(dt: float, loop_parts: list, allocator: str = "closed-form") -> tuple:
    """Controller inputs and the shared filters; ``loop_parts`` are the (name, size) of the loop states.

    The QP allocator adds the previous deflections [delta_e, phi] (its rate limits) as state ``alloc_prev``.
    """
    layout = Layout([("ref", 6), ("kappa", 3)] + loop_parts + ([("alloc_prev", 2)] if allocator == "qp" else []))
    c = ca.SX.sym("c", layout.size)
    x = ca.SX.sym("x", 7)
    V_c, gamma_c, kappa_c = ca.SX.sym("V_c"), ca.SX.sym("gamma_c"), ca.SX.sym("kappa_c")
    s = layout.split(c)
    zV_n, zg_n, V_r, V_r_dot, gamma_r, gamma_r_dot = reference_step_function(dt)(s["ref"][:3], s["ref"][3:], V_c,
                                                                                  gamma_c)  # (38)-(41)
    kappa_n, kappa_f = kappa_filter_step_function(dt)(s["kappa"], kappa_c)  # (36)-(37)
    fe = FrontEnd(c, x, V_c, gamma_c, kappa_c, s, {"ref": ca.vertcat(zV_n, zg_n), "kappa": kappa_n},
                  V_r, V_r_dot, gamma_r, gamma_r_dot, kappa_f)
    return fe, layout


def actuate(fe: FrontEnd, beta_c_raw, delta_M_c, settings: ControllerSettings, params: VehicleParams,
            aero: AeroCoefficients) -> dict:
    """Throttle clipping and the allocation (34)-(35) or QP: the commands the plant receives.

    Returns a dict with ``beta_c``, ``delta_e``, ``phi``, the closed form's unclipped values, the
    saturation flags, the allocator's model of q_bar, T and of the moment it delivers
    (``allocated``, N m), the previous deflections ``prev`` and the allocator's next state ``nxt``.
    """
    V, h = fe.x[0], fe.x[1]
    beta_c = ca.fmin(ca.fmax(beta_c_raw, params.throttle_min), params.throttle_max)
    qbar = dynamic_pressure(V, h, params)
    T = thrust(qbar, beta_c, params, aero)
    delta_M = params.pitch_inertia * delta_M_c  # (34)
    de, phi, de_raw, sphi_raw, sat_e, sat_n = closed_form_allocation_function(params)(delta_M, fe.kappa_f, qbar, T)  # (35)
    nxt = {}
    if settings.allocator == "qp":
        prev = fe.parts["alloc_prev"]
        de, phi, _, sat_e, sat_n = exact_allocation_function(params, settings.qp)(
            delta_M, fe.kappa_f, qbar, T, prev[0], prev[1], settings.dt)
        nxt["alloc_prev"] = ca.vertcat(de, phi)
    else:
        prev = ca.vertcat(de, phi)  # the closed form keeps no rate state: log the command itself
    allocated = delivered_moment(qbar, T, de, phi, params)  # the allocator's model of eq. (2)
    return dict(beta_c=beta_c, delta_e=de, phi=phi, de_raw=de_raw, sphi_raw=sphi_raw,
                sat_throttle=ca.if_else(beta_c != beta_c_raw, 1.0, 0.0), sat_e=sat_e, sat_n=sat_n, qbar=qbar,
                thrust=T, allocated=allocated, prev=prev, nxt=nxt)


def assemble(fe: FrontEnd, layout: "Layout", nxt: dict, act: dict, beta_c_raw, theta_c, delta_M_c, estimates: list,
             name: str) -> ca.Function:
    """The step Function with the common signature ``(c, x, V_c, gamma_c, kappa_c) -> (c_next, u, aux)``."""
    aux = ca.vertcat(fe.V_r, fe.V_r_dot, fe.gamma_r, fe.gamma_r_dot, theta_c, delta_M_c, fe.kappa_f, beta_c_raw,
                     act["de_raw"], act["sphi_raw"], act["sat_throttle"], act["sat_e"], act["sat_n"], *estimates,
                     act["qbar"], act["thrust"], act["allocated"], act["prev"][0], act["prev"][1])
    return ca.Function(name, [fe.c, fe.x, fe.V_c, fe.gamma_c, fe.kappa_c],
                       [layout.join({**fe.nxt, **act["nxt"], **nxt}),
                        ca.vertcat(act["beta_c"], act["delta_e"], act["phi"]), aux],
                       ["c", "x", "V_c", "gamma_c", "kappa_c"], ["c_next", "u", "aux"])


def adapt_and_assemble(fe: FrontEnd, layout: "Layout", loops: dict, act: dict, beta_c_raw, theta_c, delta_M_c,
                       r_gamma, settings: ControllerSettings, params: VehicleParams, name: str,
                       velocity_input=None, flight_path_input=None) -> tuple:
    """The three L1 loops' adaptation steps and the step Function; ``(step, flat layout)``.

    Shared by the paper's controller and ``l1-scheduled``, which differ only in the flight-path
    reference ``r_gamma`` (``gamma_r``, or with the feedforward), in the loops' commands and in the
    velocity loop's input: ``velocity_input`` maps a throttle to the loop's own units (None: the loop
    commands beta itself, the paper's); ``flight_path_input`` likewise maps theta_c for the flight-path
    loop's laws and predictor (None: theta_c itself).  ``flat`` holds the controller's slices plus every loop's own as
    ``"pitch.omega"`` etc.
    """
    s, x = fe.parts, fe.x
    V, alpha, gamma, q = x[0], x[2], x[3], x[4]
    v_ref = 0.0 if settings.velocity_reference == "error" else fe.V_r  # eq. (32), see docs/FIDELITY.md
    applied = settings.adaptation_input == "applied"
    nxt = {}
    beta_in = act["beta_c"] if applied else beta_c_raw
    nxt["velocity"], _ = loops["velocity"].step(s["velocity"], V - fe.V_r, v_ref,
                                                beta_in if velocity_input is None else velocity_input(beta_in))
    nxt["flight_path"], _ = loops["flight_path"].step(s["flight_path"], gamma, r_gamma,
                                                      theta_c if flight_path_input is None else flight_path_input(theta_c))
    nxt["pitch"], _ = loops["pitch"].step(s["pitch"], ca.vertcat(alpha + gamma, q), theta_c,
                                          act["allocated"] / params.pitch_inertia if applied else delta_M_c)
    estimates = []
    for loop in ("pitch", "flight_path", "velocity"):
        sl = loops[loop].layout
        estimates += [nxt[loop][sl[k]] for k in ("omega", "chi", "sigma")]
    step = assemble(fe, layout, nxt, act, beta_c_raw, theta_c, delta_M_c, estimates, name)
    flat = dict(layout.slices)
    for loop, ls in loops.items():
        base = layout.slices[loop].start
        for k, sl in ls.layout.items():
            flat[f"{loop}.{k}"] = slice(base + sl.start, base + sl.stop)
    return step, flat


def memoized_controller(kind: str, inputs: tuple, build) -> Controller:
    """``build()``, or the controller an earlier process built from the same ``inputs`` and code.

    The graphs are the same either way (:mod:`hsv_casadi.core.build_memo`); a warm ``hsv simulate``
    then skips the 25-45 ms of building them.

    Parameters
    ----------
    kind : str
        Which builder (``"l1"``, ``"baseline"``...).
    inputs : tuple
        Everything ``build`` reads: frozen dataclasses of floats (:func:`~hsv_casadi.core.build_memo.exact_text`;
        an input without an exact text is built, not memoized).
    build : callable() -> Controller
    """
    parts = tuple(exact_text(v, BUILD_ROOTS) for v in inputs)
    if None in parts:
        return build()
    return memoized_build(f"controller-{kind}", parts, BUILD_ROOTS, build)


@lru_cache(maxsize=16)
def _build_controller(settings: ControllerSettings, params: VehicleParams, aero: AeroCoefficients) -> Controller:
    return memoized_controller("l1", (settings, params, aero), lambda: _construct_controller(settings, params, aero))


def _construct_controller(settings: ControllerSettings, params: VehicleParams, aero: AeroCoefficients) -> Controller:
    dt = settings.dt
    loops = {lp.name: loop_step(lp, dt, settings.norm) for lp in (settings.velocity, settings.flight_path, settings.pitch)}
    fe, layout = front_end(dt, [(name, ls.step.size1_in(0)) for name, ls in loops.items()], settings.allocator)
    s = fe.parts
    beta_c_raw = loops["velocity"].command(s["velocity"])
    theta_c = loops["flight_path"].command(s["flight_path"])
    delta_M_c = loops["pitch"].command(s["pitch"])
    act = actuate(fe, beta_c_raw, delta_M_c, settings, params, aero)
    step, flat = adapt_and_assemble(fe, layout, loops, act, beta_c_raw, theta_c, delta_M_c, fe.gamma_r, settings,
                                    params, "l1_controller_step")
    ctrl = Controller(settings, params, aero, step, flat, loops)
    object.__setattr__(ctrl, "init", _l1_init_function(ctrl))
    return ctrl


def init_function(ctrl: Controller) -> ca.Function:
    """The controller's ``init`` Function (``(x0, u0, kappa0, V0, gamma0) -> c0``).

    Parameters
    ----------
    ctrl : Controller
        From :func:`build_controller` or :func:`hsv_casadi.control.baseline.build_baseline`.
    """
    return ctrl.init


def _l1_init_function(ctrl: Controller) -> ca.Function:
    """``(x0[7], u0[3], kappa0, V0, gamma0) -> c0``: the L1 controller state at rest on a trim, as a CasADi Function.

    Symbolic so that it exports to C with the step (``hsv_controller_init`` takes any trim).
    Predictors start on the measurement (eqs. (14), (23), (30)); omega_hat at each loop's nominal
    input sensitivity over b: (dV_dot/dbeta)/b_V, (dgamma_dot/dalpha)/b_gamma (eq. (21) puts lift in
    sigma_gamma; starting omega_hat at the real sensitivity keeps C(s) at its design bandwidth) and
    1 for the pitch loop (Delta M' = Delta M_c, F_M = 1); chi_hat = 0; sigma_hat so that
    A_m x + b eta_hat = 0; D(s) states so that the first commands reproduce u0.  See docs/FIDELITY.md.
    """
    S, P, A = ctrl.settings, ctrl.params, ctrl.aero
    x0, u0 = ca.SX.sym("x0", 7), ca.SX.sym("u0", 3)
    kappa0, V0, gamma0 = ca.SX.sym("kappa0"), ca.SX.sym("V0"), ca.SX.sym("gamma0")
    V, h, alpha, gamma, q = x0[0], x0[1], x0[2], x0[3], x0[4]
    beta_c, delta_e, phi = u0[0], u0[1], u0[2]
    theta = alpha + gamma
    # The trim moment as the allocation's own model computes it (eq. (2) with nominal c_e, T(beta_c)).
    qbar = dynamic_pressure(V, h, P)
    delta_M = delivered_moment(qbar, thrust(qbar, beta_c, P, A), delta_e, phi, P)
    model = vehicle_model(P, A)  # the nominal vehicle: every multiplier 1
    J = ca.jacobian(model.dynamics(x0, u0, ca.DM.ones(model.n_parameters)), x0)
    parts = {"ref": ca.vertcat(V0, V0, 0, gamma0, gamma0, 0), "kappa": ca.vertcat(kappa0, kappa0, 0)}
    loops = {"velocity": (S.velocity, V - V0, beta_c, J[0, 5] / S.velocity.b[0]),
             "flight_path": (S.flight_path, gamma, theta, J[3, 2] / S.flight_path.b[0]),
             "pitch": (S.pitch, ca.vertcat(theta, q), delta_M / P.pitch_inertia, 1.0)}
    for name, (loop, xm, u_trim, omega) in loops.items():
        Am, b, _ = loop.matrices()
        eta = -ca.mtimes(ca.DM(Am[-1:, :]), xm) / b[-1, 0]  # predictor at rest: A_m x + b eta = 0
        A_D, _, C_D = ctrl.loops[name].D_realization
        v = _integrator_direction(A_D)
        z = ca.DM(v) * (u_trim / float(-loop.feedback_gain * (C_D @ v).item()))  # D(s) at rest with output u_trim
        ls = ctrl.loops[name].layout
        vals = {"x_hat": xm, "omega": omega, "chi": 0.0, "sigma": eta - omega * u_trim, "z": z,
                "norm": ca.mmax(ca.fabs(xm))}
        parts[name] = ca.vertcat(*[vals[k] for k in ls])
    parts["alloc_prev"] = u0[1:3]
    c0 = ca.vertcat(*[parts[k] for k in ctrl.layout if "." not in k])
    return ca.Function("l1_controller_init", [x0, u0, kappa0, V0, gamma0], [c0],
                       ["x0", "u0", "kappa0", "V0", "gamma0"], ["c0"])


def _integrator_direction(A: np.ndarray) -> np.ndarray:
    """Unit null vector of A (the rest direction of a realization with an integrator)."""
    _, sv, vt = np.linalg.svd(A)
    if sv[-1] > 1e-9 * max(1.0, sv[0]):
        raise ValueError("D(s) has no integrator: no rest state with nonzero output")
    return vt[-1]
