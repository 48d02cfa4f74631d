"""Vehicle, aerodynamic and uncertainty constants of the winged-cone model.

Every field is in SI units (kg, m, s, rad) and carries its source in the
field metadata (``source``) together with its unit (``unit``).  Imperial
values from the literature are converted here, once, with the exact factors
below; nothing else in the package converts units.

References
----------
[paper]   L1 adaptive control of a generic hypersonic vehicle model with a
          blended pneumatic and thrust vectoring control strategy, eqs. (1)-(5),
          Table 1.
[WS2000]  Q. Wang, R. F. Stengel, "Robust nonlinear control of a hypersonic
          aircraft", J. Guidance, Control, and Dynamics 23(4), 2000 (the
          paper's ref. [9]).
[TM]      J. D. Shaughnessy et al., "Hypersonic vehicle simulation model:
          winged-cone configuration", NASA TM-102610, 1990, Table I.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields
from typing import Optional

from .errors import InputRangeError, UnknownNameError, UsageError
from .uncertain import PAPER_PARAMETERS, UNCERTAIN_PARAMETERS
from .validation import Interval, check_field, check_fields, did_you_mean
from .units import DEG

# Exact conversion factors (NIST SP 811).
FOOT = 0.3048  # m
SLUG = 14.593902937206364  # kg  (= lbf s^2/ft = 0.45359237 * 9.80665 / 0.3048)


#: The paper's trimmed cruise (Sections 2 and 4.1): the initial condition of both paper studies, the
#: default of every command that trims, and the design point of the scheduled gain.  m/s and m.
NOMINAL_SPEED = 4590.28  # m/s, paper Sections 2 and 4.1; valid: any trimmable speed
NOMINAL_ALTITUDE = 33528.0  # m (110,000 ft), paper Sections 2 and 4.1; valid: any trimmable altitude


def sourced(value, unit: str, source: str, valid: Optional[Interval] = None):
    """A dataclass field with a default and its ``unit``, ``source`` and ``valid`` range metadata (see :func:`describe`).

    ``valid`` is required for the vehicle and aerodynamic constants (a test checks it); every settings
    class declares it for its numeric fields and checks them with :func:`~hsv_casadi.core.validation.check_fields`.
    """
    return field(default=value, metadata={"unit": unit, "source": source, "valid": valid})


_f = sourced
_ANGLE = Interval(0.0, math.pi / 2, "()")  # a deflection limit: some authority, less than a right angle


def _band(value: float, factor: float = 10.0) -> Interval:
    """Generous band around a fit coefficient of eq. (5): |c| <= factor |c_paper|, either sign."""
    return Interval(-factor * abs(value), factor * abs(value), "[]")


def _positive_band(value: float, factor: float = 10.0) -> Interval:
    """(0, factor c_paper]: a coefficient whose sign sets the direction of an effect (lift, thrust per throttle)."""
    return Interval(0.0, factor * value)


@dataclass(frozen=True)
class VehicleParams:
    """Mass, geometry, environment, engine and actuator constants (SI).

    Each field's ``valid`` range (field metadata, see :func:`describe`) is checked on construction
    and by :meth:`replace`; the ranges are physical (positive sizes, deflection limits below a right
    angle) with upper ends far beyond any vehicle, to keep the arithmetic finite (docs/FIDELITY.md).
    """

    mass: float = _f(9375.0 * SLUG, "kg", "[WS2000]: m = 9375 slug", Interval(0.0, 1e9))
    pitch_inertia: float = _f(7.0e6 * SLUG * FOOT**2, "kg m^2", "[WS2000]: I_yy = 7.0e6 slug ft^2", Interval(0.0, 1e13))
    reference_area: float = _f(3603.0 * FOOT**2, "m^2", "[WS2000], [TM] Table I: S = 3603 ft^2", Interval(0.0, 1e5))
    mean_chord: float = _f(80.0 * FOOT, "m", "[WS2000], [TM] Table I: c_bar = 80 ft", Interval(0.0, 1e3))
    elevator_coefficient: float = _f(0.0292, "1/rad", "[WS2000]: c_e in C_M(delta_e) = c_e (delta_e - alpha); "
                                     "paper eq. (2), (5)", Interval(0.0, 1.0))
    gravitational_parameter: float = _f(1.39e16 * FOOT**3, "m^3/s^2", "[WS2000]: mu = 1.39e16 ft^3/s^2 (1.3 % below "
                                        "Earth's GM; the fits assume it)", Interval(0.0, 1e18))
    earth_radius: float = _f(20_903_500.0 * FOOT, "m", "[WS2000]: R_E = 20,903,500 ft",
                             Interval(1e3, 1e9, "[]"))
    sea_level_density: float = _f(1.2266, "kg/m^3", "paper eq. (3)", Interval(0.0, 100.0))
    density_scale_height: float = _f(7315.2, "m", "paper eq. (3) (= 24,000 ft)", Interval(0.0, 1e6))
    engine_natural_frequency: float = _f(20.0, "rad/s", "assumption: paper eq. (4) gives no value; common choice in "
                                         "implementations of [WS2000]", Interval(0.0, 1e4))
    engine_damping: float = _f(0.7, "-", "assumption: paper eq. (4) gives no value; common choice in implementations "
                               "of [WS2000]", Interval(0.0, 100.0))
    nozzle_arm: float = _f(23.16, "m", "assumption: [TM] Table I, 200-ft body with moment reference 124 ft aft of "
                           "nose -> 76 ft to the tail", Interval(0.0, 1e3))
    elevator_limit: float = _f(20.0 * DEG, "rad", "range of the elevator aerodynamic data of [WS2000]/[TM] (+-20 deg)",
                               _ANGLE)
    nozzle_limit: float = _f(15.0 * DEG, "rad", "assumption: no value in the paper", _ANGLE)
    throttle_min: float = _f(0.0, "-", "C_T fit of eq. (5): negative throttle would give negative thrust",
                             Interval(0.0, 100.0, "[)"))
    throttle_max: float = _f(2.0, "-", "assumption: eq. (5) gives no upper end; the rich branch (beta > 1) is not "
                             "extrapolated past twice stoichiometric", Interval(0.0, 100.0))

    def __post_init__(self) -> None:
        check_fields(self, "vehicle parameter")
        if not self.throttle_min < self.throttle_max:
            raise InputRangeError(f"vehicle parameters throttle_min = {self.throttle_min:g} and throttle_max = "
                                  f"{self.throttle_max:g}: throttle_min must be < throttle_max")

    def replace(self, **changes: float) -> "VehicleParams":
        """Return a copy with fields changed; unknown names raise ``KeyError`` listing the valid ones."""
        unknown = sorted(set(changes) - set(field_names(type(self))))
        if unknown:
            raise UnknownNameError(f"unknown vehicle parameter(s) {', '.join(unknown)}; valid names: "
                           f"{', '.join(field_names(type(self)))}")
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class AeroCoefficients:
    """Constant-coefficient aerodynamic and propulsive fits at Mach 15 (paper eq. (5)).

    Valid ranges: within ten times each paper value in magnitude, either sign (so the sign variants
    that circulate, e.g. of ``moment_zero``, stay allowed), except that lift and lean-thrust slopes
    stay positive (their sign sets the direction of the effect).
    """

    lift_alpha: float = _f(0.6203, "1/rad", "eq. (5): C_L = 0.6203 alpha", _positive_band(0.6203))
    drag_alpha2: float = _f(0.6450, "1/rad^2", "eq. (5): C_D quadratic term", _band(0.6450))
    drag_alpha: float = _f(0.0043378, "1/rad", "eq. (5): C_D linear term", _band(0.0043378))
    drag_zero: float = _f(0.003772, "-", "eq. (5): C_D constant term", _band(0.003772))
    thrust_lean_slope: float = _f(0.02576, "-", "eq. (5): C_T = 0.02576 beta for beta < 1", _positive_band(0.02576))
    thrust_rich_offset: float = _f(0.0224, "-", "eq. (5): C_T = 0.0224 + 0.00336 beta for beta > 1", _band(0.0224))
    thrust_rich_slope: float = _f(0.00336, "-", "eq. (5)", _band(0.00336))
    moment_alpha2: float = _f(-0.035, "1/rad^2", "eq. (5): C_M(alpha) quadratic term", _band(-0.035))
    moment_alpha: float = _f(0.036617, "1/rad", "eq. (5): C_M(alpha) linear term", _band(0.036617))
    moment_zero: float = _f(5.3261e-6, "-", "eq. (5): C_M(alpha) constant term", _band(5.3261e-6))
    pitch_damping_alpha2: float = _f(-6.796, "1/rad^2", "eq. (5): C_M(q) = q c/(2V) (-6.796 a^2 + 0.3015 a - 0.2289)",
                                     _band(-6.796))
    pitch_damping_alpha: float = _f(0.3015, "1/rad", "eq. (5)", _band(0.3015))
    pitch_damping_zero: float = _f(-0.2289, "-", "eq. (5)", _band(-0.2289))

    def __post_init__(self) -> None:
        check_fields(self, "aerodynamic coefficient")


#: Names of the multiplicative aerodynamic uncertainties, in the order of eq. (42): the paper's parameter set
#: (:data:`hsv_casadi.core.uncertain.PAPER_PARAMETERS`; the facts live in that registry).
UNCERTAINTY_NAMES: tuple[str, ...] = PAPER_PARAMETERS

#: 3-sigma bounds of Table 1, in the order of :data:`UNCERTAINTY_NAMES` (from the registry).
UNCERTAINTY_BOUNDS: tuple[tuple[float, float], ...] = tuple(UNCERTAIN_PARAMETERS[n].bounds for n in PAPER_PARAMETERS)

#: Nominal value of every uncertainty multiplier.
NOMINAL_UNCERTAINTY: tuple[float, ...] = (1.0,) * len(UNCERTAINTY_NAMES)

#: Valid range of each multiplier given by hand (``--uncertainty``, ``trim(uncertainty=...)``): a
#: coefficient may shrink towards zero or grow tenfold, far beyond Table 1's 3-sigma box, but keep its sign.
UNCERTAINTY_RANGE = Interval(0.0, 10.0)


def check_uncertainty(values, parameters: tuple[str, ...] = PAPER_PARAMETERS) -> tuple[float, ...]:
    """The multipliers of the parameter set ``parameters`` (default: the five of Table 1) as floats.

    :class:`InputRangeError` on a wrong count (naming the expected count and names) or names the first
    value outside :data:`UNCERTAINTY_RANGE`.
    """
    values = tuple(values)
    if len(values) != len(parameters):
        raise InputRangeError(f"uncertainty must have {len(parameters)} multipliers "
                              f"({', '.join(parameters)}), got {len(values)}")
    return tuple(check_field("uncertainty multiplier", name, float(v) if hasattr(v, "__float__") else v,
                             UNCERTAINTY_RANGE) for name, v in zip(parameters, values))


def field_names(cls) -> list[str]:
    """Names of the fields of a parameter dataclass, in declaration order."""
    return [f.name for f in fields(cls)]


def describe(obj) -> list[dict]:
    """Rows ``{name, value, unit, source, valid}`` for a parameter dataclass instance (``valid`` as text)."""
    return [{"name": f.name, "value": getattr(obj, f.name), "unit": f.metadata.get("unit", ""),
             "source": f.metadata.get("source", ""), "valid": str(f.metadata.get("valid", ""))} for f in fields(obj)]


def split_assignments(pairs) -> tuple[dict, dict]:
    """The ``NAME=VALUE`` pairs of ``--set`` as ``(vehicle changes, aero changes)``: floats by field name.

    Every :class:`VehicleParams` and :class:`AeroCoefficients` field is accepted (the two share no name).

    Raises
    ------
    UsageError
        A pair without ``=``, an unknown name (with the nearest valid one and the valid names) or a value
        that is not a number.
    """
    vehicle_names, aero_names = field_names(VehicleParams), field_names(AeroCoefficients)
    vehicle, aero = {}, {}
    for pair in pairs or ():
        name, sep, value = pair.partition("=")
        if not sep:
            raise UsageError(f"--set expects NAME=VALUE, got {pair!r}")
        if name not in vehicle_names and name not in aero_names:
            hint = did_you_mean(name, vehicle_names + aero_names)
            raise UsageError(f"--set: unknown vehicle parameter {name!r} (nor aero coefficient){hint}; valid names: "
                             f"{', '.join(vehicle_names)}; {', '.join(aero_names)}")
        try:
            number = float(value)
        except ValueError:
            raise UsageError(f"--set {name}: value {value!r} is not a number") from None
        (vehicle if name in vehicle_names else aero)[name] = number
    return vehicle, aero


def parse_assignments(pairs, params: Optional[VehicleParams] = None,
                      aero: Optional[AeroCoefficients] = None) -> tuple[VehicleParams, AeroCoefficients]:
    """``(VehicleParams, AeroCoefficients)`` with the ``NAME=VALUE`` overrides of ``pairs`` (``--set``), validated.

    Parameters
    ----------
    pairs : sequence of str
        ``NAME=VALUE``; NAME any vehicle or aero field.
    params, aero : optional
        What the pairs change (default: the paper's constants).

    Raises
    ------
    UsageError
        As :func:`split_assignments`.
    InputRangeError
        A value outside the field's valid range, or throttle_min >= throttle_max.
    """
    vehicle_changes, aero_changes = split_assignments(pairs)
    params = (params or VehicleParams()).replace(**vehicle_changes) if vehicle_changes else (params or VehicleParams())
    aero = aero or AeroCoefficients()
    if aero_changes:
        aero = dataclasses.replace(aero, **aero_changes)
    return params, aero
