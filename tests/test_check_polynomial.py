"""check_polynomial: 1-D finite coefficients, leading zeros dropped; anything else refused by name."""
import math

import numpy as np
import pytest

from hsv_casadi.core.errors import InputRangeError
from hsv_casadi.core.validation import check_polynomial


@pytest.mark.parametrize("p", [[[1.0, 2.0], [3.0, 4.0]], [1.0, math.nan], [math.inf], np.ones((1, 2))])
def test_a_matrix_or_non_finite_coefficients_are_refused(p):
    with pytest.raises(InputRangeError, match=r"^D_den must be a 1-D array of finite polynomial coefficients$"):
        check_polynomial("D_den", p)


def test_leading_zeros_are_dropped_and_the_zero_polynomial_refused():
    np.testing.assert_array_equal(check_polynomial("F_num", [0.0, 0.0, 2.0, 5.0]), [2.0, 5.0])
    np.testing.assert_array_equal(check_polynomial("F_num", 3), [3.0])
    with pytest.raises(InputRangeError, match=r"^F_num is the zero polynomial$"):
        check_polynomial("F_num", [0.0, 0.0])
