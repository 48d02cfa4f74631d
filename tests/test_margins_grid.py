"""``hsv margins --grid``: the margins over the V-h grid, its masks, outputs and one-line errors."""
import json

import numpy as np
import pytest

pytest.importorskip("control")

from hsv_casadi.cli.main import main  # noqa: E402
from hsv_casadi.control.envelope_grid import MAX_ENVELOPE_POINTS, grid_axes  # noqa: E402
from hsv_casadi.control.scheduled_check import CHECK_ALTITUDES, CHECK_SPEEDS  # noqa: E402
from hsv_casadi.core.params import NOMINAL_ALTITUDE, NOMINAL_SPEED  # noqa: E402

#: Two points of one speed column: 34 km trims, 60 km is above the throttle ceiling at 4750 m/s.
_COLUMN = ["--V-min", "4750", "--V-max", "4750", "--h-min", "34000", "--h-max", "36000"]


def _grid_json(capsys, argv) -> tuple:
    code = main(["margins", "--grid", *argv, "--json"])
    return code, json.loads(capsys.readouterr().out)


def test_a_grid_point_equals_the_single_point_margins(capsys):
    """The oracle: each grid point (two forked workers) is `hsv margins` at that V, h."""
    loops = ["--loop", "elevator", "--loop", "throttle", "--loop", "flight_path"]
    code, grid = _grid_json(capsys, ["--controller", "l1", *loops, *_COLUMN, "--workers", "2"])
    assert code == 0 and grid["workers"] == 2 and grid["trimmed_points"] == 2
    for point in grid["points"]:
        assert main(["margins", "--controller", "l1", *loops, "--V", f"{point['V']:g}", "--h", f"{point['h']:g}",
                     "--json"]) == 0
        single = {lp["loop"]: lp for lp in json.loads(capsys.readouterr().out)["loops"]}
        assert set(point["loops"]) == set(single)
        for name, row in point["loops"].items():
            assert row["status"] == single[name]["status"] == "ok"
            m = single[name]["margins"]
            for q in ("gain_margin_db", "phase_margin_deg", "disk_margin", "gain_crossover", "delay_margin",
                      "delay_periods", "delay_periods_checked"):
                # the same function on the same trim: equal to round-off
                assert row[q] == (None if m[q] is None else pytest.approx(m[q], rel=1e-12, nan_ok=True)), \
                    (point["V"], point["h"], name, q)


