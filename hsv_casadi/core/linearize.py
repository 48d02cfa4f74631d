"""Jacobian linearization and modal analysis of the winged-cone dynamics.

A = df/dx, B = df/du, C = dy/dx, D = dy/du of eqs. (1), (4) at any operating
point, from CasADi's exact (algorithmic) Jacobians.  The outputs y are every signal of
:attr:`~hsv_casadi.core.model.VehicleModel.signals` (:data:`~hsv_casadi.core.model.OUTPUT_NAMES`: the
states, theta, n_z, q_bar and the effector signals, units in ``OUTPUT_UNITS``), so C and D carry
the exact Jacobians of each output formula of the model itself.  Eigenvalues are labelled
by participation factors: a pole whose participation is mostly in (alpha, q)
is ``short_period``, mostly in (beta, beta_dot) ``engine``, and otherwise it is
one of the three slow trajectory poles (V, h, gamma).  Of those, an
oscillatory pair is the ``phugoid`` and the remaining real pole the ``height``
mode (the usual naming for hypersonic longitudinal dynamics, where density
varies with altitude).  If all three slow poles are real, the one with the
largest altitude participation is the height mode.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Optional, Sequence

import casadi as ca
import numpy as np

from .errors import HsvError, InputRangeError
from .model import (INPUT_NAMES, INPUT_UNITS, NU, NX, OUTPUT_NAMES, OUTPUT_UNITS, STATE_NAMES, STATE_UNITS,
                    VehicleModel, vehicle_model)
from .output_folder import make_folder, new_file
from .registry import unknown_name_message
from .validation import check_finite_array

#: State groups used to name the modes ("slow" is split into phugoid and height).
MODE_STATES: dict[str, tuple[str, ...]] = {
    "short_period": ("alpha", "q"),
    "slow": ("V", "h", "gamma"),
    "engine": ("beta", "beta_dot"),
}
MODE_NAMES = ("short_period", "phugoid", "height", "engine")


@dataclass(frozen=True)
class Mode:
    """One eigenvalue (or complex pair) and its interpretation.

    Attributes
    ----------
    name : str
        ``short_period``, ``phugoid``, ``height`` or ``engine``.
    eigenvalue : complex
        1/s; for a complex pair, the member with positive imaginary part.
    natural_frequency : float
        |lambda|, rad/s.
    damping : float
        -Re(lambda)/|lambda| (1 or -1 for a real pole).
    time_to_double : float or None
        ln 2 / Re(lambda), s, for an unstable mode; None otherwise.
    time_constant : float or None
        -1 / Re(lambda), s, for a stable real mode; None otherwise.
    neutral : bool
        |lambda| is at round-off level (1e-12 of the largest row sum of A): a
        pure integrator.  Level trims form a family in (V, h), so the height
        mode is neutral at gamma = 0.
    participation : dict
        Share of the eigenvalue's participation carried by each state.
    """

    name: str
    eigenvalue: complex
    natural_frequency: float
    damping: float
    time_to_double: Optional[float]
    time_constant: Optional[float]
    neutral: bool = False
    participation: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"name": self.name, "eigenvalue": [self.eigenvalue.real, self.eigenvalue.imag],
                "natural_frequency": self.natural_frequency, "damping": self.damping,
                "time_to_double": self.time_to_double, "time_constant": self.time_constant,
                "neutral": self.neutral, "participation": self.participation}


@dataclass(frozen=True)
class LinearModel:
    """x_dot = A dx + B du, dy = C dx + D du about the operating point (x0, u0, p0)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    x0: np.ndarray
    u0: np.ndarray
    p0: np.ndarray
    eigenvalues: np.ndarray
    modes: tuple
    state_names: tuple = STATE_NAMES
    input_names: tuple = INPUT_NAMES
    output_names: tuple = OUTPUT_NAMES
    state_units: tuple = STATE_UNITS
    input_units: tuple = INPUT_UNITS
    output_units: tuple = OUTPUT_UNITS

    def mode(self, name: str) -> list[Mode]:
        """The modes with this name (a real pair gives two entries, a mode the model lacks none); a name
        outside :data:`MODE_NAMES` raises one line listing them."""
        if name not in MODE_NAMES:
            raise InputRangeError(unknown_name_message("mode", name, MODE_NAMES))
        return [m for m in self.modes if m.name == name]

    def to_dict(self) -> dict:
        """JSON-ready dictionary; eigenvalues as [re, im] pairs."""
        return {
            "A": self.A.tolist(), "B": self.B.tolist(), "C": self.C.tolist(), "D": self.D.tolist(),
            "x0": self.x0.tolist(), "u0": self.u0.tolist(), "p0": self.p0.tolist(),
            "state_names": list(self.state_names), "input_names": list(self.input_names),
            "output_names": list(self.output_names), "state_units": list(self.state_units),
            "input_units": list(self.input_units), "output_units": list(self.output_units),
            "eigenvalues": [[float(e.real), float(e.imag)] for e in self.eigenvalues],
            "modes": [m.to_dict() for m in self.modes],
        }

    def unit(self, signal: str) -> str:
        """The unit of a state, input or output by name (an output's first: ``unit("n_z") == "g"``)."""
        for names, units in ((self.output_names, self.output_units), (self.state_names, self.state_units),
                             (self.input_names, self.input_units)):
            if signal in names:
                return units[names.index(signal)]
        raise InputRangeError(unknown_name_message("signal", signal, self.output_names + self.input_names))

    def output_rows(self, outputs: Sequence[str]) -> list[int]:
        """Row indices of the named outputs in C and D; an unknown name raises one line listing the valid ones."""
        rows = []
        for n in outputs:
            if n not in self.output_names:
                raise InputRangeError(unknown_name_message("signal", n, self.output_names))
            rows.append(self.output_names.index(n))
        return rows

    def to_statespace(self, name: Optional[str] = None, outputs: Optional[Sequence[str]] = None):
        """The model as a python-control ``StateSpace`` with named states, inputs and outputs.

        Signal names are the plain model names (``V``, ``h``, ``alpha``, ..., ``theta``, ``n_z``,
        ``q_bar``, ``delta_e``), so ``sys["q", "delta_e"]`` and :func:`control.interconnect` work by
        name; python-control has no unit field, so the units are those of :meth:`unit`
        (:data:`hsv_casadi.core.model.STATE_UNITS`, ``INPUT_UNITS`` and ``OUTPUT_UNITS``: SI, rad,
        n_z in g).  Deviation variables about (x0, u0).

        Parameters
        ----------
        name : str, optional
            System name; by default ``hsv_V<V>_h<h>`` (m/s, m, rounded) from the operating point.
        outputs : sequence of str, optional
            The outputs to keep, by name and in this order (default: every one of ``output_names``).
        """
        control = python_control()
        if name is None:
            name = f"hsv_V{self.x0[0]:.0f}_h{self.x0[1]:.0f}"  # python-control forbids "." in names
        rows = self.output_rows(self.output_names if outputs is None else tuple(outputs))
        return control.ss(self.A, self.B, self.C[rows], self.D[rows], states=list(self.state_names),
                          inputs=list(self.input_names), outputs=[self.output_names[i] for i in rows], name=name)

    def save(self, path) -> Path:
        """Save by extension: ``.npz``, ``.mat`` or ``.json`` (replaced atomically; a link at ``path`` is refused)."""
        path = Path(path)
        make_folder(path.parent)
        arrays = {"A": self.A, "B": self.B, "C": self.C, "D": self.D, "x0": self.x0, "u0": self.u0,
                  "p0": self.p0, "eigenvalues": self.eigenvalues,
                  "state_names": np.array(self.state_names), "input_names": np.array(self.input_names),
                  "output_names": np.array(self.output_names), "state_units": np.array(self.state_units),
                  "input_units": np.array(self.input_units), "output_units": np.array(self.output_units),
                  "mode_names": np.array([m.name for m in self.modes])}
        if path.suffix not in (".npz", ".mat", ".json"):
            raise InputRangeError(f"unknown file type {path.suffix!r} for {path}; use .npz, .mat or .json")
        with new_file(path) as f:  # atomic, never through a link
            if path.suffix == ".npz":
                np.savez(f, **arrays)
            elif path.suffix == ".mat":
                import scipy.io  # noqa: PLC0415 - .mat export only; scipy.io pulls in scipy.sparse (start-up time)

                scipy.io.savemat(f, arrays)
            else:
                f.write(json.dumps(self.to_dict(), indent=2).encode())
        return path


