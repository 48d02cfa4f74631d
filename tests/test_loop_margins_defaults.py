"""``loop_margins(A, B, C)`` without ``D``: the loop is strictly proper (D = 0, the signature's default), checked
against the closed-form margins of L(s) = 1 / (s (s + 1))."""
import math

import numpy as np
import pytest

from hsv_casadi.control.loop_margins import loop_margins


def test_a_loop_given_without_d_is_strictly_proper_and_has_the_closed_form_margins_of_one_over_s_s_plus_1():
    # L(s) = 1 / (s (s + 1)) in controllable form; D left out.
    A, B, C = np.array([[0.0, 1.0], [0.0, -1.0]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])
    m = loop_margins(A, B, C)
    # |L(jw)| = 1 at w^2 (w^2 + 1) = 1: w^2 = (sqrt 5 - 1) / 2; arg L = -pi/2 - atan w there, never -pi (no GM).
    w_gc = math.sqrt((math.sqrt(5.0) - 1.0) / 2.0)
    pm = math.pi / 2 - math.atan(w_gc)
    assert m.closed_loop_stable and m.open_loop_unstable_poles == 0
    assert m.gain_crossover == pytest.approx(w_gc, rel=1e-9)
    assert m.phase_margin == pytest.approx(pm, rel=1e-9)
    assert m.delay_margin == pytest.approx(pm / w_gc, rel=1e-9)
    assert m.gain_margin == math.inf and math.isnan(m.phase_crossover)
    # |S - 1/2|^2 = (x^2 + 3x + 1) / (4 (x^2 - x + 1)), x = w^2: its maximum 5/4 at x = 1, so alpha = 2 / sqrt 5.
    assert m.disk_margin == pytest.approx(2.0 / math.sqrt(5.0), rel=1e-9)
    assert m.dt is None and m.delay_periods is None


def test_gain_margin_in_db_over_its_whole_domain():
    """20 log10 GM for GM in (0, inf]; GM = 0 (|L| unbounded at the phase crossover) has no dB value: NaN, not an
    error."""
    import dataclasses

    m = loop_margins(np.array([[0.0, 1.0], [0.0, -1.0]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]))
    assert m.gain_margin_db == math.inf
    assert dataclasses.replace(m, gain_margin=0.5).gain_margin_db == pytest.approx(-6.020599913279624, rel=1e-15)
    assert dataclasses.replace(m, gain_margin=10.0).gain_margin_db == 20.0
    assert math.isnan(dataclasses.replace(m, gain_margin=0.0).gain_margin_db)
    assert math.isnan(dataclasses.replace(m, gain_margin=0.0).to_dict()["gain_margin_db"])
