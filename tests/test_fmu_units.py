"""The FMU's unit definitions: each unit's SI base-unit exponents follow from its name (dimensional analysis)."""
import re

from hsv_casadi.export.fmu import UNITS

#: Derived units written out in base units (SI brochure): newton and pascal.
DERIVED = {"N": {"kg": 1, "m": 1, "s": -2}, "Pa": {"kg": 1, "m": -1, "s": -2}}


def _exponents(name: str) -> dict:
    """'m/s' -> {m: 1, s: -1}; 'rad/s2' -> {rad: 1, s: -2}; '1/s' -> {s: -1}."""
    if name in DERIVED:
        return dict(DERIVED[name])
    out: dict = {}
    for sign, part in zip((1, -1), (name.split("/") + [""])[:2]):
        for base, power in re.findall(r"([a-z]+)(\d*)", part):
            out[base] = out.get(base, 0) + sign * int(power or 1)
    return {k: v for k, v in out.items() if v}


def test_every_unit_has_the_exponents_its_name_says():
    assert set(UNITS) >= {"m", "m/s", "1/s", "Pa", "N", "rad", "rad/s", "rad/s2"}
    for name, exponents in UNITS.items():
        assert exponents == _exponents(name), name
