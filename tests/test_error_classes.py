"""Errors are classified where they are raised, not by their Python type at the boundary.

Exit 2 ("bad input or environment", one line) is given only to the project's own error types, raised
by the validators and at the I/O edge with a message naming the value or the path.  Any other
exception inside a command -- a ``ValueError`` from deep in a library, an ``OSError`` after the work,
a broken worker pool, ``MemoryError`` -- is exit 3 with the traceback kept, so a bug is never reported
as the user's fault.  And the run's sampling: a ``dt`` that would silently shorten the run or
stretch the log is refused.
"""
import dataclasses
import importlib
from concurrent.futures import Future
from concurrent.futures.process import BrokenProcessPool

import numpy as np
import pytest

import sims.scenarios
from hsv_casadi.cli import main
from hsv_casadi.control.controller import ControllerSettings
from hsv_casadi.core.errors import (HsvError, InputRangeError, OutputLocationError, TrimInfeasibleError,
                                    UnknownNameError)
from hsv_casadi.core.output_folder import OutputTargetError, write_error
from hsv_casadi.core.tables import StudyFileError
from hsv_casadi.core.validation import check_log_interval, check_sampling
from sims.campaign import CampaignError, WorkerLostError
from sims.campaign.executors import _result
from sims.driver import DriverError
from sims.scenarios import SCENARIOS, SimulationOptions, simulate_scenario

cli_main = importlib.import_module("hsv_casadi.cli.main")


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


FOREIGN = [ValueError("could not broadcast input array from shape (3,) into shape (4,)"),
           KeyError("p5"), OSError(28, "No space left on device"), FileNotFoundError(2, "No such file", "/x/y"),
           MemoryError(), UnicodeEncodeError("ascii", "\u03b3", 0, 1, "ordinal not in range(128)"),
           BrokenProcessPool("A process in the process pool was terminated abruptly"), RuntimeError("symbolic")]


@pytest.mark.parametrize("exc", FOREIGN, ids=lambda e: type(e).__name__)
def test_a_foreign_exception_inside_a_command_is_an_internal_error(capsys, monkeypatch, tmp_path, exc):
    def failing(args):
        raise exc
    monkeypatch.setattr(cli_main, "cmd_trim", failing)
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    code, _, err = run(capsys, "trim")
    assert code == 3, err
    assert len(err.splitlines()) == 1 and f"internal error: {type(exc).__name__}" in err and "please report" in err
    assert len(list(tmp_path.glob("hsv-traceback-*.txt"))) == 1


PROJECT = [InputRangeError("V = nan m/s is outside [1, 10000] m/s"), UnknownNameError("no controller 'x'"),
           OutputLocationError("--out x: cannot be written"), StudyFileError("f.toml: not TOML"),
           CampaignError("run seed-1 belongs to another campaign"), TrimInfeasibleError("throttle", "beta > 2"),
           WorkerLostError("a worker process ended")]


@pytest.mark.parametrize("exc", PROJECT, ids=lambda e: type(e).__name__)
def test_a_project_error_is_one_line_and_exit_2(capsys, monkeypatch, exc):
    def failing(args):
        raise exc
    monkeypatch.setattr(cli_main, "cmd_trim", failing)
    code, _, err = run(capsys, "trim")
    assert code == 2 and err == f"hsv trim: error: {exc}\n"


def test_a_failing_generated_step_is_a_bug_not_an_input_error():
    assert not issubclass(DriverError, HsvError)  # a generated step failing is the project's bug


def test_a_lost_worker_is_named_as_such_and_other_run_failures_keep_their_cause():
    lost = Future()
    lost.set_exception(BrokenProcessPool("A process in the process pool was terminated abruptly"))
    with pytest.raises(WorkerLostError, match="a worker process ended while it ran seed-3, seed-4"):
        _result(lost, ["seed-3", "seed-4"])
    bug = Future()
    bug.set_exception(ZeroDivisionError("division by zero"))
    with pytest.raises(CampaignError, match="run seed-3 failed: ZeroDivisionError") as info:
        _result(bug, "seed-3")
    assert not isinstance(info.value, WorkerLostError)


