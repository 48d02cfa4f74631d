"""The CLI's error boundary, exit codes and size guards (issue 13): each case of the issue pinned."""
import importlib
import json
import subprocess
import sys
import warnings

import numpy as np
import pytest

import hsv_casadi.bench.benchmark as bench
import sims.compare_allocation
import sims.scenarios
from hsv_casadi.cli import main
from hsv_casadi.core.codegen import CompilationError
from hsv_casadi.core.errors import InputRangeError
from sims.scenarios import SimulationOptions

cli_main = importlib.import_module("hsv_casadi.cli.main")  # the module; hsv_casadi.cli.main is the function


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def assert_one_error_line(err, text=""):
    lines = err.splitlines()
    assert len(lines) == 1 and ": error: " in lines[0] and "Traceback" not in err, err
    assert text in lines[0], err


@pytest.fixture
def no_heavy_work(monkeypatch):
    """Fail the test if a command starts its long computation (the guards must refuse first)."""
    def refuse(*args, **kwargs):
        raise AssertionError("the long computation started before the input was checked")
    for module, name in ((sims.scenarios, "simulate_scenario"), (importlib.import_module("trim.trim_map"), "trim_map"),
                         (sims.compare_allocation, "run_comparison"), (bench, "run_benchmark")):
        monkeypatch.setattr(module, name, refuse)


@pytest.mark.parametrize("argv, text", [
    (["trim", "--V", "4590.28", "--h", "33528", "--set", "density_scale_height=7.3152"], "q_bar = 0 Pa"),
    (["linearize", "--set", "density_scale_height=7.3152"], "density_scale_height = 7.3152 m"),
    (["trim", "--set", "mean_chord=1e308"], "mean_chord = 1e+308 m is outside its valid range (0, 1000] m"),
    (["trim", "--uncertainty", "1e300", "1", "1", "1", "1"], "eps_CL_alpha = 1e+300 is outside its valid range (0, 10]"),
    (["trim", "--set", "throttle_min=-5"], "throttle_min = -5 is outside its valid range [0, 100)"),
    (["trim", "--set", "throttle_min=3"], "throttle_min must be < throttle_max"),
    (["trim", "--V", "2000", "--h", "60000"], "needed > throttle_max = 2"),
])
def test_issue_cases_are_one_line_exit_2(capsys, argv, text):
    code, _, err = run(capsys, *argv)
    assert code == 2
    assert_one_error_line(err, text)


@pytest.mark.parametrize("argv, text", [
    (["simulate", "--dt", "1e-9", "--duration", "10"], "controller dt = 1e-09 s is outside the valid range"),
    (["simulate", "--dt", "1e-6", "--duration", "100"], "pass --allow-long"),
    (["simulate", "--substeps", "100", "--duration", "800"], "8e+07 integration steps"),
    (["simulate", "--nominal", "--corner", "3"], "not allowed with argument --nominal"),
    (["simulate", "--set", "density_scale_height=7.3152"], "q_bar = 0 Pa"),  # the initial trims come first
    (["simulate", "--seed", "-1"], "--seed = -1 is outside the valid range"),
    (["simulate", "--out", "a_file"], "exists and is not a folder"),
    (["simulate", "--out", "a_file/sub"], "is a file, not a folder"),
    (["trim-map", "--nV", "100000", "--nh", "100000"], "pass --allow-large"),
    (["trim-map", "--nV", "1"], "--nV must be >= 2"),
    (["trim-map", "--V-max", "nan"], "V must be finite"),
    (["trim-map", "--out", "a_file"], "exists and is not a folder"),
    (["compare-allocation", "--duration", "50000"], "pass --allow-long"),
    (["compare-allocation", "--out", "/proc/x"], "cannot write in /proc"),
    (["bench", "--out", "/proc/x.json"], "cannot write in /proc"),
    (["bench", "--out", "."], "is a folder, not a file"),
    (["bench", "--repeats", "1000000"], "--repeats = 1000000 is outside the valid range [1, 20]"),
    (["linearize", "--out", "/proc/x.npz"], "cannot write in /proc"),
    (["linearize", "--out", "x.txt"], "use .npz, .mat or .json"),
    # a scheduler address without --executor dask would be ignored: refused instead (one short run if not)
    (["montecarlo", "--scheduler", "tcp://127.0.0.1:8786", "--runs", "1", "--duration", "1", "--no-plots", "--out", "mc"],
     "--scheduler is only used with --executor dask"),
])
def test_guards_refuse_before_any_work(capsys, tmp_path, monkeypatch, no_heavy_work, argv, text):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a_file").write_text("mine")
    code, _, err = run(capsys, *argv)
    assert code == 2
    assert_one_error_line(err, text)
    assert (tmp_path / "a_file").read_text() == "mine" and sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


