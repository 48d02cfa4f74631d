"""hsv-casadi: the NASA Langley winged-cone hypersonic vehicle as CasADi functions.

Public API (SI units, radians):

* :class:`VehicleParams`, :class:`AeroCoefficients` - constants with their sources;
* :func:`vehicle_model` - cached CasADi Functions of eqs. (1)-(11);
* :func:`linearize`, :func:`linearize_trim` - A, B, C, D and labelled modes.

Trim lives in the sibling package :mod:`trim`.
"""
import os as _os
import sys as _sys

# One BLAS thread unless the user chose otherwise: every matrix here is small (at most tens of rows),
# and OpenBLAS's thread pool makes each small call cost milliseconds on a 2-core machine (a 2x2 scipy
# expm: 5-8 ms pooled, 0.03 ms on one thread; the controller design makes nine), while campaigns run
# their workers as processes already.  Results do not change (histories byte-identical either way).
# OpenBLAS reads the variable once, when NumPy loads it: if NumPy is already imported the setting
# could not take effect, so it is left alone (the variable then says what runs).  Child processes
# inherit it (campaign workers rely on that).
if "numpy" not in _sys.modules:
    for _name in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        _os.environ.setdefault(_name, "1")

from .core.errors import HsvError, InputRangeError, TrimInfeasibleError
from .core.lazy import lazy_exports
from .core.model import INPUT_NAMES, OUTPUT_NAMES, STATE_NAMES, VehicleModel, vehicle_model
from .core.params import UNCERTAINTY_BOUNDS, UNCERTAINTY_NAMES, AeroCoefficients, VehicleParams

# The linearization on first use (PEP 562): a simulation never linearizes.
_LAZY = dict.fromkeys(("LinearModel", "Mode", "linearize", "linearize_trim", "modal_analysis"), "core.linearize")
_lazy, __dir__ = lazy_exports(__name__, _LAZY)


def __getattr__(name: str):
    # __version__ on first use (PEP 562): importlib.metadata costs ~30 ms of every command's start-up.
    if name == "__version__":
        from importlib import metadata  # noqa: PLC0415

        global __version__
        try:  # one source of truth: the version in pyproject.toml, as installed
            __version__ = metadata.version("hsv-casadi")
        except metadata.PackageNotFoundError:  # a source tree that was never pip-installed
            __version__ = "0+unknown"
        return __version__
    return _lazy(name)


__all__ = ["AeroCoefficients", "HsvError", "INPUT_NAMES", "InputRangeError", "LinearModel", "Mode", "OUTPUT_NAMES",
           "STATE_NAMES", "TrimInfeasibleError", "UNCERTAINTY_BOUNDS", "UNCERTAINTY_NAMES", "VehicleModel",
           "VehicleParams", "linearize", "linearize_trim", "modal_analysis", "vehicle_model"]
