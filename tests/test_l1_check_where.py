"""``hsv l1-check --controller l1-scheduled``: every check line says where its smallest margin is (V, h and that
trim's q_bar), so the reader can find the point on the grid."""
import re

import pytest

from hsv_casadi.control.scheduled_check import envelope_check
from hsv_casadi.core.effectiveness import dynamic_pressure
from hsv_casadi.core.params import VehicleParams


def test_each_check_line_names_the_trim_of_its_smallest_margin():
    V, h = 4590.28, 33528.0
    report = envelope_check(V_min=V, V_max=V, h_min=h, h_max=h)
    qbar_kPa = float(dynamic_pressure(V, h, VehicleParams())) / 1e3  # the model's density at 33.5 km: 132.1 kPa
    checks = [ln for ln in report["lines"] if "smallest margin" in ln and "(value" in ln]
    assert len(checks) == len(report["document"]["checks"]) > 5
    for line in checks:
        where, _, detail = line.rsplit(") at ", 1)[1].partition("; ")
        assert where == f"V = 4590 m/s, h = 33528 m, q_bar = {qbar_kPa:.1f} kPa", line
        # the closed-loop row also names its least-damped pole
        assert bool(re.fullmatch(r"pole s = \S+ 1/s", detail)) == (line.split()[1:3] == ["closed", "loop:"]), line
    last = report["lines"][-1]
    assert re.search(r"smallest margin [+-]\d\.\d{3}: .+ at V = 4590 m/s, h = 33528 m, q_bar = \d+\.\d kPa"
                     r"(; pole s = \S+ 1/s)? -> (holds|FAILS)$", last), last
    assert qbar_kPa == pytest.approx(132.1, abs=0.05)


def test_the_check_with_plot_writes_the_schedule_figure_and_says_where(tmp_path):
    path = tmp_path / "schedule.png"
    report = envelope_check(V_min=4590.28, V_max=4590.28, h_min=33528.0, h_max=33528.0, plot=path)
    assert report["document"]["figure"] == str(path) and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert report["lines"][-1] == f"wrote {path}"
