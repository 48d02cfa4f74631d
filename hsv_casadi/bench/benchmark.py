"""``hsv bench``: wall time of the paper-case2 closed loop, the whole process, a campaign, instruction counts (a benchmark, not a test)."""
from __future__ import annotations

import json
import os
import platform
import math
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hsv_casadi.control.controller import ControllerSettings, build_controller
from hsv_casadi.core.codegen import CodegenOptions, run_compiler
from hsv_casadi.core.output_folder import write_file
from hsv_casadi.core.params import NOMINAL_ALTITUDE, NOMINAL_SPEED
from sims.bookkeeping import bookkeeping_step
from sims.closed_loop import EXOGENOUS_NAMES, closed_loop_function, initial_accumulator, plant_step_function
from sims.driver import flight_library
from trim import trim

from .acceptance import interleaved_ratios, print_acceptance
from .timing import REFERENCE_LOOPS, best_process, best_reference, bytecode_env, simulate_command, time_campaign
from sims.scenarios import SCENARIOS, SimulationOptions, run_inputs, simulate_scenario, uncertainty_realization


def machine() -> dict:
    """Where the figures come from: CPU model, cores, Python, CasADi."""
    import casadi as ca

    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "casadi": ca.__version__,
            "platform": platform.platform()}


#: The plain NumPy loop's flight time quoted by the speed-up requirement, s per 800-s flight, for comparison
#: with this session's.
ISSUE_NUMPY_LOOP_S = 125.0
#: The reference loops timed by :func:`run_benchmark` (report key -> what it is).
REFERENCES = {key: what for key, (what, _) in REFERENCE_LOOPS.items()}
#: A C program that runs one call of the compiled flight from files: valgrind counts it without Python
#: (under valgrind the controller's design numbers can differ in the last bit, which would change the
#: cache key and count another library).
_HARNESS_C = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
typedef int (*flight)(double*, long long, long long, long long, const double*, const double*, double*, double*,
                      long long*);
