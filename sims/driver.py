"""The compiled flight: the CasADi-generated closed-loop steps rolled by a small C driver.

The logged and the lean step of :mod:`sims.bookkeeping` are generated as C by CasADi, and
``sims/templates/flight_driver.c`` is appended: a loop over log intervals that calls them with two
state buffers in turn (no per-step copies), evaluates the exogenous inputs of each step from the
run's tables (:mod:`sims.exogenous`) or reads them from a given array, and stops after the
interval in which the run died.  The library is loaded with :mod:`ctypes` and cached like every
generated library (:func:`hsv_casadi.core.codegen.library_by_key`): a warm run neither builds the
graphs nor generates C.  Its code does not depend on the chunk length or the log interval, so one
library serves every run of a controller.
"""
from __future__ import annotations

import ctypes
import hashlib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Optional

import numpy as np

import allocation
import hsv_casadi
from hsv_casadi.control.controller import Controller
from hsv_casadi.core.codegen import generate_c, library_by_key, package_fingerprint
from hsv_casadi.control.closed_loop_function import exogenous_names
from hsv_casadi.core.model import NX
from hsv_casadi.core.uncertain import PAPER_PARAMETERS, check_parameter_set

from .bookkeeping import OUTPUT_NAMES, STAT_NAMES, bookkeeping_step

#: Library and C-file name (also what ``hsv: compiling ...`` names).
LIBRARY_NAME = "hsv_closed_loop_chunk"
TEMPLATE = Path(__file__).with_name("templates") / "flight_driver.c"
PRELUDE = TEMPLATE.with_name("flight_prelude.c")
_POINTER = ctypes.c_void_p


class DriverError(RuntimeError):
    """A generated step function reported an error inside the compiled flight (a bug: exit 3, not an input error)."""


