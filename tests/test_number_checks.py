"""A value that is not a real number is refused by name before anything converts it.

``float("3")``, ``float(True)`` and ``float(np.float64(3))`` all succeed, so without the type check a
string or a flag would pass as a design number; ``float(1j)`` and ``float(None)`` raise a foreign
TypeError (exit 3 at the command line instead of an input error).
"""
import numpy as np
import pytest

from hsv_casadi.control.design import C_filter, D_theta
from hsv_casadi.core.errors import InputRangeError
from hsv_casadi.core.validation import check_finite_number, check_positive


@pytest.mark.parametrize("value", ["3", True, np.bool_(True), 1j, None, [3.0], b"3"])
def test_non_real_values_are_refused_by_name(value):
    with pytest.raises(InputRangeError, match=r"^gain_k must be a real number, got "):
        check_finite_number("gain_k", value)
    with pytest.raises(InputRangeError, match=r"^gain_k must be a real number"):
        check_positive("gain_k", value)
    with pytest.raises(InputRangeError, match=r"^k must be a real number"):
        C_filter(value, *D_theta(20.0))


@pytest.mark.parametrize("value, expected", [(3, 3.0), (2.5, 2.5), (np.float32(0.5), 0.5), (np.int64(7), 7.0)])
def test_real_numbers_of_every_kind_pass_as_floats(value, expected):
    x = check_finite_number("gain_k", value)
    assert type(x) is float and x == expected


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -np.inf])
def test_non_finite_reals_are_refused_as_such(value):
    with pytest.raises(InputRangeError, match=r"^gain_k must be finite"):
        check_finite_number("gain_k", value)
