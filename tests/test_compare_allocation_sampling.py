"""hsv compare-allocation checks its duration against the controller period before any work or any folder."""
from hsv_casadi.cli import main


def test_a_duration_that_is_not_whole_controller_periods_is_refused_naming_dt(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare-allocation", "--duration", "0.0015", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0] == ("hsv compare-allocation: error: dt = 0.001 s does not divide the duration "
                                        "0.0015 s into whole controller periods (1.5); valid: a dt with duration / dt"
                                        " a whole number (e.g. 0.0005 s), or another duration")
    assert not out.exists()
