"""``hsv bench``'s own bookkeeping, with the flights and builds stubbed: each timed row flies the allocator it
reports, the processes it starts never write into its output, the machine line names the CPU model, and
without valgrind the instruction count is empty before anything is built."""
import json
import sys
from types import SimpleNamespace

import pytest

import hsv_casadi.bench.benchmark as bm

COUNTED = SimpleNamespace(n_instructions=lambda: 7)


@pytest.fixture
def stubbed(monkeypatch):
    """Flights, builds and process timings replaced; returns the SimulationOptions each flight was given."""
    flown = []

    def simulate(scenario, options, progress):
        flown.append(options)
        return SimpleNamespace(runs=[SimpleNamespace(compute_time_s=0.25, steps=800_000)])

    monkeypatch.setattr(bm, "simulate_scenario", simulate)
    monkeypatch.setattr(bm, "build_controller", lambda: SimpleNamespace(step=COUNTED, params=None, aero=None,
                                                                         settings=SimpleNamespace(dt=1e-3)))
    for name in ("closed_loop_function", "plant_step_function", "bookkeeping_step"):
        monkeypatch.setattr(bm, name, lambda *a, **k: COUNTED)
    monkeypatch.setattr(bm, "best_process", lambda cmd, repeats, env=None: {"wall_time_s": 1.0, "cpu_time_s": 1.0,
                                                                             "repeats": repeats})
    return flown


def test_each_timed_row_flies_the_allocator_it_reports(stubbed):
    out = bm.run_benchmark(repeats=2, backends=("compiled", "vm"), process=False, python_reference_s=0,
                           callgrind=False)
    rows = [(r["backend"], r["allocator"], r["nominal"]) for r in out["runs"]]
    assert rows == [("compiled", "closed-form", True), ("compiled", "closed-form", False),
                    ("vm", "closed-form", False), ("compiled", "qp", False), ("vm", "qp", False)]
    # one warm-up and two timed flights per row, each with the row's backend, allocator and nominal flag
    flown = [(o.backend, o.controller.allocator, o.nominal) for o in stubbed]
    assert flown == [row for row in rows for _ in range(3)]


def test_the_processes_it_starts_never_write_into_its_own_output(stubbed, monkeypatch, capfd):
    """hsv bench --json prints one JSON document: the warm-up runs of hsv simulate are captured too."""
    child = [sys.executable, "-c", "import sys; print('child stdout'); print('child stderr', file=sys.stderr)"]
    monkeypatch.setattr(bm, "simulate_command", lambda nominal: child)
    out = bm.run_benchmark(repeats=1, backends=("vm",), process=True, python_reference_s=0, callgrind=False)
    assert set(out["process"]) >= {"hsv simulate --nominal --no-plots", "hsv simulate --no-plots (bytecode cache on)"}
    captured = capfd.readouterr()
    assert "child" not in captured.out and "child" not in captured.err


def test_the_machine_line_names_the_first_cpu_model_of_proc_cpuinfo(monkeypatch):
    text = ("processor\t: 0\nvendor_id\t: GenuineIntel\nmodel name\t: Example CPU 9000 @ 3.00GHz\n\n"
            "processor\t: 1\nmodel name\t: Another CPU\n")

    class FakePath:
        def __init__(self, path):
            assert path == "/proc/cpuinfo"

        def read_text(self):
            return text

    monkeypatch.setattr(bm, "Path", FakePath)
    monkeypatch.setattr(bm.platform, "processor", lambda: "x86_64")
    assert bm.machine()["cpu"] == "Example CPU 9000 @ 3.00GHz"

    def unreadable(self):
        raise PermissionError("/proc/cpuinfo")

    monkeypatch.setattr(FakePath, "read_text", unreadable)
    assert bm.machine()["cpu"] == "x86_64"  # no /proc: the platform's name


def test_without_valgrind_the_instruction_count_is_empty_and_nothing_is_built(monkeypatch):
    monkeypatch.setattr(bm.shutil, "which", lambda name: None)

    def must_not_build():
        raise AssertionError("built a controller without valgrind")

    monkeypatch.setattr(bm, "build_controller", must_not_build)
    assert bm.callgrind_instructions(100) == {}


