"""Range checks for user-facing inputs (SI units)."""
from __future__ import annotations

import dataclasses
import difflib
import math
import os
from dataclasses import dataclass
import tempfile
from numbers import Real
from pathlib import Path
from typing import Optional

import numpy as np

from .errors import InputRangeError, OutputLocationError
from .output_folder import check_output_target, check_path_text

#: Valid flight-condition ranges accepted by trim and linearization.  The
#: aerodynamic fits of eq. (5) are local to Mach 15 cruise; these ranges only
#: exclude inputs that make the equations themselves meaningless.
SPEED_RANGE = (1.0, 10_000.0)  # m/s
ALTITUDE_RANGE = (0.0, 100_000.0)  # m
FLIGHT_PATH_RANGE = (-math.radians(89.0), math.radians(89.0))  # rad
#: Simulated time of a run, s: (0, 1e5] (1e5 s of 1 kHz steps is 1e8 steps, beyond any study's need).
DURATION_RANGE = (0.0, 1e5)
#: RK4 steps of the plant per controller period: [1, 100].
SUBSTEPS_RANGE = (1, 100)


@dataclass(frozen=True)
class Interval:
    """A valid range ``lo .. hi`` whose ends are open or closed as ``ends`` says ("(]", "()", "[]", "[)")."""

    lo: float
    hi: float
    ends: str = "(]"

    def __post_init__(self) -> None:
        if self.ends not in ("(]", "()", "[]", "[)") or not self.lo < self.hi:
            raise ValueError(f"bad interval {self.ends[0]}{self.lo}, {self.hi}{self.ends[1]}")

    def contains(self, v: float) -> bool:
        above = v > self.lo if self.ends[0] == "(" else v >= self.lo
        below = v < self.hi if self.ends[1] == ")" else v <= self.hi
        return bool(above and below)

    def __str__(self) -> str:
        return f"{self.ends[0]}{self.lo:.6g}, {self.hi:.6g}{self.ends[1]}"


#: (0, inf): a finite positive number.
POSITIVE = Interval(0.0, math.inf, "()")


def check_field(owner: str, name: str, value, valid: Interval, unit: str = "") -> float:
    """``float(value)``, or :class:`InputRangeError` naming ``owner name``, the value and ``valid``."""
    u = f" {unit}" if unit and unit != "-" else ""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputRangeError(f"{owner} {name} must be a number, got {value!r}; valid range {valid}{u}")
    v = float(value)
    if math.isnan(v) or not valid.contains(v):  # inf only where the range's closed end is inf
        raise InputRangeError(f"{owner} {name} = {v:g}{u} is outside its valid range {valid}{u}")
    return v


def check_fields(obj, owner: str) -> None:
    """Check every field of the dataclass ``obj`` that declares a ``valid`` range in its metadata.

    Parameters
    ----------
    obj : dataclass instance
        Fields made with :func:`hsv_casadi.core.params.sourced`.
    owner : str
        How messages name the fields' owner, e.g. ``"vehicle parameter"``.
    """
    for f in dataclasses.fields(obj):
        valid = f.metadata.get("valid")
        if valid is not None:
            check_field(owner, f.name, getattr(obj, f.name), valid, f.metadata.get("unit", ""))


