"""``hsv bench``'s instruction count: the harness flies the asked number of nominal paper-case2 steps."""
import pytest

from hsv_casadi.bench.benchmark import callgrind_instructions

from .ctools import require


def test_the_counted_instructions_grow_with_the_steps_flown():
    """Twice the steps, twice the instructions (the counted region is the driver call alone, no start-up):
    measured 646141 for 200 steps and 1291144 for 400 (ratio 1.9982, 3230 per step)."""
    require("gcc", "valgrind")  # .ci/run installs both: missing, this fails, never skips
    short, long = callgrind_instructions(200), callgrind_instructions(400)
    assert short["steps"] == 200 and long["steps"] == 400
    assert long["instructions"] / short["instructions"] == pytest.approx(2.0, abs=0.02)
    assert short["instructions_per_step"] == short["instructions"] / 200