def test_linearize_checks_its_outputs_before_trimming(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(cli_main, "_trim_from_args", lambda args: pytest.fail("trimmed before checking --out"))
    code, _, err = run(capsys, "linearize", "--out", str(tmp_path / "ok.npz"), "--out", str(tmp_path / "bad.txt"))
    assert code == 2 and "bad.txt" in err and not (tmp_path / "ok.npz").exists()


def test_nominal_with_a_corner_is_refused_by_the_library_too():
    with pytest.raises(InputRangeError, match="mutually exclusive"):
        SimulationOptions(nominal=True, uncertainty_corner=3)


def test_l1_check_exit_code_carries_condition_18(capsys):
    code, out, _ = run(capsys, "l1-check", "--L-chi", "5", "--json")
    assert code == 1 and json.loads(out)["condition_18_holds"] is False
    code, out, _ = run(capsys, "l1-check", "--json")
    assert code == 0 and json.loads(out)["condition_18_holds"] is True


def test_diverged_simulation_exits_1(capsys, tmp_path):
    """An RK4 step of 1 ms cannot follow a 5000 rad/s engine: the run diverges within 20 steps."""
    code, out, err = run(capsys, "simulate", "--set", "engine_natural_frequency=5000", "--duration", "0.05",
                         "--backend", "vm", "--no-plots", "--quiet", "--out", str(tmp_path), "--json")
    assert code == 1 and json.loads(out)["runs"][0]["status"] == "diverged"
    assert "1 of 1 runs diverged (exit code 1)" in err and "Traceback" not in err


def test_ctrl_c_exits_130_with_one_line(capsys, monkeypatch):
    def interrupted(args):
        raise KeyboardInterrupt
    monkeypatch.setattr(cli_main, "cmd_trim", interrupted)
    code, _, err = run(capsys, "trim")
    assert code == 130 and err == "hsv trim: interrupted\n"


def test_unexpected_error_is_one_line_and_the_traceback_goes_to_a_file(capsys, monkeypatch, tmp_path):
    def buggy(args):
        return 1 / 0
    monkeypatch.setattr(cli_main, "cmd_trim", buggy)
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    code, _, err = run(capsys, "trim")
    assert code == 3 and len(err.splitlines()) == 1 and "internal error: ZeroDivisionError" in err
    (report,) = tmp_path.glob("hsv-traceback-*.txt")
    assert str(report) in err and "Traceback" in report.read_text() and "in buggy" in report.read_text()
    code, _, err = run(capsys, "--debug", "trim")
    assert code == 3 and "Traceback (most recent call last)" in err and "in buggy" in err


def test_multi_line_errors_are_one_line_with_the_rest_in_a_file(capsys, monkeypatch, tmp_path):
    def failing_compiler(args):
        raise CompilationError("compiling x.c failed:\nx.c:1: error: expected ';'\nx.c:2: error: again")
    monkeypatch.setattr(cli_main, "cmd_trim", failing_compiler)
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    code, _, err = run(capsys, "trim")
    assert code == 2 and len(err.splitlines()) == 1 and "compiling x.c failed:" in err
    (report,) = tmp_path.glob("hsv-error-*.txt")
    assert "x.c:2: error: again" in report.read_text()


def test_a_full_disk_while_writing_is_one_line_naming_the_file(capsys, monkeypatch, tmp_path):
    """Disk full at the I/O edge (the writer): exit 2 naming the output; the same errno raised anywhere
    else is not the user's doing (tests/test_error_classes.py)."""
    import os

    real_fdopen = os.fdopen

    class FullDisk:
        def __init__(self, f):
            self.f = f

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.f.close()

        def write(self, data):
            raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fdopen", lambda fd, *a, **k: FullDisk(real_fdopen(fd, *a, **k)))
    target = tmp_path / "mine.toml"
    code, _, err = run(capsys, "study", "init", "--from", "paper-case2", "--out", str(target))
    assert code == 2
    assert_one_error_line(err, f"--out {target}: cannot be written: No space left on device")
    assert list(tmp_path.iterdir()) == []  # neither the file nor its temporary


def test_numeric_warnings_never_reach_the_user(capsys, monkeypatch):
    def noisy(args):
        warnings.warn("casadi: a numpy function was called on a casadi value", FutureWarning)
        np.float64(1e308) * 10.0  # overflow: RuntimeWarning
        np.log(np.zeros(1))  # divide by zero
        print("result")
        return 0
    monkeypatch.setattr(cli_main, "cmd_trim", noisy)
    code, out, err = run(capsys, "trim")
    assert code == 0 and out == "result\n" and err == ""


def test_usage_errors_are_one_line(capsys):
    code, _, err = run(capsys, "trim", "--V", "fast")
    assert code == 2
    assert_one_error_line(err, "argument --V: invalid float value: 'fast'")
    assert run(capsys, "trim", "--help")[0] == 0


def test_broken_pipe_is_silent():
    """hsv linearize | head -1: the reader is gone before anything is written; no 'Broken pipe', no traceback."""
    proc = subprocess.Popen([sys.executable, "-m", "hsv_casadi.cli", "linearize"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait() in (0, 141) and err == ""


@pytest.mark.parametrize("argv", [["simulate", "--dt", "1e-6", "--duration", "100", "--allow-long"],
                                  ["trim-map", "--nV", "300", "--nh", "300", "--allow-large"],
                                  ["compare-allocation", "--duration", "50000", "--allow-long"]])
def test_override_flags_pass_the_ceiling(capsys, tmp_path, monkeypatch, argv):
    def started(*args, **kwargs):
        raise KeyboardInterrupt  # stands for "the work started": the guard let it through
    for module, name in ((sims.scenarios, "simulate_scenario"), (importlib.import_module("trim.trim_map"), "trim_map"),
                         (sims.compare_allocation, "run_comparison")):
        monkeypatch.setattr(module, name, started)
    monkeypatch.chdir(tmp_path)
    code, _, err = run(capsys, *argv)
    assert code == 130 and err.endswith("interrupted\n")


def test_cli_scenario_choices_are_the_scenario_registry():
    """The CLI lists the scenarios without importing sims (start-up time): the two lists must stay equal."""
    from hsv_casadi.cli.study_args import shipped_study_names
    from sims.scenarios import SCENARIOS
    assert shipped_study_names() == tuple(SCENARIOS)


@pytest.mark.parametrize("argv, needle", [
    (["l1-check", "--plot", "x.png"], "--plot"),
    (["l1-check", "--h-max", "50000"], "--h-max"),
    (["l1-check", "--controller", "l1-scheduled", "--L-chi", "5"], "--L-chi"),
])
def test_l1_check_refuses_flags_of_the_other_check(argv, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]
    assert not (tmp_path / "x.png").exists()
