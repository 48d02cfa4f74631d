"""The controller registry: one entry per controller ``--controller`` can select, defined once.

An entry names its builder and its ``hsv l1-check`` check as ``"module:attribute"`` text, resolved
only when a run, an export or a check uses it, so listing the choices (the CLI's ``choices`` and
help) imports no controller.  Everything that asks "which controllers are there, does this one
export, which check is its own" reads this registry: the option validators
(:data:`hsv_casadi.core.options.CONTROLLERS`), ``sims.scenarios.controller_for``, ``export-c``,
``export-fmu`` and ``l1-check``.

A builder is called as ``build(settings, params, aero, point=..., kind_settings=...)`` and returns a
:class:`hsv_casadi.control.controller.Controller` (``point`` is the run's initial trim; an entry with
``needs_trim=False`` also builds with ``point=None``, which is what lets it export as a standalone
library).  A check is called as ``check(**grid) -> dict`` and returns a summary with ``passed``
(bool) and ``lines`` (the text report); see :mod:`hsv_casadi.control.l1_check`.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Callable, Optional

from .errors import InputRangeError
from .validation import nearest_name


@dataclass(frozen=True)
class ControllerEntry:
    """One selectable controller.

    Attributes
    ----------
    name : str
        The ``--controller`` value, e.g. ``"l1"``.
    builder : str
        ``"module:function"`` of the builder (module docstring for its signature).
    description : str
        One line for help texts and run banners.
    needs_trim : bool
        The builder needs the run's trim (a design at one operating point, like the baseline); such a
        controller does not export as a standalone library.
    check : str, optional
        ``"module:function"`` of the check ``hsv l1-check`` runs for this controller; None: it has none
        (``l1-check`` then refuses it, exit 2, and never runs another controller's check).
    settings : str, optional
        ``"module:Class"`` of the controller's own settings (a frozen dataclass; ``[controller.kind_settings]``
        of a study file), None if it has none beyond :class:`~hsv_casadi.control.controller.ControllerSettings`.
    label : str, optional
        How the FMU descriptions name it (default: the name).
    """

    name: str
    builder: str
    description: str
    needs_trim: bool = False
    check: Optional[str] = None
    settings: Optional[str] = None
    label: Optional[str] = None

    @property
    def exports(self) -> bool:
        """Whether ``export-c`` can write it as a standalone library (it builds without a trim)."""
        return not self.needs_trim

    def build_function(self) -> Callable:
        return resolve(self.builder)

    def check_function(self) -> Optional[Callable]:
        return None if self.check is None else resolve(self.check)

    def settings_class(self) -> Optional[type]:
        return None if self.settings is None else resolve(self.settings)


_CONTROLLERS: dict[str, ControllerEntry] = {}


def register_controller(entry: ControllerEntry) -> ControllerEntry:
    """Add ``entry`` (a name already registered raises :class:`ValueError`); return it."""
    if entry.name in _CONTROLLERS:
        raise ValueError(f"controller {entry.name!r} is registered already")
    for ref in (entry.builder, entry.check, entry.settings):
        if ref is not None and ref.count(":") != 1:
            raise ValueError(f"controller {entry.name!r}: {ref!r} is not 'module:attribute'")
    _CONTROLLERS[entry.name] = entry
    return entry


def unregister_controller(name: str) -> None:
    """Remove a registered controller (tests and plug-ins that add one for a while)."""
    _CONTROLLERS.pop(name, None)


def controller_names() -> tuple[str, ...]:
    """Every registered name, in registration order (the first is the default)."""
    return tuple(_CONTROLLERS)


def exportable_controller_names() -> tuple[str, ...]:
    return tuple(n for n, e in _CONTROLLERS.items() if e.exports)


def controller_entry(name: str, parameter: str = "controller") -> ControllerEntry:
    """The entry of ``name``; an unknown name raises :class:`InputRangeError` naming the nearest one."""
    entry = _CONTROLLERS.get(name)
    if entry is None:
        raise InputRangeError(unknown_name_message(parameter, name, tuple(_CONTROLLERS)))
    return entry


def unknown_name_message(parameter: str, value, valid: tuple) -> str:
    """``"<parameter> 'x' is not valid (did you mean 'y'?); valid: a, b"`` (the hint when one is close)."""
    near = nearest_name(value, valid)
    hint = f" (did you mean {near!r}?)" if near else ""
    return f"{parameter} {value!r} is not valid{hint}; valid: {', '.join(map(str, valid))}"


def resolve(reference: str):
    """The object ``"package.module:attribute"`` names (imported on first use)."""
    module, _, attribute = reference.partition(":")
    return getattr(importlib.import_module(module), attribute)


# The project's controllers.  A new one: its module (a builder with the signature above) and one entry here.
register_controller(ControllerEntry(
    "l1", "hsv_casadi.control.controller:build_for_run", "the paper's three L1 adaptive loops",
    check="hsv_casadi.control.l1_check:pitch_loop_check", label="L1 adaptive"))
register_controller(ControllerEntry(
    "l1-scheduled", "hsv_casadi.control.scheduled:build_for_run",
    "the paper's loops with the flight-path gain scheduled with dynamic pressure and gamma_r_dot feedforward "
    "(beyond the paper, docs/FIDELITY.md)",
    check="hsv_casadi.control.scheduled_check:envelope_check", settings="hsv_casadi.control.scheduled:ScheduleSettings"))
register_controller(ControllerEntry(
    "baseline", "hsv_casadi.control.baseline:build_for_run",
    "fixed-gain PI loops on the trim linearization, no adaptation", needs_trim=True,
    settings="hsv_casadi.control.baseline:BaselineSettings", label="fixed-gain baseline"))
