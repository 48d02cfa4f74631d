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


def test_skipped_corner_rows_are_counted_and_said_apart_from_the_checks(monkeypatch):
    """A corner without a level trim and a corner trim where the controller has no rest state are not checks:
    the summary counts them, one line says each, and neither moves the smallest margin."""
    import math

    import hsv_casadi.control.scheduled_check as sc

    rows = [sc.CheckRow("pitch (18): ||G_theta|| L_chi", 4600.0, 30000.0, 2e5, 0.28, "< 1", 0.72),
            sc.CheckRow(sc.UNTRIMMED_CORNER, 5200.0, 50000.0, 2e4, math.nan, "-", math.inf, 9),
            sc.CheckRow(sc.UNREPRESENTED_CLOSED_LOOP, 4600.0, 30000.0, 2e5, math.nan, "-", math.inf, 3, "no rest"),
            sc.CheckRow(sc.UNREPRESENTED_CLOSED_LOOP, 4800.0, 30000.0, 2.2e5, math.nan, "-", math.inf, 5, "no rest")]
    monkeypatch.setattr(sc, "scheduled_check", lambda *a, **k: rows)
    out = sc.envelope_check(corners=True)
    doc = out["document"]
    assert doc["untrimmable_corners"] == 1 and doc["closed_loop_without_rest"] == 2 and out["passed"]
    assert doc["smallest_margin"] == 0.72 and list(doc["checks"]) == ["pitch (18): ||G_theta|| L_chi"]
    said = [line for line in out["lines"] if line.startswith(("  skipped:", "  not checked:"))]
    assert len(said) == 2
    assert said[0].startswith("  skipped: 1 corner trims without a level trim")
    assert said[1].startswith("  not checked: the closed loop at 2 corner trims, where the controller has no rest state")


def test_a_corner_trim_without_a_rest_state_is_recorded_as_skipped_with_its_corner(monkeypatch):
    """Where the controller has no rest state at a Table 1 corner's trim, the closed-loop row is a skipped row
    that names the corner (its place in the summary and the JSON), not a failure."""
    import math
    from types import SimpleNamespace

    import hsv_casadi.control.scheduled_check as sc

    monkeypatch.setattr(sc, "closed_loop", lambda *a, **k: SimpleNamespace(status=f"{sc.NO_REST_STATE} (residual 1)"))
    rows = sc.scheduled_check(speeds=[4590.28], altitudes=[33528.0], corners=True)
    skipped = [r for r in rows if r.name == sc.UNREPRESENTED_CLOSED_LOOP]
    trimmed_corners = {r.corner for r in rows if r.corner is not None and r.name.startswith("velocity omega")}
    assert len(trimmed_corners) == 32 and sorted(r.corner for r in skipped) == sorted(trimmed_corners)
    assert all(r.margin == math.inf and r.detail.startswith(sc.NO_REST_STATE) for r in skipped)
    nominal = [r for r in rows if r.corner is None and r.name.startswith("closed loop")]
    assert nominal and all(r.margin == -math.inf for r in nominal)  # at the nominal trim it is a failure
