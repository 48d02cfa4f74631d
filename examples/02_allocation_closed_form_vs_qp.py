"""Closed-form kappa split (35) against the constrained QP, open loop, with a reduced elevator limit.

    python examples/02_allocation_closed_form_vs_qp.py [--out DIR] [--elevator-limit-deg 2] [--n 201]

At the nominal trim with kappa = 0.3, sweep the demanded moment Delta M over +-1.25 times what
the two effectors can deliver together, allocate it with both methods, and print the share of
reachable demands each one meets.  The closed form splits Delta M in a fixed ratio and clips each
effector, so once the elevator saturates the nozzle does not make up the rest; the QP does.
Writes ``allocation_sweep.csv`` under DIR (default ``$HSV_EXAMPLE_OUT``, else a temporary folder).
"""
import argparse
import dataclasses
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from allocation import QPAllocatorSettings, allocate, exact_allocation
from allocation.osqp_allocator import QPAllocator
from hsv_casadi.core.effectiveness import elevator_effectiveness, nozzle_authority
from hsv_casadi.core.params import VehicleParams
from trim import trim


def output_dir(arg):
    out = Path(arg or os.environ.get("HSV_EXAMPLE_OUT") or tempfile.mkdtemp(prefix="hsv_example_"))
    out.mkdir(parents=True, exist_ok=True)
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", help="output folder (default $HSV_EXAMPLE_OUT or a temporary folder)")
    parser.add_argument("--elevator-limit-deg", type=float, default=2.0, help="reduced elevator limit, deg")
    parser.add_argument("--n", type=int, default=201, help="demand samples")
    args = parser.parse_args()
    out = output_dir(args.out)

    kappa = 0.3
    point = trim(4590.28, 33528.0, 0.0, kappa)
    params = dataclasses.replace(VehicleParams(), elevator_limit=math.radians(args.elevator_limit_deg))
    E = elevator_effectiveness(point.dynamic_pressure, params)  # N m per rad of elevator
    Tl = nozzle_authority(point.thrust, params)  # N m per unit sin(phi)
    authority = E * params.elevator_limit + Tl * math.sin(params.nozzle_limit)
    demand = np.linspace(-1.25, 1.25, args.n) * authority  # N m

    closed = allocate(demand, kappa, point.dynamic_pressure, point.thrust, params)  # eq. (35), clipped
    # The QP solved exactly (active-set enumeration, what the compiled controller embeds); a long dt
    # turns the rate limits off so that only the position limits bind.
    qp = exact_allocation(demand, kappa, point.dynamic_pressure, point.thrust, 0.0, 0.0, 1e3, params)

    reachable = np.abs(demand) <= authority
    met_closed = np.abs(closed.achieved_moment - demand) <= 1e-6 * authority
    met_qp = np.abs(qp.achieved_moment - demand) <= 1e-4 * authority
    print(f"trim: q_bar = {point.dynamic_pressure / 1e3:.2f} kPa, thrust = {point.thrust / 1e3:.1f} kN, "
          f"elevator limit {args.elevator_limit_deg:g} deg, authority {authority / 1e3:.1f} kN m")
    print(f"reachable demands met: closed form {np.mean(met_closed[reachable]):.4f}, QP {np.mean(met_qp[reachable]):.4f}")
    print(f"demands met by the QP but not the closed form: {int(np.sum(reachable & met_qp & ~met_closed))} of {args.n}")

    # Cross-check one saturated demand with OSQP (the same QP, solved iteratively).
    k = int(np.argmax(reachable & met_qp & ~met_closed)) if np.any(reachable & met_qp & ~met_closed) else args.n - 1
    osqp = QPAllocator(params, QPAllocatorSettings()).allocate(demand[k], kappa, point.dynamic_pressure,
                                                               point.thrust, 0.0, 0.0, 1e3)
    print(f"at Delta M = {demand[k] / 1e3:.1f} kN m: closed form delivers {closed.achieved_moment[k] / 1e3:.1f}, "
          f"QP {qp.achieved_moment[k] / 1e3:.1f}, OSQP {osqp.achieved_moment / 1e3:.1f} kN m "
          f"(QP delta_e = {math.degrees(qp.delta_e[k]):.3f} deg, phi = {math.degrees(qp.phi[k]):.3f} deg)")

    table = np.column_stack([demand, closed.achieved_moment, qp.achieved_moment, closed.delta_e, closed.phi,
                             qp.delta_e, qp.phi])
    np.savetxt(out / "allocation_sweep.csv", table, delimiter=",", comments="",
               header="demand_Nm,closed_form_Nm,qp_Nm,closed_form_delta_e,closed_form_phi,qp_delta_e,qp_phi")
    print(f"wrote {out / 'allocation_sweep.csv'}")


if __name__ == "__main__":
    main()