def check_scalar(name: str, value: float, lo: float, hi: float, unit: str = "") -> float:
    """Return ``float(value)`` or raise :class:`InputRangeError` naming ``name`` and ``[lo, hi]``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputRangeError(f"{name} must be a number, got {value!r}") from None
    u = f" {unit}" if unit else ""
    if not math.isfinite(v):
        raise InputRangeError(f"{name} must be finite, got {v}{u}; valid range [{lo:g}, {hi:g}]{u}")
    if not lo <= v <= hi:
        raise InputRangeError(f"{name} = {v:g}{u} is outside the valid range [{lo:g}, {hi:g}]{u}")
    return v


def check_flight_condition(V: float, h: float, gamma: float) -> tuple[float, float, float]:
    """Check speed (m/s), altitude (m) and flight-path angle (rad)."""
    return (check_scalar("V", V, *SPEED_RANGE, "m/s"),
            check_scalar("h", h, *ALTITUDE_RANGE, "m"),
            check_scalar("gamma", gamma, *FLIGHT_PATH_RANGE, "rad"))


def check_kappa(kappa: float) -> float:
    """Check the nozzle share of the control moment, kappa in [0, 1] (eq. (35))."""
    return check_scalar("kappa", kappa, 0.0, 1.0)


def check_finite_array(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    """Return ``value`` as a float array of ``shape``; raise on wrong shape or non-finite entries."""
    a = np.asarray(value, dtype=float)
    if a.shape != shape:
        raise InputRangeError(f"{name} must have shape {shape}, got {a.shape}")
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise InputRangeError(f"{name} has non-finite entries at index {bad.tolist()}")
    return a


def is_number(v) -> bool:
    return isinstance(v, (Real, np.number)) and not isinstance(v, (bool, np.bool_))


def check_finite_number(name: str, v) -> float:
    if not is_number(v):
        raise InputRangeError(f"{name} must be a real number, got {v!r}")
    x = float(v)
    if not math.isfinite(x):
        raise InputRangeError(f"{name} must be finite, got {x}")
    return x


def check_positive(name: str, v) -> float:
    x = check_finite_number(name, v)
    if not x > 0:
        raise InputRangeError(f"{name} must be > 0, got {x:g}")
    return x


def check_bounds(theta_min, theta_max) -> tuple[float, float]:
    lo, hi = check_finite_number("theta_min", theta_min), check_finite_number("theta_max", theta_max)
    if not lo < hi:
        raise InputRangeError(f"theta_min ({lo:g}) must be < theta_max ({hi:g})")
    return lo, hi


def check_matrix(name: str, a, shape: Optional[tuple[Optional[int], Optional[int]]] = None) -> np.ndarray:
    """``a`` as a finite 2-D float array (scalars become 1x1); ``None`` in ``shape`` is free."""
    m = np.asarray(a, dtype=float)
    if m.ndim < 2:
        m = m.reshape(1, -1) if m.ndim == 1 else m.reshape(1, 1)
    if m.ndim != 2:
        raise InputRangeError(f"{name} must be a matrix, got an array of shape {m.shape}")
    if shape is not None:
        for axis, want in enumerate(shape):
            if want is not None and m.shape[axis] != want:
                raise InputRangeError(f"{name} must have shape {tuple('n' if s is None else s for s in shape)} "
                                      f"consistent with the other matrices, got {m.shape}")
    if not np.all(np.isfinite(m)):
        raise InputRangeError(f"{name} has non-finite entries")
    return m


def check_vector(name: str, v, n: int) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.size != n:
        raise InputRangeError(f"{name} must have {n} entries, got {a.size}")
    if not np.all(np.isfinite(a)):
        raise InputRangeError(f"{name} has non-finite entries")
    return a


def check_polynomial(name: str, p) -> np.ndarray:
    a = np.atleast_1d(np.asarray(p, dtype=float))
    if a.ndim != 1 or not np.all(np.isfinite(a)):
        raise InputRangeError(f"{name} must be a 1-D array of finite polynomial coefficients")
    a = np.trim_zeros(a, "f")
    if a.size == 0:
        raise InputRangeError(f"{name} is the zero polynomial")
    return a


def check_state_space(A, B, C, D) -> tuple:
    """Check an (A, B, C, D) tuple; a system without states has A of shape (0, 0)."""
    A = np.asarray(A, dtype=float)
    n = 0 if A.size == 0 else check_matrix("A", A).shape[0]
    A = check_matrix("A", A, (n, n)) if n else np.zeros((0, 0))
    D = check_matrix("D", D)
    p, m = D.shape
    if n:
        B = np.asarray(B, dtype=float)
        B = check_matrix("B", B.reshape(n, -1) if B.ndim == 1 else B, (n, m))
        C = check_matrix("C", C, (p, n))
    else:
        B, C = np.zeros((0, m)), np.zeros((p, 0))
    return A, B, C, D


def check_dt(dt) -> float:
    """Return ``float(dt)`` or raise :class:`InputRangeError` unless 0 < dt < inf (s)."""
    try:
        v = float(dt)
    except (TypeError, ValueError):
        raise InputRangeError(f"dt must be a number of seconds, got {dt!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise InputRangeError(f"dt = {v:g} s is outside the valid range (0, inf) s")
    return v


class SamplingError(InputRangeError):
    """A controller period that does not divide a run's duration or its log interval."""


