"""Every choice-valued option, defined once.  The CLI's ``choices`` and every validator derive from here.

Each kind is a ``Literal`` type (for annotations) and the tuple of its values (for checks and
argparse), the first value being the default.
"""
from __future__ import annotations

from typing import Literal, get_args

from .errors import InputRangeError
from .registry import _CONTROLLERS, controller_names

AllocatorKind = Literal["closed-form", "qp"]
BackendKind = Literal["compiled", "vm"]
ControllerKind = str  # a name in the controller registry (core/registry.py)
StartKind = Literal["nominal-trim", "uncertain-trim"]
NormKind = Literal["truncated", "instantaneous"]
VelocityReferenceKind = Literal["error", "literal"]
AdaptationInputKind = Literal["applied", "commanded"]
ExecutorKind = Literal["local", "dask"]

ALLOCATORS: tuple[str, ...] = get_args(AllocatorKind)
BACKENDS: tuple[str, ...] = get_args(BackendKind)
STARTS: tuple[str, ...] = get_args(StartKind)
NORMS: tuple[str, ...] = get_args(NormKind)
VELOCITY_REFERENCES: tuple[str, ...] = get_args(VelocityReferenceKind)
ADAPTATION_INPUTS: tuple[str, ...] = get_args(AdaptationInputKind)
EXECUTORS: tuple[str, ...] = get_args(ExecutorKind)

#: One-line description of each value, for help texts and run banners.
DESCRIPTIONS: dict[str, str] = {
    "closed-form": "eq. (35), each effector clipped on its own",
    "qp": "position- and rate-limited QP (allocation/qp.py), solved exactly in the step",
    "compiled": "CasADi-generated C compiled with -O3, rolled by a C driver",
    "vm": "CasADi SX virtual machine, mapaccum chunks",
    "nominal-trim": "start the uncertain plant from the nominal trim (the paper's initial condition)",
    "uncertain-trim": "start the uncertain plant from its own trim at the initial multipliers",
    "truncated": "||x_t|| = sup over [0, t] (the book's definition)",
    "instantaneous": "||x_t|| = |x(t)|",
    "error": "eq. (32) with r = 0 for the error state V_e",
    "literal": "eq. (32) with k_g V_r as printed",
    "applied": "laws and predictors see the clipped throttle and the delivered moment",
    "commanded": "laws and predictors see the loops' own outputs",
    "local": "a process pool on this machine",
    "dask": "a Dask cluster (a local one unless --scheduler is given)",
}


def describe_choice(value: str) -> str:
    """The one-line description of an option value (a controller's from its registry entry)."""
    entry = _CONTROLLERS.get(value)
    return entry.description if entry is not None and value not in DESCRIPTIONS else DESCRIPTIONS[value]


def check_controller(name: str, value) -> str:
    """``value`` if it names a registered controller, else :class:`InputRangeError` listing them."""
    return check_choice(name, value, controller_names())


def check_choice(name: str, value, choices: tuple[str, ...]) -> str:
    """Return ``value`` if it is one of ``choices``, else raise :class:`InputRangeError` listing them."""
    if value not in choices:
        raise InputRangeError(f"{name} must be one of {', '.join(repr(c) for c in choices)}; got {value!r}")
    return value
