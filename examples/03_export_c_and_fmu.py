"""Export the plant, L1 controller and allocators as standalone C and as FMUs, fly both, and compare with Python.

    python examples/03_export_c_and_fmu.py [--out DIR] [--duration 20]

``export_c`` writes C99 sources, a Makefile and an example ``main.c`` (nominal paper-case2 from the
trim at 4590.28 m/s, 33.5 km, CSV every 50 steps) into DIR/c (default ``$HSV_EXAMPLE_OUT``, else a
temporary folder); ``make`` builds ``hsv_example``.  The example then flies the first ``duration``
seconds of the same scenario in Python (compiled backend) and prints the largest difference.
Then ``export_fmus`` writes the plant, controller and closed loop as FMI 2.0 co-simulation FMUs into
DIR/fmu with the scenario's commands as an FMPy input file, and FMPy (``pip install fmpy``) flies the
closed-loop FMU through the whole 800-s scenario: its running maxima of the tracking errors are
compared with the Python run's (``hsv simulate --nominal``).  Needs gcc and make.  Compiled simulation code goes to the project's code cache (``$HSV_CACHE_DIR``).
"""
import argparse
import dataclasses
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from hsv_casadi.core.model import INPUT_NAMES, STATE_NAMES
from hsv_casadi.export import export_c, export_fmus
from sims import SCENARIOS, SimulationOptions, simulate_scenario


def output_dir(arg):
    out = Path(arg or os.environ.get("HSV_EXAMPLE_OUT") or tempfile.mkdtemp(prefix="hsv_example_"))
    out.mkdir(parents=True, exist_ok=True)
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", help="output folder (default $HSV_EXAMPLE_OUT or a temporary folder)")
    parser.add_argument("--duration", type=float, default=20.0, help="seconds of flight compared with Python")
    args = parser.parse_args()
    out = output_dir(args.out)

    c_dir = out / "c"
    export_c(c_dir)
    build = subprocess.run(["make", "-C", str(c_dir)], capture_output=True, text=True)
    if build.returncode != 0:
        sys.exit(f"make failed:\n{build.stdout}{build.stderr}")
    run = subprocess.run([str(c_dir / "hsv_example")], capture_output=True, text=True, check=True)
    (out / "c_run.csv").write_text(run.stdout)
    c_csv = np.genfromtxt(run.stdout.splitlines(), delimiter=",", names=True)
    print(f"C example: {len(c_csv)} rows, t = 0 .. {c_csv['t'][-1]:g} s")

    # The same scenario in Python, cut to the first `duration` seconds (the flight is causal, so it
    # is a prefix of the full run); logged every 50 ms like the C example's CSV.
    scenario = dataclasses.replace(SCENARIOS["paper-case2"], duration=args.duration)
    py = simulate_scenario(scenario, SimulationOptions(nominal=True), progress=False).runs[0].history
    n = len(py["t"])
    worst, where = 0.0, ""
    for name in STATE_NAMES + INPUT_NAMES:
        c, p = c_csv[name][:n], py[name]
        scale = np.maximum(np.abs(p), 1e-9 * max(np.abs(p).max(), 1e-300))
        diff = float(np.max(np.abs(c - p) / scale))
        if diff > worst:
            worst, where = diff, name
    print(f"compared {n} samples (t = 0 .. {py['t'][-1]:g} s): times equal: {bool(np.array_equal(c_csv['t'][:n], py['t']))}")
    print(f"largest relative difference C vs Python: {worst:.3g}" + (f" (in {where})" if worst else " (bit for bit)"))
    print(f"alpha at t = {py['t'][-1]:g} s: C {np.degrees(c_csv['alpha'][n - 1]):.12f} deg, "
          f"Python {np.degrees(py['alpha'][-1]):.12f} deg")
    print(f"wrote {c_dir} and {out / 'c_run.csv'}")

    # The same flight as an FMU, driven by FMPy from the exported command file.
    import fmpy  # optional: pip install fmpy

    fmu_dir = out / "fmu"
    full = SCENARIOS["paper-case2"]
    export_fmus(fmu_dir, full, SimulationOptions(nominal=True))
    inputs = fmpy.read_csv(str(fmu_dir / "paper-case2_inputs.csv"))
    res = fmpy.simulate_fmu(str(fmu_dir / "hsv_closed_loop.fmu"), input=inputs, stop_time=full.duration,
                            output=["max_abs_V_error", "max_abs_gamma_error"])
    metrics = simulate_scenario(full, SimulationOptions(nominal=True), progress=False).metrics[0]
    fmu_V, fmu_gamma = float(res["max_abs_V_error"][-1]), float(np.degrees(res["max_abs_gamma_error"][-1]))
    print(f"FMU (FMPy) max |V - V_r| = {fmu_V:.12g} m/s, Python {metrics['max_abs_V_error_mps']:.12g} m/s")
    print(f"FMU (FMPy) max |gamma - gamma_r| = {fmu_gamma:.12g} deg, Python {metrics['max_abs_gamma_error_deg']:.12g} deg")
    rel = max(abs(fmu_V / metrics["max_abs_V_error_mps"] - 1), abs(fmu_gamma / metrics["max_abs_gamma_error_deg"] - 1))
    print(f"largest relative difference FMU vs Python: {rel:.3g}")
    print(f"wrote {fmu_dir}")


if __name__ == "__main__":
    main()