def _whole(ratio: float) -> Optional[int]:
    """``round(ratio)`` if ``ratio`` is a whole number to 1e-9 relative (float division of decimals), else None."""
    n = round(ratio)
    return n if n >= 1 and abs(ratio - n) <= 1e-9 * max(1.0, abs(ratio)) else None


#: Periods a message may suggest (s): round values, largest first.
_ROUND_DTS = (0.01, 0.005, 0.004, 0.0025, 0.002, 0.00125, 0.001, 0.0008, 0.000625, 0.0005, 0.0004, 0.00025, 0.0002,
              0.000125, 0.0001)


def _example_dt(dt: float, spans: tuple) -> str:
    """`` (e.g. X s)`` with the round period nearest below ``dt`` that divides every span, or ''."""
    fits = [c for c in _ROUND_DTS if all(_whole(s / c) is not None for s in spans)]
    below = [c for c in fits if c <= dt] or fits[-1:]
    return f" (e.g. {below[0]:g} s)" if below else ""


def check_sampling(duration: float, dt: float, log_interval: float) -> tuple[int, int]:
    """``(steps, log_every)`` of a run: its controller periods and the periods between logged samples.

    The run is exactly ``duration`` long and the history exactly ``log_interval`` apart (or every period
    when ``dt >= log_interval``): a ``dt`` that divides neither would silently shorten the run or stretch
    the log, so it is refused (:class:`InputRangeError` naming dt, the duration and the log interval).
    """
    log_every = check_log_interval(dt, log_interval)
    steps = _whole(duration / dt)
    if steps is None:
        raise SamplingError(f"dt = {dt:g} s does not divide the duration {duration:g} s into whole controller "
                              f"periods ({duration / dt:.6g}); valid: a dt with duration / dt a whole number"
                              f"{_example_dt(dt, (duration, log_interval))}, or another duration")
    return steps, log_every


#: Seconds between logged samples (``SimulationOptions.log_interval``).
LOG_INTERVAL_RANGE = (1e-6, 100.0)


def check_log_interval(dt: float, log_interval: float) -> int:
    """Controller periods between logged samples (see :func:`check_sampling`); :class:`InputRangeError` if
    ``log_interval`` is outside :data:`LOG_INTERVAL_RANGE` s or ``dt`` does not divide it."""
    lo, hi = LOG_INTERVAL_RANGE
    if not (isinstance(log_interval, (int, float)) and lo <= log_interval <= hi):
        raise InputRangeError(f"log_interval = {log_interval!r} s is outside the valid range [{lo:g}, {hi:g}] s")
    if dt >= log_interval * (1 - 1e-9):
        return 1
    log_every = _whole(log_interval / dt)
    if log_every is None:
        raise SamplingError(f"dt = {dt:g} s does not divide the log interval {log_interval:g} s "
                              f"({log_interval / dt:.6g} periods); valid: a dt with log_interval / dt a whole "
                              f"number{_example_dt(dt, (log_interval,))}, or dt >= {log_interval:g} s (every period "
                              "logged)")
    return log_every