def test_a_worker_lost_between_two_results_is_named_as_such_too():
    from sims.campaign.executors import executor_results

    class Broken(__import__("sims.campaign.executors", fromlist=["x"]).InProcessExecutor):
        def submit(self, fn, /, *args, **kwargs):
            if args[1] == "seed-2":
                raise BrokenProcessPool("A child process terminated abruptly, the process pool is not usable anymore")
            return super().submit(fn, *args, **kwargs)

    results = executor_results(Broken(), lambda spec, rid: rid, None, ["seed-1", "seed-2"], window=1)
    assert next(results) == "seed-1"
    with pytest.raises(WorkerLostError, match="before seed-2 could start"):
        next(results)


@pytest.mark.parametrize("call", [
    lambda: __import__("trim").trim(float("nan"), 33528.0, 0.0, 0.5),
    lambda: __import__("hsv_casadi.core.params", fromlist=["x"]).VehicleParams(mass=-1.0),
    lambda: ControllerSettings(dt=-1.0),
    lambda: SimulationOptions(substeps=0),
    lambda: SimulationOptions(log_interval=0.0),
    lambda: SimulationOptions(controller=ControllerSettings(dt=0.0015)),
    lambda: __import__("hsv_casadi.core.registry", fromlist=["x"]).controller_entry("nope"),
    lambda: __import__("sims.study", fromlist=["x"]).Study.from_text("[vehicle]\nmas = 1.0\n", "x.toml"),
], ids=["trim", "vehicle", "controller", "substeps", "log_interval", "dt-log", "registry", "study"])
def test_library_validators_raise_the_project_error_types(call):
    with pytest.raises(HsvError):
        call()


def test_write_errors_name_the_output_and_the_reason():
    err = write_error(OSError(28, "No space left on device"), "results/run", "--out")
    assert isinstance(err, OutputLocationError) and not isinstance(err, OutputTargetError)
    assert str(err) == "--out results/run: cannot be written: No space left on device; nothing was written there"
    err = write_error(PermissionError(13, "Permission denied", "/srv/x/.stage/metrics.json"), "/srv/x")
    assert "Permission denied (/srv/x/.stage/metrics.json)" in str(err)


def test_an_output_path_with_a_nul_byte_is_refused_as_input(capsys, tmp_path):
    code, _, err = run(capsys, "simulate", "--nominal", "--no-plots", "--out", f"{tmp_path}/a\x00b")
    assert code == 2 and len(err.splitlines()) == 1 and "NUL" in err, err


# -- sampling: the run is exactly its duration, the log exactly its interval ---------------------------
@pytest.mark.parametrize("duration, dt, log_interval, expected", [
    (800.0, 0.001, 0.05, (800_000, 50)), (1.0, 0.0025, 0.05, (400, 20)), (0.3, 0.001, 0.05, (300, 50)),
    (2.0, 0.01, 0.01, (200, 1)), (1.0, 0.01, 0.005, (100, 1)), (1.0, 0.004, 0.1, (250, 25))])
def test_sampling_counts_are_exact(duration, dt, log_interval, expected):
    assert check_sampling(duration, dt, log_interval) == expected


@pytest.mark.parametrize("duration, dt, log_interval, text", [
    (5.0, 0.0015, 0.05, "dt = 0.0015 s does not divide the log interval 0.05 s"),
    (5.0005, 0.001, 0.05, "dt = 0.001 s does not divide the duration 5.0005 s"),
    (1.0, 0.003, 0.05, "dt = 0.003 s does not divide the log interval"),
])
def test_sampling_that_would_stretch_the_log_or_cut_the_run_is_refused(duration, dt, log_interval, text):
    with pytest.raises(InputRangeError, match=text):
        check_sampling(duration, dt, log_interval)
    with pytest.raises(InputRangeError, match="log_interval = -1"):
        check_log_interval(0.001, -1.0)