@dataclass(frozen=True, eq=False)
class FlightLibrary:
    """The loaded driver of one controller: its layout and the C entry point ``hsv_flight_chunk``."""

    n_Z: int  # [plant state; controller state; STAT_NAMES]
    n_sample: int  # [plant state; OUTPUT_NAMES] of a logged step
    n_w: int  # exogenous inputs per step
    entry: object
    inputs_entry: object
    path: str  # the shared library

    def run(self, Z: np.ndarray, k0: int, n_steps: int, log_every: int, W: Optional[np.ndarray],
            tables: Optional[np.ndarray], Z_hist: np.ndarray, samples: np.ndarray) -> int:
        """Fly ``n_steps`` steps from step ``k0``, updating ``Z`` in place; the number of log intervals run.

        ``W`` (steps x n_w, C order) gives the exogenous inputs, or, if None, ``tables``
        (:meth:`sims.exogenous.RunInputs.tables`) define them.  ``Z_hist`` and ``samples`` receive
        one row per interval (Z after it; the logged sample followed by its w).
        """
        intervals = ctypes.c_longlong(0)
        rows = -(-n_steps // log_every)  # intervals this call runs at most
        checks = [(Z, self.n_Z), (Z_hist, rows * self.n_Z), (samples, rows * (self.n_sample + self.n_w))]
        if W is not None:
            checks.append((W, n_steps * self.n_w))
        for a, size in checks:  # the C side reads and writes raw rows: never hand it a short or strided buffer
            if not (a.dtype == np.float64 and a.flags.c_contiguous and a.size >= size):
                raise ValueError(f"driver buffer of shape {a.shape} ({a.dtype}) is not a C-contiguous float64 "
                                 f"array of at least {size} values")
        if W is None and tables is None:
            raise ValueError("the driver needs the exogenous inputs W or their tables")
        if log_every < 1 or n_steps < 0:
            raise ValueError(f"log_every = {log_every} must be >= 1 and n_steps = {n_steps} >= 0")
        status = self.entry(Z.ctypes.data, k0, n_steps, log_every, None if W is None else W.ctypes.data,
                            None if tables is None else tables.ctypes.data, Z_hist.ctypes.data, samples.ctypes.data,
                            ctypes.byref(intervals))
        if status:
            raise DriverError(f"a generated closed-loop step failed between steps {k0} and {k0 + n_steps}")
        return intervals.value

    def inputs(self, tables: np.ndarray, start: int, stop: int) -> np.ndarray:
        """w of steps ``start .. stop - 1`` as the driver evaluates them from ``tables``, shape (n_w, stop - start)."""
        tables = np.ascontiguousarray(tables, dtype=float)
        out = np.empty((stop - start, self.n_w))
        self.inputs_entry(tables.ctypes.data, start, stop - start, out.ctypes.data)
        return out.T


def flight_library(controller: Controller, substeps: int = 1, parameters: tuple = PAPER_PARAMETERS) -> FlightLibrary:
    """The compiled flight of ``controller`` with ``substeps`` RK4 steps per period (built once, cached on disk).

    The plant holds the multipliers of the parameter set ``parameters`` (default: the paper's five).
    """
    return _flight_library(controller, substeps, check_parameter_set(parameters))


@lru_cache(maxsize=32)
def _flight_library(controller: Controller, substeps: int, parameters: tuple) -> FlightLibrary:
    n_w = len(exogenous_names(parameters))
    n_Z = NX + controller.n_state + len(STAT_NAMES)
    n_sample = NX + len(OUTPUT_NAMES)

    lib = library_by_key(LIBRARY_NAME, flight_key(controller, substeps, parameters),
                         lambda: flight_source(controller, substeps, parameters), lambda path: ctypes.CDLL(str(path)))
    sizes = (ctypes.c_longlong * 3)()
    lib.hsv_flight_sizes(sizes)
    if tuple(sizes) != (n_Z, n_sample, n_w):  # a library of another layout under this key: never run it
        raise DriverError(f"compiled flight layout {tuple(sizes)} != expected {(n_Z, n_sample, n_w)}")
    entry = lib.hsv_flight_chunk
    entry.restype = ctypes.c_int
    entry.argtypes = [_POINTER, ctypes.c_longlong, ctypes.c_longlong, ctypes.c_longlong, _POINTER, _POINTER,
                      _POINTER, _POINTER, ctypes.POINTER(ctypes.c_longlong)]
    inputs_entry = lib.hsv_flight_inputs
    inputs_entry.restype = None
    inputs_entry.argtypes = [_POINTER, ctypes.c_longlong, ctypes.c_longlong, _POINTER]
    return FlightLibrary(n_Z, n_sample, n_w, entry, inputs_entry, lib._name)


def flight_source(controller: Controller, substeps: int = 1, parameters: tuple = PAPER_PARAMETERS) -> str:
    """The C of the compiled flight: prelude, the CasADi-generated logged and lean steps, the driver."""
    n_w = len(exogenous_names(parameters))
    logged = bookkeeping_step(controller, n_w, substeps, full=True, parameters=parameters)
    lean = bookkeeping_step(controller, n_w, substeps, full=False, parameters=parameters)
    fill = {"LOGGED": logged.name(), "LEAN": lean.name(), "NZ": NX + controller.n_state + len(STAT_NAMES),
            "NSAMPLE": NX + len(OUTPUT_NAMES), "NW": n_w, "NP": n_w - 3, "NP_LAST": n_w - 4,
            "ALIVE": NX + controller.n_state + STAT_NAMES.index("alive"),
            **{f"SZ_{k.upper()}": max(getattr(f, f"sz_{k}")() for f in (logged, lean)) for k in ("arg", "res", "iw", "w")}}
    text = TEMPLATE.read_text()
    for k, v in fill.items():
        text = text.replace(f"@{k}@", str(v))
    return PRELUDE.read_text() + generate_c(LIBRARY_NAME, [logged, lean]).source + text


def flight_key(controller: Controller, substeps: int, parameters: tuple = PAPER_PARAMETERS) -> tuple:
    """What the generated flight depends on: the source of the packages that build it and the driver
    template, the controller step (its serialized graph: settings, gains, allocator), the vehicle, substeps
    and the plant's parameter set (added to the key only when it is not the paper's)."""
    key = (_package_sources(), hashlib.sha256(controller.step.serialize().encode()).hexdigest(),
           repr(controller.params), repr(controller.aero), repr(controller.settings), controller.kind, str(substeps))
    return key if tuple(parameters) == PAPER_PARAMETERS else key + (",".join(parameters),)


@lru_cache(maxsize=1)
def _package_sources() -> str:
    roots = [Path(m.__file__).parent for m in (hsv_casadi, allocation)] + [Path(__file__).parent]
    return package_fingerprint(roots) + "".join(hashlib.sha256(f.read_bytes()).hexdigest() for f in (PRELUDE, TEMPLATE))