def python_control():
    """The ``control`` module (python-control, an optional extra), or a one-line HsvError if missing."""
    try:
        import control  # optional dependency: imported only by the functions that need it
    except ImportError:
        raise HsvError("python-control is not installed: pip install -e '.[control]'") from None
    return control


@lru_cache(maxsize=32)
def jacobian_function(model: VehicleModel) -> ca.Function:
    """``(x, u, p) -> (A, B, C, D)`` for one vehicle, built once; y is every signal of ``model.signals``."""
    x, u, p = ca.SX.sym("x", NX), ca.SX.sym("u", NU), ca.SX.sym("p", model.n_parameters)
    f = model.dynamics(x, u, p)
    y = model.signals(x, u, p)
    return ca.Function("hsv_jacobians", [x, u, p],
                       [ca.jacobian(f, x), ca.jacobian(f, u), ca.jacobian(y, x), ca.jacobian(y, u)],
                       ["x", "u", "p"], ["A", "B", "C", "D"])


def linearize(x0: Sequence[float], u0: Sequence[float], p0: Optional[Sequence[float]] = None,
              model: Optional[VehicleModel] = None) -> LinearModel:
    """Linearize about (x0, u0, p0) and label the modes.

    Parameters
    ----------
    x0 : sequence of 7 floats
        State [V, h, alpha, gamma, q, beta, beta_dot] (SI, rad).
    u0 : sequence of 3 floats
        Input [beta_c, delta_e, phi] (-, rad, rad).
    p0 : sequence of floats, optional
        The multipliers of the model's parameter set (Table 1's five by default); nominal by default.
    model : VehicleModel, optional
        Defaults to the nominal vehicle.
    """
    model = model or vehicle_model()
    x0 = check_finite_array("x0", x0, (NX,))
    u0 = check_finite_array("u0", u0, (NU,))
    p0 = check_finite_array("p0", (1.0,) * model.n_parameters if p0 is None else p0, (model.n_parameters,))
    A, B, C, D = (np.array(M, dtype=float) for M in jacobian_function(model)(x0, u0, p0))
    eigenvalues, modes = modal_analysis(A)
    return LinearModel(A, B, C, D, x0, u0, p0, eigenvalues, modes)


