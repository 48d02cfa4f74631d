"""Every vehicle and aerodynamic constant declares a valid range, and every way of setting it checks that range."""
import math
from dataclasses import fields

import pytest

from hsv_casadi.core.errors import InputRangeError, UsageError
from hsv_casadi.core.params import (UNCERTAINTY_BOUNDS, UNCERTAINTY_RANGE, AeroCoefficients, Interval, VehicleParams,
                                    check_uncertainty, describe, parse_assignments)
from trim import trim

CLASSES = (VehicleParams, AeroCoefficients)


def _outside(valid: Interval) -> list[float]:
    """Values just outside each end of ``valid`` (the end itself when it is open)."""
    out = []
    for end, step, is_open in ((valid.lo, -1, valid.ends[0] == "("), (valid.hi, 1, valid.ends[1] == ")")):
        out.append(end if is_open else end + step * max(abs(end) * 1e-9, 1e-300))
    return out


@pytest.mark.parametrize("cls", CLASSES)
def test_every_field_has_a_range_that_holds_its_default(cls):
    for f in fields(cls):
        valid = f.metadata.get("valid")
        assert isinstance(valid, Interval), f"{cls.__name__}.{f.name} declares no valid range"
        assert valid.contains(f.default), f"{f.name} default {f.default} outside {valid}"
        assert math.isfinite(valid.lo) and math.isfinite(valid.hi), f"{f.name}: a range must be finite at both ends"
    assert all(row["valid"].startswith(("(", "[")) for row in describe(cls()))


@pytest.mark.parametrize("cls", CLASSES)
def test_constructor_rejects_values_just_outside_each_range(cls):
    for f in fields(cls):
        for bad in _outside(f.metadata["valid"]) + [math.nan, math.inf]:
            with pytest.raises(InputRangeError) as err:
                cls(**{f.name: bad})
            msg = str(err.value)
            assert f.name in msg and str(f.metadata["valid"]) in msg, msg


def test_physical_ranges_named_in_the_issue():
    P = [f for f in fields(VehicleParams)]
    valid = {f.name: f.metadata["valid"] for f in P}
    for name in ("mass", "pitch_inertia", "reference_area", "mean_chord", "sea_level_density",
                 "density_scale_height", "engine_natural_frequency", "engine_damping", "nozzle_arm"):
        assert not valid[name].contains(0.0) and valid[name].contains(valid[name].hi), name  # positive, hi closed
    for name in ("elevator_limit", "nozzle_limit"):
        assert str(valid[name]) == f"(0, {math.pi / 2:.6g})"
    assert valid["throttle_min"].contains(0.0) and not valid["throttle_min"].contains(-1e-12)
    assert UNCERTAINTY_RANGE.contains(10.0) and not UNCERTAINTY_RANGE.contains(0.0)
    assert all(UNCERTAINTY_RANGE.contains(lo) and UNCERTAINTY_RANGE.contains(hi) for lo, hi in UNCERTAINTY_BOUNDS)


def test_cross_field_throttle_order_is_checked_everywhere():
    with pytest.raises(InputRangeError, match="throttle_min must be < throttle_max"):
        VehicleParams(throttle_min=2.0)
    with pytest.raises(InputRangeError, match="throttle_min must be < throttle_max"):
        VehicleParams().replace(throttle_min=3.0, throttle_max=2.5)
    with pytest.raises(InputRangeError, match="throttle_min must be < throttle_max"):
        parse_assignments(["throttle_max=0.5", "throttle_min=0.5"])
    assert VehicleParams().replace(throttle_min=0.5, throttle_max=3.0).throttle_max == 3.0


@pytest.mark.parametrize("pairs, text", [
    (["mean_chord=1e308"], "mean_chord = 1e+308 m is outside its valid range (0, 1000] m"),
    (["throttle_min=-5"], "throttle_min = -5 is outside its valid range [0, 100)"),
    (["elevator_limit=2"], "elevator_limit = 2 rad is outside its valid range (0, 1.5708) rad"),
    (["mass=nan"], "mass = nan kg is outside"),
    (["engine_damping=0"], "engine_damping = 0 is outside its valid range (0, 100]"),
])
def test_set_names_field_value_and_range(pairs, text):
    with pytest.raises(InputRangeError) as err:
        parse_assignments(pairs)
    assert text in str(err.value)


def test_set_still_rejects_malformed_pairs_as_usage_errors():
    with pytest.raises(UsageError, match="not a number"):
        parse_assignments(["mass=heavy"])


def test_replace_checks_ranges_like_the_constructor():
    with pytest.raises(InputRangeError, match="nozzle_arm"):
        VehicleParams().replace(nozzle_arm=-1.0)
    # A planted bypass (assignment without validation) would leave the value in place:
    assert VehicleParams().replace(nozzle_arm=1e3).nozzle_arm == 1e3


@pytest.mark.parametrize("values, name", [((1e300, 1, 1, 1, 1), "eps_CL_alpha"), ((1, 1, 1, 1, 0.0), "eps_CM_delta_e"),
                                          ((1, -1, 1, 1, 1), "eps_CD_alpha"), ((1, 1, 10.5, 1, 1), "eps_CM_alpha")])
def test_uncertainty_multipliers_are_in_their_range(values, name):
    with pytest.raises(InputRangeError, match=rf"{name} = .* outside its valid range \(0, 10\]"):
        check_uncertainty(values)
    with pytest.raises(InputRangeError, match=name):
        trim(4590.28, 33528.0, uncertainty=values)
    assert check_uncertainty((10, 1, 1, 1, 0.01)) == (10.0, 1.0, 1.0, 1.0, 0.01)


def _settings_classes():
    from allocation.closed_form import AllocationGuards
    from allocation.qp import QPAllocatorSettings
    from hsv_casadi.control.baseline import BaselineSettings
    from hsv_casadi.control.kappa_filter import KappaFilterSettings
    from hsv_casadi.control.references import ReferenceFilterSettings
    return [AllocationGuards, QPAllocatorSettings, BaselineSettings, KappaFilterSettings, ReferenceFilterSettings]


@pytest.mark.parametrize("cls", _settings_classes(), ids=lambda c: c.__name__)
def test_every_numeric_setting_declares_and_enforces_its_range(cls):
    """One validation mechanism: each float field of a settings class declares ``valid`` and is checked by it."""
    import dataclasses
    import math
    for f in dataclasses.fields(cls):
        if not (isinstance(f.default, float) and not isinstance(f.default, bool)):
            continue
        valid = f.metadata.get("valid")
        assert isinstance(valid, Interval), f"{cls.__name__}.{f.name} declares no valid range"
        assert valid.contains(f.default)
        for bad in [math.nan, *(v for v in (valid.lo - 1.0 if valid.ends[0] == "[" else valid.lo,
                                            valid.hi + 1.0 if valid.ends[1] == "]" else valid.hi)
                               if math.isfinite(v) or valid.ends[1] == ")")]:
            with pytest.raises(InputRangeError, match=f.name):
                cls(**{f.name: bad})
