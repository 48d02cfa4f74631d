"""Exception types.  Every message names the offending quantity and its valid range."""
from __future__ import annotations


class HsvError(Exception):
    """Base class of the errors this package raises on purpose."""


class UsageError(HsvError):
    """A command-line usage error, reported as one line with exit code 2.

    Defined here, not in the CLI module, so that ``python -m hsv_casadi.cli`` (where that module
    is ``__main__``) and modules importing the CLI's helpers raise and catch one class.
    """


class InputRangeError(HsvError, ValueError):
    """An input is NaN, infinite or outside its documented range."""


class TrimInfeasibleError(HsvError, RuntimeError):
    """No trim exists for the request, or the solver did not find one.

    Attributes
    ----------
    reason : str
        Machine-readable cause: ``"throttle"``, ``"elevator_limit"``, ``"nozzle_limit"``,
        ``"nozzle_authority"`` (|kappa dM / (T l)| > 1) or ``"no_convergence"``.
    """

    REASONS = ("throttle", "elevator_limit", "nozzle_limit", "nozzle_authority", "no_convergence")

    def __init__(self, reason: str, message: str):
        if reason not in self.REASONS:
            raise ValueError(f"unknown trim failure reason {reason!r}")
        super().__init__(message)
        self.reason = reason
