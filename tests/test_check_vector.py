"""check_vector gives a float vector of any real sequence (ints, Fractions, NumPy integers), so that the
gains computed from it (feedforward_gain's k_g) are the same as from the floats."""
from fractions import Fraction

import numpy as np
import pytest

from hsv_casadi.core.errors import InputRangeError
from hsv_casadi.core.lti import feedforward_gain
from hsv_casadi.core.validation import check_vector


def test_any_real_sequence_becomes_a_float_vector():
    for v in ([1, 2, 3], np.array([1, 2, 3], dtype=np.int16), [Fraction(1), Fraction(2), 3], ((1,), (2,), (3,))):
        a = check_vector("b", v, 3)
        assert a.dtype == np.float64 and a.shape == (3,)
        np.testing.assert_array_equal(a, [1.0, 2.0, 3.0])
    third = check_vector("c", [Fraction(1, 3)], 1)
    assert third.dtype == np.float64 and third[0] == 1 / 3


def test_the_feedforward_gain_of_fractions_equals_that_of_the_floats():
    A = [[0.0, 1.0], [-1.3, -1.8]]
    exact = feedforward_gain(A, [0.0, 1.0], [1.0, 0.0])
    assert exact == pytest.approx(1.3, rel=1e-15)  # -1/(c^T A^-1 b) = -e1 for the pitch reference model
    assert feedforward_gain(A, [Fraction(0), Fraction(1)], [Fraction(1), 0]) == exact


def test_a_wrong_length_or_a_non_finite_entry_is_refused_by_name():
    with pytest.raises(InputRangeError, match="^b must have 3 entries, got 2$"):
        check_vector("b", [1.0, 2.0], 3)
    with pytest.raises(InputRangeError, match="^c has non-finite entries$"):
        check_vector("c", [1.0, float("nan")], 2)
