import json
import subprocess
import sys

import numpy as np
import pytest

from hsv_casadi.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_trim_json_has_the_documented_keys(capsys):
    code, out, _ = run(capsys, "trim", "--V", "4590.28", "--h", "33528", "--json")
    d = json.loads(out)
    assert code == 0
    for k in ("alpha", "beta", "delta_e", "phi", "theta", "dynamic_pressure", "thrust", "residual"):
        assert isinstance(d[k], float)
    assert d["alpha"] == pytest.approx(0.03123, abs=1e-5) and d["residual"] <= 1e-9


def test_trim_table_is_readable(capsys):
    code, out, _ = run(capsys, "trim", "--kappa", "0.5", "--gamma-deg", "1")
    assert code == 0 and "alpha" in out and "deg" in out and "kappa = 0.5" in out


def test_trim_table_values_start_in_one_column_and_equal_the_json(capsys):
    """The names padded to the longest one: every value starts two columns after it; alpha, beta as --json."""
    _, out, _ = run(capsys, "trim", "--kappa", "0.5", "--gamma-deg", "1")
    rows = [ln[2:] for ln in out.splitlines()[1:]]
    names = [r.split("  ")[0] for r in rows]
    column = max(map(len, names)) + 2
    # a value starts at the column (a positive number after its sign space, one later)
    assert all(r[:column].rstrip() == n and r[column:column + 2].strip() for r, n in zip(rows, names))
    values = {n: r[column:].split()[0] for r, n in zip(rows, names)}
    _, js, _ = run(capsys, "trim", "--kappa", "0.5", "--gamma-deg", "1", "--json")
    d = json.loads(js)
    assert float(values["alpha"]) == pytest.approx(d["alpha"], rel=1e-6)
    assert float(values["beta (throttle)"]) == pytest.approx(d["beta"], rel=1e-5)


def test_fixed_nozzle_flag(capsys):
    code, out, _ = run(capsys, "trim", "--fix-nozzle", "0.01", "--json")
    assert code == 0 and json.loads(out)["phi"] == 0.01


def test_set_overrides_a_parameter(capsys):
    _, base, _ = run(capsys, "trim", "--kappa", "1", "--json")
    _, changed, _ = run(capsys, "trim", "--kappa", "1", "--set", "nozzle_arm=20", "--json")
    assert json.loads(changed)["phi"] < json.loads(base)["phi"] < 0  # shorter arm, larger deflection


@pytest.mark.parametrize("argv, text", [
    (["trim", "--h", "-5"], "h = -5 m is outside the valid range"),
    (["trim", "--set", "wingspan=3"], "valid names: mass, pitch_inertia"),
    (["trim", "--set", "nozzle_arm"], "NAME=VALUE"),
    (["trim", "--kappa", "2"], "kappa = 2 is outside the valid range [0, 1]"),
    (["trim", "--V", "2000", "--h", "45000"], "outside the range of the C_T fit"),
    (["linearize", "--out", "x.txt"], "use .npz, .mat or .json"),
])
def test_errors_are_one_line_and_exit_2(capsys, tmp_path, monkeypatch, argv, text):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, *argv)
    assert code == 2 and text in err and err.count("\n") == 1 and "Traceback" not in err


def test_linearize_json_and_files(capsys, tmp_path):
    code, out, _ = run(capsys, "linearize", "--json", "--out", str(tmp_path / "l.npz"), "--out", str(tmp_path / "l.mat"))
    d = json.loads(out)
    assert code == 0
    for k in ("A", "B", "C", "D", "state_names", "input_names", "output_names", "eigenvalues", "modes"):
        assert k in d
    assert np.array(d["A"]).shape == (7, 7) and all(len(e) == 2 for e in d["eigenvalues"])
    assert max(e[0] for e in d["eigenvalues"]) == pytest.approx(0.7148813, rel=1e-6)  # measured 0.71488129277 (was abs 0.01)
    assert (tmp_path / "l.npz").exists() and (tmp_path / "l.mat").exists()


def test_linearize_table_lists_modes(capsys):
    code, out, _ = run(capsys, "linearize")
    assert code == 0 and "short_period" in out and "phugoid" in out and "engine" in out
    # each matrix one row per line, 4 digits after the point in e-notation (the A matrix mixes 1e-20 and 4.6e3),
    # and printing it leaves NumPy's own print options as they were
    import re

    import numpy as np

    lines = out.splitlines()
    start = lines.index("A (rows V, h, alpha, gamma, q, beta, beta_dot; columns V, h, alpha, gamma, q, beta, beta_dot):")
    rows = lines[start + 1:start + 8]
    assert rows[0].startswith("[[") and rows[-1].endswith("]]") and all(r.count("e") == 7 for r in rows)
    assert all(re.fullmatch(r"[-+]?\d\.\d{4}e[-+]\d\d", n) for r in rows for n in r.strip("[] ").split())
    assert np.get_printoptions()["precision"] == 8 and np.get_printoptions()["linewidth"] == 75


def test_trim_map_writes_plot_and_data(capsys, tmp_path):
    code, out, _ = run(capsys, "trim-map", "--out", str(tmp_path), "--nV", "4", "--nh", "3", "--quiet", "--json")
    d = json.loads(out)
    assert code == 0 and d["points"] == 12
    assert sum(d["status_counts"].values()) == 12
    for name in ("trim_map.png", "trim_map.npz", "trim_map.json"):
        assert (tmp_path / name).stat().st_size > 0
    saved = json.loads((tmp_path / "trim_map.json").read_text())
    assert len(saved["failures"]) == 12 - d["status_counts"]["trimmed"]


def test_console_script_entry_point():
    res = subprocess.run([sys.executable, "-m", "hsv_casadi.cli", "trim", "--json"], capture_output=True, text=True)
    assert res.returncode == 0 and json.loads(res.stdout)["beta"] == pytest.approx(0.1762, abs=1e-4)
