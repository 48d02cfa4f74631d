"""Exception types.  Every message names the offending quantity and its valid range."""
from __future__ import annotations


class HsvError(Exception):
    """Base class of the errors this package raises on purpose."""


class UsageError(HsvError, ValueError):
    """A command-line usage error (a malformed flag value): one line on stderr, exit code 2.

    Defined in the model core, not in the CLI module, so that ``python -m hsv_casadi.cli`` and every
    module raising it share one class.
    """


class InputRangeError(HsvError, ValueError):
    """An input is NaN, infinite or outside its documented range."""


class UnknownNameError(HsvError, KeyError):
    """A name that is not one of the valid ones (a vehicle parameter, a registry entry); the message lists them."""

    def __str__(self) -> str:  # KeyError quotes its argument; the message is for people
        return str(self.args[0]) if self.args else ""


class OutputLocationError(HsvError, OSError):
    """An output path cannot be written (missing permission, a file where a folder is needed, ...)."""


class TrimInfeasibleError(HsvError, RuntimeError):
    """No trim exists for the request, or the solver did not find one.

    Attributes
    ----------
    reason : str
        Machine-readable cause: ``"throttle"``, ``"elevator_limit"``, ``"nozzle_limit"``,
        ``"nozzle_authority"`` (|kappa dM / (T l)| > 1), ``"no_convergence"`` or ``"alpha_limit"`` (lift
        cannot carry the weight within the model's angle-of-attack range, e.g. no dynamic pressure).
    """

    # New reasons go last: trim maps store the index into ("trimmed",) + REASONS.
    REASONS = ("throttle", "elevator_limit", "nozzle_limit", "nozzle_authority", "no_convergence", "alpha_limit")

    def __init__(self, reason: str, message: str):
        if reason not in self.REASONS:
            raise ValueError(f"unknown trim failure reason {reason!r}")
        super().__init__(message)
        self.reason = reason


class UntrustedCacheError(HsvError):
    """The cache folder, an entry folder or an entry is not the user's own (another owner, writable by
    group or others, a link of another user): nothing is loaded from it; one line, exit 2.

    An environment error like :class:`OutputLocationError`, but not an ``OSError``: code that treats an
    unwritable cache as a miss (``except OSError``) must not swallow it.
    """


class ResultsError(HsvError, ValueError):
    """A results folder or file cannot be read or reported as asked (it holds no results, a foreign or damaged
    file, an optional package is missing): one line, exit 2."""
