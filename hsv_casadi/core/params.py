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

from .errors import UsageError
from .units import DEG

# Exact conversion factors (NIST SP 811).
FOOT = 0.3048  # m
SLUG = 14.593902937206364  # kg  (= lbf s^2/ft = 0.45359237 * 9.80665 / 0.3048)


def sourced(value, unit: str, source: str):
    """A dataclass field with a default and its ``unit`` and ``source`` metadata (see :func:`describe`)."""
    return field(default=value, metadata={"unit": unit, "source": source})


_f = sourced


@dataclass(frozen=True)
class VehicleParams:
    """Mass, geometry, environment, engine and actuator constants (SI)."""

    mass: float = _f(9375.0 * SLUG, "kg", "[WS2000]: m = 9375 slug")
    pitch_inertia: float = _f(7.0e6 * SLUG * FOOT**2, "kg m^2", "[WS2000]: I_yy = 7.0e6 slug ft^2")
    reference_area: float = _f(3603.0 * FOOT**2, "m^2", "[WS2000], [TM] Table I: S = 3603 ft^2")
    mean_chord: float = _f(80.0 * FOOT, "m", "[WS2000], [TM] Table I: c_bar = 80 ft")
    elevator_coefficient: float = _f(0.0292, "1/rad", "[WS2000]: c_e in C_M(delta_e) = c_e (delta_e - alpha); paper eq. (2), (5)")
    gravitational_parameter: float = _f(1.39e16 * FOOT**3, "m^3/s^2", "[WS2000]: mu = 1.39e16 ft^3/s^2 (1.3 % below Earth's GM; the fits assume it)")
    earth_radius: float = _f(20_903_500.0 * FOOT, "m", "[WS2000]: R_E = 20,903,500 ft")
    sea_level_density: float = _f(1.2266, "kg/m^3", "paper eq. (3)")
    density_scale_height: float = _f(7315.2, "m", "paper eq. (3) (= 24,000 ft)")
    engine_natural_frequency: float = _f(20.0, "rad/s", "assumption: paper eq. (4) gives no value; common choice in implementations of [WS2000]")
    engine_damping: float = _f(0.7, "-", "assumption: paper eq. (4) gives no value; common choice in implementations of [WS2000]")
    nozzle_arm: float = _f(23.16, "m", "assumption: [TM] Table I, 200-ft body with moment reference 124 ft aft of nose -> 76 ft to the tail")
    elevator_limit: float = _f(20.0 * DEG, "rad", "range of the elevator aerodynamic data of [WS2000]/[TM] (+-20 deg)")
    nozzle_limit: float = _f(15.0 * DEG, "rad", "assumption: no value in the paper")
    throttle_min: float = _f(0.0, "-", "C_T fit of eq. (5): negative throttle would give negative thrust")
    throttle_max: float = _f(2.0, "-", "assumption: eq. (5) gives no upper end; the rich branch (beta > 1) is not extrapolated past twice stoichiometric")

    def __post_init__(self) -> None:
        positive = ("mass", "pitch_inertia", "reference_area", "mean_chord", "elevator_coefficient",
                    "gravitational_parameter", "earth_radius", "sea_level_density", "density_scale_height",
                    "engine_natural_frequency", "engine_damping", "nozzle_arm", "elevator_limit", "nozzle_limit")
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"vehicle parameter {f.name} must be a finite number, got {v!r}")
            if f.name in positive and v <= 0:
                raise ValueError(f"vehicle parameter {f.name} must be > 0, got {v!r}")
        if self.elevator_limit >= math.pi / 2 or self.nozzle_limit >= math.pi / 2:
            raise ValueError("elevator_limit and nozzle_limit must be in (0, pi/2) rad")
        if not self.throttle_min < self.throttle_max:
            raise ValueError(f"throttle_min ({self.throttle_min}) must be < throttle_max ({self.throttle_max})")

    def replace(self, **changes: float) -> "VehicleParams":
        """Return a copy with fields changed; unknown names raise ``KeyError`` listing the valid ones."""
        unknown = sorted(set(changes) - set(field_names(type(self))))
        if unknown:
            raise KeyError(f"unknown vehicle parameter(s) {', '.join(unknown)}; valid names: "
                           f"{', '.join(field_names(type(self)))}")
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class AeroCoefficients:
    """Constant-coefficient aerodynamic and propulsive fits at Mach 15 (paper eq. (5))."""

    lift_alpha: float = _f(0.6203, "1/rad", "eq. (5): C_L = 0.6203 alpha")
    drag_alpha2: float = _f(0.6450, "1/rad^2", "eq. (5): C_D quadratic term")
    drag_alpha: float = _f(0.0043378, "1/rad", "eq. (5): C_D linear term")
    drag_zero: float = _f(0.003772, "-", "eq. (5): C_D constant term")
    thrust_lean_slope: float = _f(0.02576, "-", "eq. (5): C_T = 0.02576 beta for beta < 1")
    thrust_rich_offset: float = _f(0.0224, "-", "eq. (5): C_T = 0.0224 + 0.00336 beta for beta > 1")
    thrust_rich_slope: float = _f(0.00336, "-", "eq. (5)")
    moment_alpha2: float = _f(-0.035, "1/rad^2", "eq. (5): C_M(alpha) quadratic term")
    moment_alpha: float = _f(0.036617, "1/rad", "eq. (5): C_M(alpha) linear term")
    moment_zero: float = _f(5.3261e-6, "-", "eq. (5): C_M(alpha) constant term")
    pitch_damping_alpha2: float = _f(-6.796, "1/rad^2", "eq. (5): C_M(q) = q c/(2V) (-6.796 a^2 + 0.3015 a - 0.2289)")
    pitch_damping_alpha: float = _f(0.3015, "1/rad", "eq. (5)")
    pitch_damping_zero: float = _f(-0.2289, "-", "eq. (5)")


