"""Trim, linearize, list the modes, and check the pitch loop's margins with python-control.

    python examples/01_trim_linearize_control.py [--out DIR]

Needs the ``control`` extra (``pip install -e '.[control]'``).  Writes the linearization
(``linear_nominal.npz``) under DIR (default: ``$HSV_EXAMPLE_OUT``, else a new temporary folder).
SI units and radians in the code; degrees only in what is printed.
"""
import argparse
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from hsv_casadi import linearize_trim
from hsv_casadi.control.pitch_margins import margins_summary, pitch_loop_margins
from trim import trim


def output_dir(arg):
    out = Path(arg or os.environ.get("HSV_EXAMPLE_OUT") or tempfile.mkdtemp(prefix="hsv_example_"))
    out.mkdir(parents=True, exist_ok=True)
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", help="output folder (default $HSV_EXAMPLE_OUT or a temporary folder)")
    out = output_dir(parser.parse_args().out)

    # 1. Trim at the paper's condition (Section 2): level flight, elevator only (kappa = 0).
    nominal = trim(4590.28, 33528.0, gamma=0.0, kappa=0.0)
    print(f"trim: alpha = {math.degrees(nominal.alpha):.4f} deg, delta_e = {math.degrees(nominal.delta_e):.4f} deg, "
          f"throttle beta = {nominal.beta:.4f}, q_bar = {nominal.dynamic_pressure / 1e3:.2f} kPa")

    # 2. Linearize and name the modes; save A, B, C, D for MATLAB/NumPy users.
    lin = linearize_trim(nominal)
    lin.save(out / "linear_nominal.npz")
    for m in lin.modes:
        print(f"mode {m.name}: eigenvalue {m.eigenvalue.real:+.5f} {m.eigenvalue.imag:+.5f}j 1/s, "
              f"wn = {m.natural_frequency:.4f} rad/s")

    # 3. The same model as a python-control StateSpace with named signals.
    sys = lin.to_statespace()
    G = sys["gamma", "delta_e"]  # elevator -> flight-path angle, picked by name
    print(f"statespace {sys.name}: states {', '.join(sys.state_labels)}; "
          f"largest pole error vs linearize {np.max(np.abs(np.sort_complex(sys.poles()) - np.sort_complex(lin.eigenvalues))):.1e}")
    response = complex(G(1j))  # frequency response at 1 rad/s
    print(f"gamma/delta_e at 1 rad/s: {20 * np.log10(abs(response)):.2f} dB, {np.degrees(np.angle(response)):.1f} deg")

    # 4. Pitch-loop margins (baseline PI pitch law, loop broken at the elevator), gains designed at the
    #    nominal trim, at the nominal trim and at the 49-km point of paper-case2 (V after the +500 m/s step).
    high = trim(5090.28, 49000.0)
    for label, point in (("nominal 33.5 km", nominal), ("49 km, nominal gains", high)):
        print("margins " + margins_summary(pitch_loop_margins(point, design=nominal), label))
    print(f"wrote {out / 'linear_nominal.npz'}")


if __name__ == "__main__":
    main()