def test_untrimmable_points_are_masked_and_an_unstable_loop_exits_1(tmp_path, capsys):
    out = tmp_path / "g"
    # 4750 m/s: 42 km trims (l1's pitch loop unstable closed there), at 44 and 46 km the velocity
    # estimate's projection is active at the trim, at 48 km there is no trim (the throttle ceiling)
    argv = ["margins", "--grid", "--controller", "l1", "--loop", "pitch", "--loop", "elevator", "--V-min", "4750",
            "--V-max", "4750", "--h-min", "42000", "--h-max", "48000", "--workers", "1", "--out", str(out)]
    assert main(argv) == 1
    text = capsys.readouterr().out
    assert "pitch (delta_e): ok at 0, unstable at 1, not representable at 2" in text
    assert "3 of 4 points trimmed" in text
    doc = json.loads((out / "margins_grid.json").read_text())
    by_h = {p["h"]: p for p in doc["points"]}
    assert by_h[48000.0]["trim"] != "trimmed" and "loops" not in by_h[48000.0]
    assert "throttle" in by_h[48000.0]["trim"]
    pitch = dict(by_h[42000.0]["loops"]["pitch"])
    assert pitch.pop("notes")[0].startswith("closed loop unstable: pole z = ")
    assert pitch == {"status": "unstable", **dict.fromkeys(
        ("gain_margin_db", "phase_margin_deg", "disk_margin", "gain_crossover", "delay_margin", "delay_periods",
         "delay_periods_checked"))}
    assert by_h[42000.0]["loops"]["elevator"]["status"] == "ok"
    assert by_h[44000.0]["loops"]["elevator"]["status"].startswith("not representable")
    rows = (out / "margins_grid.csv").read_text().splitlines()
    assert rows[0].startswith("V_mps,h_m,loop,break_at,status")
    no_trim = [r for r in rows if r.startswith("4750,48000,")]
    assert len(no_trim) == 1 and no_trim[0].split(",")[4].startswith("no trim: throttle")
    assert len(rows) == 1 + 3 * 2 + 1  # header, 3 trims x 2 loops, one untrimmable point
    assert (out / "margins_grid.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"wrote {out / 'margins_grid.png'}" in text


def test_json_equals_the_written_document(tmp_path, capsys):
    out = tmp_path / "g"
    argv = ["--controller", "baseline", "--loop", "pitch", "--V-min", "4500", "--V-max", "4750", "--h-min", "34000",
            "--h-max", "34000", "--workers", "1"]
    code, printed = _grid_json(capsys, [*argv, "--out", str(out)])
    text = (out / "margins_grid.json").read_text()
    written = json.loads(text)
    assert code == 0 and printed == written
    assert text == json.dumps(written, indent=1)  # for reading and diffing, like margins.json: one space per level
    assert written["V"] == [4500.0, 4750.0] and written["h"] == [34000.0]
    # the baseline's fixed gains are designed at the nominal trim wherever it flies
    assert written["design"] == {"V": pytest.approx(4590.28, abs=0.01), "h": pytest.approx(33528.0)}
    assert [p["loops"]["pitch"]["status"] for p in written["points"]] == ["ok", "ok"]
    assert main(["margins", "--controller", "baseline", "--loop", "pitch", "--V", "4500", "--h", "34000",
                 "--design-V", repr(NOMINAL_SPEED), "--design-h", repr(NOMINAL_ALTITUDE), "--json"]) == 0
    single = json.loads(capsys.readouterr().out)["loops"][0]["margins"]
    assert written["points"][0]["loops"]["pitch"]["phase_margin_deg"] == pytest.approx(single["phase_margin_deg"],
                                                                                        rel=1e-12)


def test_the_default_grid_is_the_l1_check_grid():
    speeds, altitudes = grid_axes()
    assert tuple(speeds) == CHECK_SPEEDS and tuple(altitudes) == CHECK_ALTITUDES
    assert speeds.size * altitudes.size == 68 <= MAX_ENVELOPE_POINTS


def test_a_grid_point_keeps_the_single_points_notes(capsys):
    """An unstable-closed loop keeps its pole and time to double in the grid's JSON, as `hsv margins` prints it."""
    code, grid = _grid_json(capsys, ["--controller", "l1", "--loop", "pitch", *_COLUMN])
    assert code == 1  # unstable closed at a trimmed point
    for point in grid["points"]:
        assert main(["margins", "--controller", "l1", "--loop", "pitch", "--V", f"{point['V']:g}", "--h",
                     f"{point['h']:g}", "--json"]) == 1
        (single,) = json.loads(capsys.readouterr().out)["loops"]
        assert point["loops"]["pitch"]["status"] == single["status"] == "unstable"
        assert point["loops"]["pitch"]["notes"] == single["notes"]
        assert single["notes"][0].startswith("closed loop unstable: pole z = ")


@pytest.mark.parametrize("argv,message", [
    (["--grid", "--V-min", "1000", "--V-max", "10000", "--h-min", "2000", "--h-max", "100000"],
     f"a grid of 37 x 50 = 1850 points (steps 250 m/s, 2000 m) is above the limit of {MAX_ENVELOPE_POINTS}"),
    (["--grid", "--V-min", "5000", "--V-max", "4500"], "--V-min/--V-max: need 0 < min <= max, got [5000, 4500]"),
    (["--grid", "--h-max", "200000"], "--h-max"),
    (["--V-min", "4600"], "--V-min: grid flags, given without --grid"),
    (["--workers", "2"], "--workers: grid flags, given without --grid"),
    (["--grid", "--V", "4600"], "--V: one trim's flags; --grid spans --V-min/--V-max/--h-min/--h-max"),
    (["--grid", "--workers", "0"], "workers"),
    (["--grid", "--h-min", "90000", "--h-max", "92000"], "--grid: no level trim on the grid (V 4500-5250 m/s, h "
     "90000-92000 m)"),
])
def test_bad_grid_input_is_one_line_exit_2(capsys, argv, message):
    assert main(["margins", "--controller", "l1", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_grid_status_arrays_have_the_grid_shape():
    from hsv_casadi.control.margin_grid import margins_grid  # noqa: PLC0415

    grid = margins_grid("l1", [4750.0], [46000.0, 48000.0], ("flight_path",))
    assert grid.trim_status.shape == (2, 1) and grid.trim_status[1, 0] != "trimmed"
    assert grid.status["flight_path"][0, 0].startswith("not representable")
    assert grid.status["flight_path"][1, 0] == "" and np.isnan(grid.values["flight_path"]["delay_margin"][1, 0])


def test_a_span_names_the_smallest_finite_value_and_where_it_lies():
    """``min..max (min at V, h)`` over the finite values: the location is the finite minimum's, wherever the
    non-finite points (untrimmable: NaN; a loop with no crossover: inf) lie."""
    from types import SimpleNamespace

    from hsv_casadi.cli.margins_grid import _span

    grid = SimpleNamespace(V=np.array([4500.0, 4750.0, 5000.0]), h=np.array([30e3, 32e3]))
    a = np.array([[np.nan, 3.0, np.inf], [2.5, 1.25, 7.0]])  # rows: h, columns: V
    assert _span(a, grid, ".3g") == "1.25..7+inf (min at 4750 m/s, 32 km)"
    assert _span(np.array([[np.inf, np.nan]]), SimpleNamespace(V=grid.V[:2], h=grid.h[:1]), ".3g") == "inf"
    assert _span(np.full((1, 2), np.nan), SimpleNamespace(V=grid.V[:2], h=grid.h[:1]), ".3g") == "-"


def test_one_worker_or_one_point_is_computed_in_this_process(monkeypatch):
    """workers = 1 (the default, and where fork is not wanted) or a single point: no process is forked."""
    import hsv_casadi.control.margin_grid as mg

    def no_fork(*args, **kwargs):
        raise AssertionError("forked although one worker or one point was asked for")

    monkeypatch.setattr(mg, "_forked", no_fork)
    for speeds, workers in (([4590.28, 4700.0], 1), ([4590.28], 2)):
        grid = mg.margins_grid("l1", speeds, [33528.0], ("elevator",), workers=workers)
        assert grid.V.size == len(speeds)


def test_a_studys_controller_settings_reach_the_grid(tmp_path, capsys):
    """``--grid --study`` with the study's ``[controller] dt = 0.002``: the grid's loop is the 2-ms controller's, equal
    to ``hsv margins --study`` at that point (which reports dt = 0.002), and its delay margin in whole periods counts
    2-ms periods (ceil(delay / dt) - 1), not the default 1-ms ones."""
    import math

    study = tmp_path / "s.toml"
    study.write_text("[controller]\ndt = 0.002\n")
    flags = ["--study", str(study), "--controller", "l1", "--loop", "elevator"]
    code, grid = _grid_json(capsys, [*flags, "--V-min", "4750", "--V-max", "4750", "--h-min", "34000", "--h-max",
                                     "34000", "--workers", "1"])
    assert code == 0 and grid["trimmed_points"] == 1
    row = grid["points"][0]["loops"]["elevator"]
    assert main(["margins", *flags, "--V", "4750", "--h", "34000", "--json"]) == 0
    single = json.loads(capsys.readouterr().out)["loops"][0]
    assert single["dt"] == 0.002
    for q in ("gain_margin_db", "phase_margin_deg", "disk_margin", "delay_margin", "delay_periods"):
        assert row[q] == pytest.approx(single["margins"][q], rel=1e-12), q
    assert row["delay_periods"] == math.ceil(row["delay_margin"] / 0.002) - 1