#: Names of the multiplicative aerodynamic uncertainties, in the order of eq. (42).
UNCERTAINTY_NAMES: tuple[str, ...] = ("eps_CL_alpha", "eps_CD_alpha", "eps_CM_alpha", "eps_CM_q", "eps_CM_delta_e")

#: 3-sigma bounds of Table 1, in the order of :data:`UNCERTAINTY_NAMES`.
UNCERTAINTY_BOUNDS: tuple[tuple[float, float], ...] = (
    (0.745, 1.255),  # Table 1, eps_{C_L^alpha}
    (0.88, 1.12),    # Table 1, eps_{C_D^alpha}
    (0.85, 1.15),    # Table 1, eps_{C_M^alpha}
    (0.475, 1.525),  # Table 1, eps_{C_M^q}
    (0.925, 1.075),  # Table 1, eps_{C_M^delta_e}
)

#: Nominal value of every uncertainty multiplier.
NOMINAL_UNCERTAINTY: tuple[float, ...] = (1.0,) * len(UNCERTAINTY_NAMES)


def field_names(cls) -> list[str]:
    """Names of the fields of a parameter dataclass, in declaration order."""
    return [f.name for f in fields(cls)]


def describe(obj) -> list[dict]:
    """Rows ``{name, value, unit, source}`` for a parameter dataclass instance."""
    return [{"name": f.name, "value": getattr(obj, f.name), "unit": f.metadata.get("unit", ""),
             "source": f.metadata.get("source", "")} for f in fields(obj)]


def parse_assignments(pairs) -> VehicleParams:
    """``VehicleParams`` with the ``NAME=VALUE`` overrides of ``pairs`` (the ``--set`` flag), validated.

    Raises
    ------
    UsageError
        A pair without ``=``, an unknown name (the message lists the valid ones) or a value that is not a number.
    """
    changes = {}
    names = field_names(VehicleParams)
    for pair in pairs or ():
        name, sep, value = pair.partition("=")
        if not sep:
            raise UsageError(f"--set expects NAME=VALUE, got {pair!r}")
        if name not in names:
            raise UsageError(f"--set: unknown vehicle parameter {name!r}; valid names: {', '.join(names)}")
        try:
            changes[name] = float(value)
        except ValueError:
            raise UsageError(f"--set {name}: value {value!r} is not a number") from None
    return VehicleParams().replace(**changes)