def check_array(name: str, value, lo: float, hi: float, unit: str = "") -> np.ndarray:
    """Float array of ``value``; raise :class:`InputRangeError` naming ``name``, the first bad entry and ``[lo, hi]``."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputRangeError(f"{name} must be a number or an array of numbers, got {value!r}") from None
    u = f" {unit}" if unit else ""
    bad = np.flatnonzero(np.isnan(a))
    if bad.size:
        raise InputRangeError(f"{name} is NaN at flat index {bad[:10].tolist()}; valid range [{lo:g}, {hi:g}]{u}")
    bad = np.flatnonzero(~((a >= lo) & (a <= hi)))
    if bad.size:
        i = int(bad[0])
        raise InputRangeError(f"{name} = {a.flat[i]:g}{u} (flat index {i}, {bad.size} entries) is outside "
                              f"the valid range [{lo:g}, {hi:g}]{u}")
    return a


def _check_writable_folder(path: Path, flag: str, given) -> None:
    """Raise unless the nearest existing folder on ``path``'s way up accepts a new file (probed, then removed)."""
    probe = path
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise OutputLocationError(f"{flag} {given}: {probe} is a file, not a folder")
    try:
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as err:
        raise OutputLocationError(f"{flag} {given}: cannot write in {probe} ({err.strerror or err})") from None


def check_output_dir(path, flag: str = "--out") -> Path:
    """Check, before any work, that ``path`` is or can become a writable folder; nothing is created.

    The commands open their folder with :func:`hsv_casadi.core.output_folder.open_output`, which makes
    the same checks (:func:`~hsv_casadi.core.output_folder.check_output_target`) and stages the output.

    Raises
    ------
    OutputLocationError
        ``path`` is empty, a link, a file, or the nearest existing folder on its way up cannot be written.
    """
    check_output_target(path, flag)
    p = Path(path)
    _check_writable_folder(p, flag, path)
    return p


def check_output_file(path, flag: str = "--out", suffixes: Optional[tuple[str, ...]] = None) -> Path:
    """Check, before any work, that the file ``path`` can be written (its folder may not exist yet).

    Raises
    ------
    OutputLocationError
        ``path`` is a folder, has a suffix not in ``suffixes``, or its folder cannot be written.
    """
    try:
        return _check_output_file(Path(check_path_text(path, flag)), path, flag, suffixes)
    except OutputLocationError:
        raise
    except OSError as err:  # a name too long, a folder that cannot be looked into: the path is the input
        raise OutputLocationError(f"{flag} {path}: {err.strerror or err}") from None


def _check_output_file(p: Path, path, flag: str, suffixes: Optional[tuple[str, ...]]) -> Path:
    if str(path).strip() == "":
        raise OutputLocationError(f"{flag}: an empty path is not a file")
    if os.path.islink(p):  # a dangling one too: writing would create or change a file elsewhere
        raise OutputLocationError(f"{flag} {path}: is a symbolic link (to {os.readlink(p)}); hsv never writes through "
                                  f"a link: remove it or choose another name")
    if p.is_dir() or str(path).endswith(("/", "\\")):
        raise OutputLocationError(f"{flag} {path!s}: is a folder, not a file")
    if suffixes is not None and p.suffix not in suffixes:
        choices = ", ".join(suffixes[:-1]) + " or " + suffixes[-1] if len(suffixes) > 1 else suffixes[0]
        raise OutputLocationError(f"{flag}: unknown file type {p.suffix!r} for {path}; use {choices}")
    _check_writable_folder(p.parent, flag, path)
    return p


def nearest_name(text, valid, cutoff: float = 0.6) -> Optional[str]:
    """The valid name nearest to ``text`` (the one rule of every "did you mean"): the same name in another
    case, else the first one ``text`` begins, else difflib's closest above ``cutoff``; None if none is."""
    names = [str(v) for v in valid]
    low = str(text).lower()
    for candidates in ([n for n in names if n.lower() == low], [n for n in names if low and n.lower().startswith(low)]):
        if candidates:
            return candidates[0]
    near = difflib.get_close_matches(str(text), names, n=1, cutoff=cutoff)
    return near[0] if near else None


def did_you_mean(text, valid) -> str:
    """``" (did you mean x?)"`` when a valid name is near ``text`` (:func:`nearest_name`), else ``""``."""
    near = nearest_name(text, valid)
    return f" (did you mean {near}?)" if near else ""