@pytest.mark.parametrize("repeats, timed", [(1, 3), (3, 3), (5, 5)])
def test_each_process_time_is_the_best_of_at_least_three_runs(stubbed, monkeypatch, repeats, timed):
    monkeypatch.setattr(bm, "simulate_command", lambda nominal: [sys.executable, "-c", "pass"])
    out = bm.run_benchmark(repeats=repeats, backends=("vm",), process=True, python_reference_s=0, callgrind=False)
    assert {label: p["repeats"] for label, p in out["process"].items()} == dict.fromkeys(out["process"], timed)
    assert len(out["process"]) == 6


def test_a_row_reports_its_fastest_flight_with_that_flights_own_chunk_time(stubbed, monkeypatch):
    """Of the timed flights of a row, the one with the least wall time is reported, with its own chunk-call time;
    the CPU time is the least of the flights'. A fake clock advanced by each stubbed flight sets the times."""
    clock = [0.0]
    flights = iter([(100.0, 99.0), (5.0, 1.0), (4.8, 1.1), (2.0, 1.2)] * 3)  # per row: warm-up, then three timed

    def simulate(scenario, options, progress):
        wall, compute = next(flights)
        clock[0] += wall
        return SimpleNamespace(runs=[SimpleNamespace(compute_time_s=compute, steps=800_000)])

    monkeypatch.setattr(bm, "simulate_scenario", simulate)
    monkeypatch.setattr(bm, "time", SimpleNamespace(perf_counter=lambda: clock[0], process_time=lambda: 0.5 * clock[0]))
    out = bm.run_benchmark(repeats=3, backends=("vm",), process=False, python_reference_s=0, callgrind=False)
    assert len(out["runs"]) == 3
    for row in out["runs"]:
        assert (row["wall_time_s"], row["chunk_call_time_s"], row["cpu_time_s"]) == (2.0, 1.2, 1.0)
        assert row["python_overhead_s"] == pytest.approx(0.8) and row["steps_per_s"] == 400_000.0


def test_a_timed_process_runs_in_its_environment_silently_and_a_failing_one_is_an_error_not_a_time(capfd):
    """best_process times ``cmd`` in ``env`` with its output captured (a timed ``hsv simulate`` prints nothing into
    ``hsv bench``'s report); a command that fails (here: the variable missing) raises instead of reporting how fast
    it failed.  The child sleeps 0.05 s per run: the best wall time covers it, and its CPU time (user + system, no
    sleep) is below it."""
    import os
    import subprocess

    from hsv_casadi.bench.timing import best_process

    code = ("import os, sys, time; print('child stdout'); print('child stderr', file=sys.stderr); time.sleep(0.05); "
            "sys.exit(os.environ.get('HSV_BENCH_T') != '1')")
    cmd = [sys.executable, "-c", code]
    best = best_process(cmd, 2, env={**os.environ, "HSV_BENCH_T": "1"})
    assert 0.05 <= best["wall_time_s"] < 5.0 and 0.0 <= best["cpu_time_s"] < best["wall_time_s"]
    env = {k: v for k, v in os.environ.items() if k != "HSV_BENCH_T"}
    with pytest.raises(subprocess.CalledProcessError) as err:
        best_process(cmd, 2, env=env)
    assert err.value.returncode == 1
    out, errs = capfd.readouterr()  # the file descriptors themselves: a child writes there, not to sys.stdout
    assert "child" not in out and "child" not in errs


def test_the_saved_report_is_the_json_of_the_report_two_spaces_indented_in_a_new_folder(tmp_path):
    """The report is read by people and diffed across machines: 2-space JSON, keys in the report's order, the
    folder made when missing."""
    report = {"machine": {"cpu": "x"}, "rows": [{"name": "flight", "speedup": 1012.5}]}
    path = bm.save_report(report, tmp_path / "new" / "bench.json")
    text = path.read_text()
    assert path == tmp_path / "new" / "bench.json" and json.loads(text) == report
    assert text.splitlines()[:3] == ['{', '  "machine": {', '    "cpu": "x"']
