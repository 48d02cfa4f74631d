"""The flight-path gain scale of l1-scheduled is clipped to [1 / max_gain_scale, max_gain_scale] (ScheduleSettings:
20 by default, reached only below q_bar ~ 7 kPa at the schedule speed), and is the unclipped omega ratio inside."""
import pytest

from hsv_casadi.control.scheduled import ScheduleSettings, flight_path_schedule


def test_the_default_gain_scale_is_clipped_at_20_below_7_kpa_and_at_one_twentieth_far_above_the_envelope():
    assert ScheduleSettings().max_gain_scale == 20.0
    s = flight_path_schedule()
    V = s.settings.schedule_speed  # 4840 m/s
    for q in (10.0, 1e3, 6e3):  # Pa: the unclipped ratio is > 20 there
        assert float(s.omega_design / s.omega(V, q)) > 20.0
        assert float(s.gain_scale(V, q)) == 20.0
    for q in (7e3, 2e4, 1e5, 1e6):  # from 7 kPa up the scale is the ratio itself, not clipped
        ratio = float(s.omega_design / s.omega(V, q))
        assert 1.0 / 20.0 < ratio < 20.0
        assert float(s.gain_scale(V, q)) == pytest.approx(ratio, rel=1e-14)
    for q in (5e6, 1e8):  # q_bar ~ 1/q_bar_design far above any trim: the lower clip
        assert float(s.omega_design / s.omega(V, q)) < 1.0 / 20.0
        assert float(s.gain_scale(V, q)) == pytest.approx(1.0 / 20.0, rel=1e-15)
