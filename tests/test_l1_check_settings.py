"""hsv l1-check's pitch condition (18) uses the study's pitch loop: its A_m (e1, e2) and k, not the paper's."""
import dataclasses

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
