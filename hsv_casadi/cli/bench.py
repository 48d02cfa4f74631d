"""``hsv bench``: wall time of the paper-case2 closed loop on each backend (a benchmark, not a test)."""
from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

from hsv_casadi.control.controller import ControllerSettings, build_controller
from sims.closed_loop import closed_loop_function, plant_step_function
from sims.scenarios import SCENARIOS, SimulationOptions, simulate_scenario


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


def run_benchmark(repeats: int = 3, backends=("compiled", "vm"), process: bool = True, campaign_runs: int = 0) -> dict:
    """Time ``paper-case2`` (800 s of flight) per backend; best of ``repeats`` after a warm-up run.

    Parameters
    ----------
    repeats : int
        Timed runs per configuration (the minimum is reported).
    backends : sequence of str
        ``"compiled"`` and/or ``"vm"``.
    process : bool
        Also time the whole process of ``hsv simulate --no-plots``.
    campaign_runs : int
        If > 0, also time a ``paper-case2`` Monte Carlo campaign of this many runs on a local pool
        of all cores and extrapolate to 1000 runs (target: <= 15 min on 2 cores).
    """

    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    scenario = SCENARIOS["paper-case2"]
    rows = []
    configs = [(b, "closed-form") for b in backends] + [(b, "qp") for b in backends]
    for backend, allocator in configs:
        options = SimulationOptions(backend=backend, controller=ControllerSettings(allocator=allocator))
        simulate_scenario(scenario, options, progress=False)  # warm-up: code generation and compilation
        best = None
        for _ in range(max(1, repeats)):
            t0 = time.perf_counter()
            res = simulate_scenario(scenario, options, progress=False)
            wall = time.perf_counter() - t0
            if best is None or wall < best[0]:
                best = (wall, res.runs[0].compute_time_s, res.runs[0].steps)
        wall, compute, steps = best
        rows.append({"scenario": scenario.name, "backend": backend, "allocator": allocator,
                     "simulated_s": scenario.duration, "steps": steps, "wall_time_s": wall,
                     "chunk_call_time_s": compute, "python_overhead_s": wall - compute,
                     "steps_per_s": steps / wall, "real_time_factor": scenario.duration / wall,
                     "us_per_step": 1e6 * wall / steps})
    ctrl = build_controller()
    step = closed_loop_function(ctrl)
    ops = {"closed_loop_step_instructions": step.n_instructions(),
           "controller_step_instructions": ctrl.step.n_instructions(),
           "plant_rk4_instructions": plant_step_function(ctrl.params, ctrl.aero, ctrl.settings.dt, 1).n_instructions()}
    out = {"machine": machine(), "runs": rows, "operation_counts": ops}
    if campaign_runs > 0:
        import tempfile
        from sims.campaign import CampaignSpec, run_campaign
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            run_campaign(CampaignSpec(runs=campaign_runs, seed=1), tmp, workers=os.cpu_count(), progress=False,
                         plots=False)
            wall = time.perf_counter() - t0
        out["campaign"] = {"runs": campaign_runs, "workers": os.cpu_count(), "wall_time_s": wall,
                           "extrapolated_1000_runs_s": wall / campaign_runs * 1000}
    if process:
        cmd = [sys.executable, "-m", "hsv_casadi.cli", "simulate", "--no-plots", "--quiet", "--out",
               str(Path(os.environ.get("TMPDIR", "/tmp")) / "hsv-bench-simulate")]
        times = []
        for _ in range(max(1, repeats)):
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True)
            times.append(time.perf_counter() - t0)
        out["process"] = {"command": "hsv simulate --no-plots", "wall_time_s": min(times)}
    return out


def print_report(report: dict) -> None:
    """Human-readable table of :func:`run_benchmark` output."""
    m = report["machine"]
    print(f"machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, CasADi {m['casadi']}")
    print(f"  {'scenario':<12} {'backend':<9} {'allocator':<12} {'wall s':>8} {'in C/VM s':>10} "
          f"{'steps/s':>11} {'x real time':>12} {'us/step':>8}")
    for r in report["runs"]:
        print(f"  {r['scenario']:<12} {r['backend']:<9} {r['allocator']:<12} {r['wall_time_s']:>8.3f} "
              f"{r['chunk_call_time_s']:>10.3f} {r['steps_per_s']:>11.3g} {r['real_time_factor']:>12.0f} "
              f"{r['us_per_step']:>8.3f}")
    ops = report["operation_counts"]
    print(f"  operations per step: closed loop {ops['closed_loop_step_instructions']}, controller "
          f"{ops['controller_step_instructions']}, plant RK4 {ops['plant_rk4_instructions']}")
    if "campaign" in report:
        c = report["campaign"]
        print(f"  campaign: {c['runs']} runs on {c['workers']} workers in {c['wall_time_s']:.1f} s "
              f"-> 1000 runs ~ {c['extrapolated_1000_runs_s'] / 60:.1f} min")
    if "process" in report:
        print(f"  whole process, {report['process']['command']}: {report['process']['wall_time_s']:.2f} s")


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
    path.write_text(json.dumps(report, indent=2))
    return path
