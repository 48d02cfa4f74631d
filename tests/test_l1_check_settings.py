"""hsv l1-check's pitch condition (18) uses the study's pitch loop: its A_m (e1, e2) and k, not the paper's."""
import dataclasses

import numpy as np
import pytest

from hsv_casadi.control.controller import ControllerSettings
from hsv_casadi.control.design import E1_THETA, E2_THETA, K_THETA, pitch_reference_model
from hsv_casadi.control.l1_check import l1_condition, pitch_loop_check


@pytest.mark.parametrize("e1,e2,k", [(-2.0, E2_THETA, K_THETA), (E1_THETA, -2.5, K_THETA), (E1_THETA, E2_THETA, 4.0)])
def test_the_check_reads_e1_e2_and_k_of_the_settings(e1, e2, k):
    base = ControllerSettings()
    A_m, _, _ = pitch_reference_model(e1, e2)
    pitch = dataclasses.replace(base.pitch, A_m=tuple(tuple(float(v) for v in row) for row in A_m), feedback_gain=k)
    doc = pitch_loop_check(settings=dataclasses.replace(base, pitch=pitch))["document"]
    expected = l1_condition(max(abs(b) for b in pitch.bounds.chi), e1=e1, e2=e2, k=k)
    assert doc["G_theta_L1_norm"] == expected.g_norm
    assert doc["G_theta_L1_norm"] != pitch_loop_check()["document"]["G_theta_L1_norm"]  # the change shows


@pytest.mark.parametrize("h_min, h_max", [(50000.0, 40000.0), (40000.0, 40000.0), (-1.0, 40000.0)])
def test_a_schedule_grid_altitude_range_that_is_empty_or_below_ground_is_refused(h_min, h_max):
    from hsv_casadi.control.scheduled import ScheduleSettings
    from hsv_casadi.core.errors import InputRangeError

    with pytest.raises(InputRangeError, match=r"^ScheduleSettings needs 0 <= h_min < h_max, got \["):
        ScheduleSettings(h_min=h_min, h_max=h_max)
    assert ScheduleSettings(h_min=0.0, h_max=h_max if h_max > 0 else 1.0).h_min == 0.0  # the closed end is valid


def test_without_the_gain_schedule_the_check_uses_the_design_k_gamma_everywhere():
    """gain_schedule = false: k_gamma is 12 x gain_factor at every trim, so the flight-path (18) rows equal the
    scheduled design's at the paper's trim (gain scale 1 there, to the spline's fit) and differ away from it."""
    from hsv_casadi.control.scheduled import ScheduleSettings
    from hsv_casadi.control.scheduled_check import scheduled_check

    def condition_18(gain_schedule, V, h):
        rows = scheduled_check(schedule=ScheduleSettings(gain_schedule=gain_schedule), speeds=[V], altitudes=[h])
        return np.array([r.value for r in rows if r.name.startswith("flight path (18)")])

    at_design = condition_18(False, 4590.28, 33528.0)
    assert at_design.size == 2
    np.testing.assert_allclose(at_design, condition_18(True, 4590.28, 33528.0), rtol=1e-3)
    assert not np.allclose(condition_18(False, 5090.0, 45000.0), condition_18(True, 5090.0, 45000.0), rtol=0.05)
