"""A dt that does not divide the run's duration is refused with a round period that does: the largest round
value not above dt that divides both the duration and the log interval."""
import pytest

from hsv_casadi.core.validation import SamplingError, check_sampling


@pytest.mark.parametrize("dt, log_interval, suggested", [
    (0.003, 0.03, "0.0025"),   # 0.0025 divides 10 s and 0.03 s; 0.004 and 0.005 are above dt
    (0.0045, 0.045, "0.0025"),  # 0.004 does not divide 0.045 s (11.25)
    (0.0011, 0.011, "0.001"),
])
def test_the_suggested_period_is_the_largest_round_one_below_dt_that_divides_the_run(dt, log_interval, suggested):
    with pytest.raises(SamplingError) as err:
        check_sampling(10.0, dt, log_interval)
    assert str(err.value).endswith(f"a whole number (e.g. {suggested} s), or another duration")
    s = float(suggested)
    assert round(10.0 / s) * s == pytest.approx(10.0) and round(log_interval / s) * s == pytest.approx(log_interval)