@pytest.mark.parametrize("duration, dt", [(5.0, 0.0015), (800.0, 0.003), (1.0, 0.0007), (0.25, 0.0015)])
def test_the_dt_a_refusal_suggests_is_accepted(duration, dt):
    with pytest.raises(InputRangeError) as info:
        check_sampling(duration, dt, 0.05)
    suggested = float(str(info.value).split("(e.g. ")[1].split(" s)")[0])
    assert suggested <= dt and check_sampling(duration, suggested, 0.05)[0] == round(duration / suggested)


def test_a_study_is_refused_when_its_dt_does_not_divide_its_duration():
    from sims.study import Study
    with pytest.raises(InputRangeError, match="does not divide the duration 0.2005 s"):
        Study.from_text("[scenario]\nduration = 0.2005\n", "odd.toml")


def test_the_cache_disk_full_is_named_as_the_cache_not_the_output(monkeypatch, tmp_path):
    from hsv_casadi.core import codegen
    real_mkdir = codegen.os.mkdir

    def full(path, *a, **k):
        if ".build-" in str(path):
            raise OSError(28, "No space left on device", str(path))
        return real_mkdir(path, *a, **k)
    monkeypatch.setattr(codegen.os, "mkdir", full)
    fn = __import__("casadi").Function("hsv_test_full_cache", [x := __import__("casadi").SX.sym("x")], [2 * x])
    with pytest.raises(codegen.CompilationError, match=f"cannot write the code cache folder .*No space left"):
        codegen.compiled(fn, codegen.CodegenOptions(cache_dir=str(tmp_path / "cache")))


def test_simulate_refuses_a_dt_that_does_not_divide_the_log_step_before_any_work(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(sims.scenarios, "simulate_scenario", lambda *a, **k: pytest.fail("started the run"))
    code, _, err = run(capsys, "simulate", "--dt", "0.0015", "--duration", "5", "--no-plots", "--out",
                       str(tmp_path / "o"))
    assert code == 2 and len(err.splitlines()) == 1 and "dt = 0.0015 s does not divide the log interval 0.05 s" in err
    assert not (tmp_path / "o").exists()


def test_a_run_at_another_dt_logs_at_exactly_its_interval_to_its_end():
    """dt = 2.5 ms: the log every 20 periods, samples 0.05 s apart up to the last interval's start."""
    scenario = dataclasses.replace(SCENARIOS["paper-case2"], duration=1.0)
    options = SimulationOptions(controller=ControllerSettings(dt=0.0025), nominal=True, backend="vm")
    result = simulate_scenario(scenario, options)
    t = result.runs[0].history["t"]
    assert t.size == 20 and np.array_equal(t, np.arange(20) * 20 * 0.0025)
    assert abs(t[-1] - 0.95) < 1e-12
    with pytest.raises(InputRangeError, match="does not divide the duration"):
        simulate_scenario(dataclasses.replace(scenario, duration=1.0001), options)


@pytest.mark.parametrize("encoding", ["ascii", "latin-1", "cp1252"])
def test_a_narrow_console_encoding_keeps_the_one_error_line_and_the_output(encoding, tmp_path):
    import json
    import os
    import subprocess

    from .test_cli_entry_points import _hsv_script
    env = {**os.environ, "PYTHONIOENCODING": encoding}
    bad = subprocess.run([_hsv_script(), "trim", "--V", "nan"], env=env, cwd=tmp_path, capture_output=True,
                         timeout=120)
    assert bad.returncode == 2 and bad.stderr.decode(encoding).splitlines() == [
        "hsv trim: error: V must be finite, got nan m/s; valid range [1, 10000] m/s"]
    good = subprocess.run([_hsv_script(), "l1-check"], env=env, cwd=tmp_path, capture_output=True, timeout=300)
    assert good.returncode == 0, good.stderr
    text = good.stdout.decode(encoding)  # decodable: every non-ASCII symbol escaped, none lost
    assert "-> (18) holds" in text, text
    assert good.stderr == b""
