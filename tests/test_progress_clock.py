"""The progress bar's clock: m:ss below an hour, h:mm:ss from one hour on (rounded to the second)."""
import pytest

from hsv_casadi.core.progress import _clock


@pytest.mark.parametrize("seconds,text", [(0.0, "0:00"), (59.4, "0:59"), (59.6, "1:00"), (3599.0, "59:59"),
                                          (3599.6, "1:00:00"), (3600.0, "1:00:00"), (3661.0, "1:01:01"),
                                          (86399.0, "23:59:59"), (90061.0, "25:01:01")])
def test_the_clock_reads_minutes_then_hours(seconds, text):
    s = round(seconds)  # the oracle: the same reading by divmod
    h, rest = divmod(s, 3600)
    expected = f"{h}:{rest // 60:02d}:{rest % 60:02d}" if h else f"{rest // 60}:{rest % 60:02d}"
    assert _clock(seconds) == expected == text