static double* load(const char* path, long n) {
  double* v = malloc(n * sizeof(double));
  FILE* f = fopen(path, "rb");
  if (!f || fread(v, sizeof(double), n, f) != (size_t) n) exit(3);
  fclose(f);
  return v;
}
int main(int argc, char** argv) {
  long nZ = atol(argv[4]), nt = atol(argv[5]), row = atol(argv[6]), steps = atol(argv[7]), every = atol(argv[8]);
  void* lib = dlopen(argv[1], RTLD_NOW);
  flight run = lib ? (flight) dlsym(lib, "hsv_flight_chunk") : 0;
  double *Z = load(argv[2], nZ), *tables = load(argv[3], nt);
  double *hist = calloc((steps / every + 1) * nZ, sizeof(double)), *samples = calloc((steps / every + 1) * row, sizeof(double));
  long long intervals = 0;
  if (!run || run(Z, 0, steps, every, 0, tables, hist, samples, &intervals)) return 4;
  printf("%lld\n", intervals);
  return 0;
}
"""


def callgrind_instructions(steps: int = 5000) -> dict:
    """Machine instructions per closed-loop step in the compiled flight, counted by ``valgrind --tool=callgrind``.

    One driver call of ``steps`` nominal paper-case2 steps (inputs evaluated in C, 20-Hz log), run
    by a small C program so that only the generated code, the driver and the maths library are
    counted (``--toggle-collect``): independent of the machine's load.  Empty if valgrind is missing.

    Parameters
    ----------
    steps : int
        Steps of the counted call.
    """
    if shutil.which("valgrind") is None:
        return {}
    ctrl = build_controller()
    point = trim(NOMINAL_SPEED, NOMINAL_ALTITUDE)
    X0 = np.r_[point.x, ctrl.initial_state(point.x, point.u, 0.2, point.V, 0.0)]
    scenario = SCENARIOS["paper-case2"]
    t_u, p_u = uncertainty_realization(scenario.duration, SimulationOptions(nominal=True))
    tables = run_inputs(scenario, scenario.runs[0], ctrl.settings.dt, t_u, p_u).tables()
    lib = flight_library(ctrl, 1)
    Z = initial_accumulator(ctrl, X0, steps)
    with tempfile.TemporaryDirectory() as tmp:
        Z.tofile(f"{tmp}/Z")
        tables.tofile(f"{tmp}/tables")
        (Path(tmp) / "harness.c").write_text(_HARNESS_C)
        run_compiler([CodegenOptions().compiler, "-O2", f"{tmp}/harness.c", "-o", f"{tmp}/harness", "-ldl"],
                     "the callgrind harness")
        res = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={tmp}/cg.out",
                              "--toggle-collect=hsv_flight_chunk", f"{tmp}/harness", lib.path, f"{tmp}/Z",
                              f"{tmp}/tables", str(lib.n_Z), str(tables.size), str(lib.n_sample + lib.n_w),
                              str(steps), "50"], capture_output=True, text=True)
    m = re.search(r"Collected\s*:\s*(\d+)", res.stderr)
    if res.returncode != 0 or not m:
        return {}
    total = int(m.group(1))
    return {"steps": steps, "instructions": total, "instructions_per_step": total / steps}


def run_benchmark(repeats: int = 3, backends=("compiled", "vm"), process: bool = True, campaign_runs: int = 0,
                  campaign_workers: int = 2, python_reference_s: float = 2.0, callgrind: bool = True,
                  acceptance_rounds: int = 0) -> dict:
    """Time ``paper-case2`` (800 s of flight) per backend, the whole process, a campaign and the Python reference.

    Every time is the best of ``repeats`` after a warm-up run, as wall time and as CPU time (user +
    system: what a loaded, shared machine distorts least); the load average before and after is
    recorded, since the wall times are only as quiet as the machine.

    Parameters
    ----------
    repeats : int
        Timed runs per configuration (the minimum is reported).
    backends : sequence of str
        ``"compiled"`` and/or ``"vm"``.
    process : bool
        Also time the whole process of ``hsv simulate --nominal --no-plots`` (and without ``--nominal``).
    campaign_runs : int
        If > 0, also time a ``paper-case2`` campaign of this many runs on ``campaign_workers`` local workers.
    campaign_workers : int
        Workers of that campaign.
    python_reference_s : float
        Simulated seconds of each reference loop (:mod:`hsv_casadi.bench.numpy_reference`, the hand-written
        NumPy loop; :mod:`hsv_casadi.bench.python_reference`, the step's operation list on NumPy scalars
        and on Python floats), scaled linearly to 800 s (0: skip).
    callgrind : bool
        Count the compiled step's machine instructions with valgrind (if installed).
    acceptance_rounds : int
        If > 0, also measure the acceptance speed-up ratios interleaved in this many rounds
        (:func:`~hsv_casadi.bench.acceptance.interleaved_ratios`; with the campaign if ``campaign_runs``).
    """
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    load_before = os.getloadavg()
    scenario = SCENARIOS["paper-case2"]
    rows = []
    configs = [(b, "closed-form", True) for b in backends[:1]] + [(b, a, False) for a in ("closed-form", "qp")
                                                                   for b in backends]
    for backend, allocator, nominal in configs:
        options = SimulationOptions(backend=backend, nominal=nominal, controller=ControllerSettings(allocator=allocator))
        simulate_scenario(scenario, options, progress=False)  # warm-up: code generation and compilation
        best, best_cpu = None, math.inf
        for _ in range(max(1, repeats)):
            c0, t0 = time.process_time(), time.perf_counter()
            res = simulate_scenario(scenario, options, progress=False)
            wall, best_cpu = time.perf_counter() - t0, min(best_cpu, time.process_time() - c0)
            if best is None or wall < best[0]:
                best = (wall, res.runs[0].compute_time_s, res.runs[0].steps)
        wall, compute, steps = best
        rows.append({"scenario": scenario.name, "backend": backend, "allocator": allocator, "nominal": nominal,
                     "simulated_s": scenario.duration, "steps": steps, "wall_time_s": wall,
                     "cpu_time_s": best_cpu, "chunk_call_time_s": compute, "python_overhead_s": wall - compute,
                     "steps_per_s": steps / wall, "real_time_factor": scenario.duration / wall,
                     "us_per_step": 1e6 * wall / steps})
    ctrl = build_controller()
    step = closed_loop_function(ctrl)
    ops = {"closed_loop_step_instructions": step.n_instructions(),
           "controller_step_instructions": ctrl.step.n_instructions(),
           "plant_rk4_instructions": plant_step_function(ctrl.params, ctrl.aero, ctrl.settings.dt, 1).n_instructions(),
           "logged_step_instructions": bookkeeping_step(ctrl, len(EXOGENOUS_NAMES), 1, True).n_instructions(),
           "lean_step_instructions": bookkeeping_step(ctrl, len(EXOGENOUS_NAMES), 1, False).n_instructions()}
    out = {"machine": machine(), "load_average_before": load_before, "runs": rows, "operation_counts": ops}
    if callgrind:
        out["callgrind"] = callgrind_instructions()
    if python_reference_s > 0:
        # The hand-written NumPy loop (the "plain numpy RK4 implementation" of the speed-up requirement,
        # :mod:`.numpy_reference`) and two plain loops of the step's own operation list: on NumPy scalars and on
        # Python floats (the fastest plain Python; the strictest reference).
        for key in REFERENCE_LOOPS:
            ref = best_reference(key, python_reference_s, repeats)  # best of repeats, like every other figure here
            scale = scenario.duration / ref["simulated_s"]
            out[key] = {**{k: v for k, v in ref.items() if k != "final_state"},
                        "scaled_800s_flight_wall_s": ref["wall_time_s"] * scale,
                        "scaled_800s_flight_cpu_s": ref["cpu_time_s"] * scale, "issue_numpy_loop_s": ISSUE_NUMPY_LOOP_S}
    if campaign_runs > 0:
        timed = time_campaign(campaign_runs, campaign_workers)
        wall, cpu, warm = timed["wall_time_s"], timed["cpu_time_s"], timed["warm_up_s"]
        out["campaign"] = {"runs": campaign_runs, "workers": campaign_workers, "wall_time_s": wall,
                           "cpu_time_s": cpu, "warm_up_s": warm, "per_run_s": wall / campaign_runs,
                           "extrapolated_1000_runs_s": wall / campaign_runs * 1000}
    if process:
        out["process"] = {}
        # As this environment runs it, and with Python's bytecode cache on (:func:`.timing.bytecode_env`).
        bytecode = bytecode_env()
        for label, nominal in (("hsv simulate --nominal --no-plots", True), ("hsv simulate --no-plots", False)):
            cmd = simulate_command(nominal)
            subprocess.run(cmd, check=True, capture_output=True)  # warm the cache
            out["process"][label] = best_process(cmd, max(3, repeats))
            subprocess.run(cmd, check=True, capture_output=True, env=bytecode)  # writes the .pyc files
            out["process"][label + " (bytecode cache on)"] = best_process(cmd, max(3, repeats), env=bytecode)
        # What hsv simulate imports before it flies (no SciPy: tests/test_startup_imports.py), and the floor.
        for code in ("import hsv_casadi.cli.main, sims.scenarios", "import casadi, numpy"):
            out["process"][f"python -c '{code}'"] = best_process([sys.executable, "-c", code], max(3, repeats))
    for key in REFERENCES:
        if key not in out:
            continue
        ratios = {}
        for kind in ("wall", "cpu"):  # CPU time is the load-robust one on a shared machine
            ref_s = out[key][f"scaled_800s_flight_{kind}_s"]
            ratios[f"in_process_nominal_flight_{kind}"] = ref_s / rows[0][f"{kind}_time_s"]
            if "process" in out:
                for label in ("hsv simulate --nominal --no-plots", "hsv simulate --nominal --no-plots (bytecode cache on)"):
                    suffix = "_bytecode_cache" if "bytecode" in label else ""
                    ratios[f"whole_process_nominal{suffix}_{kind}"] = ref_s / out["process"][label][f"{kind}_time_s"]
            if "campaign" in out:
                # wall: the flights one after another against the campaign's wall time on its workers
                ratios[f"campaign_vs_python_flights_{kind}"] = ref_s * campaign_runs / out["campaign"][f"{kind}_time_s"]
        out[f"speedup_vs_{key}"] = ratios
    if acceptance_rounds > 0:
        out["acceptance"] = interleaved_ratios(acceptance_rounds, campaign_runs, campaign_workers,
                                               python_reference_s or 2.0)
    out["load_average_after"] = os.getloadavg()
    return out


def print_report(report: dict) -> None:
    """Human-readable table of :func:`run_benchmark` output."""
    m = report["machine"]
    print(f"machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, CasADi {m['casadi']}; load average "
          f"{report['load_average_before'][0]:.1f} before, {report['load_average_after'][0]:.1f} after")
    print(f"  {'scenario':<12} {'backend':<9} {'allocator':<12} {'nominal':<8} {'wall s':>8} {'in C/VM s':>10} "
          f"{'steps/s':>11} {'x real time':>12} {'us/step':>8}")
    for r in report["runs"]:
        print(f"  {r['scenario']:<12} {r['backend']:<9} {r['allocator']:<12} {str(r['nominal']):<8} "
              f"{r['wall_time_s']:>8.3f} {r['chunk_call_time_s']:>10.3f} {r['steps_per_s']:>11.3g} "
              f"{r['real_time_factor']:>12.0f} {r['us_per_step']:>8.3f}")
    ops = report["operation_counts"]
    print(f"  CasADi operations per step: closed loop {ops['closed_loop_step_instructions']}, controller "
          f"{ops['controller_step_instructions']}, plant RK4 {ops['plant_rk4_instructions']}; with bookkeeping: "
          f"logged step {ops['logged_step_instructions']}, lean step {ops['lean_step_instructions']}")
    if report.get("callgrind"):
        print(f"  machine instructions per step (callgrind): {report['callgrind']['instructions_per_step']:.0f}")
    for key, what in REFERENCES.items():
        if key in report:
            r = report[key]
            print(f"  {what}: {r['us_per_step']:.1f} us/step ({r['simulated_s']:g} s flown) -> "
                  f"{r['scaled_800s_flight_wall_s']:.1f} s wall, {r['scaled_800s_flight_cpu_s']:.1f} s CPU per 800-s "
                  f"flight (scaled linearly)")
    if "campaign" in report:
        c = report["campaign"]
        print(f"  campaign: {c['runs']} runs on {c['workers']} workers in {c['wall_time_s']:.1f} s "
              f"({c['cpu_time_s']:.1f} s CPU, warm-up {c['warm_up_s']:.2f} s) -> 1000 runs ~ "
              f"{c['extrapolated_1000_runs_s'] / 60:.1f} min")
    for label, t in report.get("process", {}).items():
        print(f"  whole process, {label}: {t['wall_time_s']:.2f} s wall, {t['cpu_time_s']:.2f} s CPU")
    for key, what in REFERENCES.items():
        for label, ratio in report.get(f"speedup_vs_{key}", {}).items():
            print(f"  speed-up vs the {what}, {label}: {ratio:.0f}x")
    if "acceptance" in report:
        print("  acceptance speed-up ratios, interleaved (reference, target, reference per round):")
        print_acceptance(report["acceptance"], REFERENCES)


def save_report(report: dict, path) -> Path:
    """Write the report as JSON.

    Parameters
    ----------
    report : dict
        From :func:`run_benchmark`.
    path : path
        Target file.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_file(path, json.dumps(report, indent=2))
    return path
