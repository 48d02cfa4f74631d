"""A toy controller added the way docs/ARCHITECTURE.md says: this module plus one registry entry.

The paper's L1 controller with a pitch adaptation gain of its own (``ToySettings.pitch_gain_factor``),
so that a run with it differs from the paper's and the test can tell which controller flew.
"""
import dataclasses
from dataclasses import dataclass

from hsv_casadi.control.controller import build_controller
from hsv_casadi.core.registry import ControllerEntry


@dataclass(frozen=True)
class ToySettings:
    pitch_gain_factor: float = 0.5


def build_for_run(settings, params, aero, point=None, kind_settings=None):
    factor = (kind_settings or ToySettings()).pitch_gain_factor
    pitch = dataclasses.replace(settings.pitch, adaptation_gain=settings.pitch.adaptation_gain * factor)
    return build_controller(dataclasses.replace(settings, pitch=pitch), params, aero)


ENTRY = ControllerEntry("toy", "tests.toy_controller:build_for_run", "a toy: the paper's loops, pitch gain scaled",
                        settings="tests.toy_controller:ToySettings")
