"""``hsv margins`` (issue 22): the table, --json, the exit codes and one-line errors."""
import json

import pytest

pytest.importorskip("control")

from hsv_casadi.cli.main import main  # noqa: E402
from hsv_casadi.cli.margins import BREAK_POINT_NAMES, LOOP_NAMES  # noqa: E402
from hsv_casadi.control.loop_analysis import BREAK_POINTS, LOOPS  # noqa: E402


def test_choices_written_out_are_the_loop_registry():
    assert LOOP_NAMES == tuple(LOOPS) and set(BREAK_POINT_NAMES) == set(BREAK_POINTS)


def test_baseline_pitch_loop_table_and_json(capsys):
    assert main(["margins", "--controller", "baseline", "--loop", "pitch"]) == 0
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if line.strip().startswith("pitch"))
    # GM 0.318 = -9.93 dB, PM 60.0 deg (control/pitch_margins.py's loop, sampled)
    assert row.split()[:4] == ["pitch", "delta_e", "-9.93", "59.98"]
    assert main(["margins", "--controller", "baseline", "--break-at", "delta_e", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [lp["loop"] for lp in doc["loops"]] == ["elevator", "pitch"]
    pitch = doc["loops"][1]["margins"]
    assert pitch["gain_margin"] == pytest.approx(0.318, abs=1e-3) and pitch["phase_margin_deg"] == pytest.approx(60.0, abs=0.05)
    assert pitch["delay_periods"] == 479 and pitch["delay_periods_checked"]


def test_an_unstable_loop_exits_1_and_says_so(capsys):
    assert main(["margins", "--controller", "l1", "--loop", "pitch"]) == 1
    out = capsys.readouterr().out
    assert "unstable" in out and "closed loop unstable: pole" in out


@pytest.mark.parametrize("argv,message", [
    (["--loop", "pich"], "--loop 'pich' is not valid (did you mean 'pitch'?); valid: elevator, nozzle"),
    (["--break-at", "delta"], "--break-at 'delta' is not valid (did you mean 'delta_e'?); valid: beta_c, delta_e"),
    (["--V", "100"], "V = 100 m/s"),
])
def test_bad_input_is_one_line_exit_2(capsys, argv, message):
    assert main(["margins", "--controller", "l1", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_out_writes_the_document_and_the_figures(tmp_path, capsys):
    out = tmp_path / "m"
    assert main(["margins", "--controller", "baseline", "--loop", "pitch", "--out", str(out)]) == 0
    text = (out / "margins.json").read_text()
    doc = json.loads(text)
    assert doc["loops"][0]["margins"]["gain_margin"] == pytest.approx(0.318, abs=1e-3)
    # written for reading and diffing like margins_grid.json: one key per line, indented one space per level
    assert text == json.dumps(doc, indent=1) and text.startswith('{\n "controller": "baseline",\n')
    for name in ("bode.png", "nichols.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"wrote {out / 'bode.png'}" in capsys.readouterr().out


@pytest.mark.parametrize("flags, design", [(["--design-V", "4590.28"], {"V": 4590.28, "h": 33528.0}),
                                           (["--design-h", "30000"], {"V": 4800.0, "h": 30000.0})])
def test_either_design_flag_alone_designs_the_baseline_there_the_other_from_the_analysed_point(capsys, flags, design):
    """--design-V or --design-h alone moves the design trim (the other coordinate is --V / --h), and the loop
    then differs from the baseline designed at the analysed point."""
    import json

    from hsv_casadi.cli import main

    base = ["margins", "--controller", "baseline", "--V", "4800", "--loop", "pitch", "--json"]
    assert main(base) == 0
    own = json.loads(capsys.readouterr().out)
    assert main(base + flags) == 0
    moved = json.loads(capsys.readouterr().out)
    assert own["design"] is None and moved["design"] == pytest.approx(design)
    assert moved["loops"][0]["margins"]["gain_margin_db"] != pytest.approx(own["loops"][0]["margins"]["gain_margin_db"], rel=1e-6)