def linearize_trim(point, model: Optional[VehicleModel] = None) -> LinearModel:
    """Linearize about a trim point.

    Parameters
    ----------
    point : trim.TrimPoint
        The operating point (its ``x``, ``u`` and ``p``).
    model : VehicleModel, optional
        The vehicle the point was trimmed for; the nominal vehicle by default.
    """
    return linearize(point.x, point.u, point.p, model)


def modal_analysis(A: np.ndarray) -> tuple[np.ndarray, tuple]:
    """Eigenvalues and named modes of a 7-state system matrix.

    Parameters
    ----------
    A : ndarray, shape (7, 7)
        State matrix in the state order of :data:`hsv_casadi.core.model.STATE_NAMES`.

    Returns
    -------
    eigenvalues : ndarray
        Sorted by real part, descending (1/s).
    modes : tuple of Mode
        One per real pole or complex pair.
    """
    import scipy.linalg  # noqa: PLC0415 - modal analysis only; the closed loop's Jacobians need no SciPy (start-up time)

    eigenvalues, left, right = scipy.linalg.eig(A, left=True, right=True)
    # Participation factor p_ki = |w_ki v_ki| / sum_k |w_ki v_ki| (scale invariant).
    part = np.abs(np.conj(left) * right)
    part /= part.sum(axis=0, keepdims=True)
    order = np.argsort(-eigenvalues.real, kind="stable")
    tol = lambda lam: 1e-9 * max(1.0, abs(lam))  # noqa: E731  (imaginary part treated as zero)
    entries = []
    for i in order:
        lam = complex(eigenvalues[i])
        if lam.imag < -tol(lam):
            continue  # the positive-imaginary member of the pair stands for both
        share = {name: float(part[k, i]) for k, name in enumerate(STATE_NAMES)}
        group = max(MODE_STATES, key=lambda g: sum(share[s] for s in MODE_STATES[g]))
        entries.append([group, lam, share])
    slow = [e for e in entries if e[0] == "slow"]
    if any(abs(e[1].imag) > tol(e[1]) for e in slow):
        for e in slow:
            e[0] = "phugoid" if abs(e[1].imag) > tol(e[1]) else "height"
    elif slow:
        height = max(slow, key=lambda e: e[2]["h"])
        for e in slow:
            e[0] = "height" if e is height else "phugoid"
    round_off = 1e-12 * max(np.linalg.norm(A, np.inf), 1.0)
    modes = []
    for name, lam, share in entries:
        wn = abs(lam)
        is_real = abs(lam.imag) <= tol(lam)
        neutral = bool(wn <= round_off)
        modes.append(Mode(
            name=name, eigenvalue=lam, natural_frequency=wn, damping=-lam.real / wn if wn > 0 else 1.0,
            time_to_double=math.log(2) / lam.real if (lam.real > 0 and not neutral) else None,
            time_constant=-1.0 / lam.real if (lam.real < 0 and is_real and not neutral) else None,
            neutral=neutral, participation=share))
    return eigenvalues[order], tuple(modes)
