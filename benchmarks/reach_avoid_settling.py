"""Does the reach-avoid fast problem settle? The change of the value over one window late
in the solve, and the basin's share of the grid, per upwind scheme (float64).

    NUMBA_NUM_THREADS=1 python benchmarks/reach_avoid_settling.py [--scheme weno5 ...]

A reach-avoid value is non-increasing in backward time and stops changing once every
trajectory has ended (about 100 to 200 s for a 3,000 ft ceiling), so a scheme that keeps
changing it late, or grows the basin, is wrong there. Prints one JSON object per scheme.
"""

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

import reach
from testbed import envelope
from testbed.scenario import load

INTEGRATOR = {"first_order": "tvd_rk1", "eno2": "tvd_rk2", "eno3": "tvd_rk3", "weno5": "tvd_rk3"}


def fast_problem(scenario_path):
    return envelope.fast_reach_avoid(envelope.Problem.from_scenario(load(scenario_path)))


def settle(scheme, system, grid, target, constraint, late_s, window_s):
    values = {}
    for horizon in (late_s, late_s + window_s):
        vf = reach.solve(system, grid, target, horizon, formulation="reach_avoid", constraint=constraint,
                         scheme=scheme, integrator=INTEGRATOR[scheme], dtype="float64")
        values[horizon] = vf.values
    change = np.abs(values[late_s + window_s] - values[late_s])
    return dict(scheme=scheme, late_s=late_s, window_s=window_s, max_change=float(change.max()),
                nodes_changing_more_than_1e_3=int((change > 1e-3).sum()),
                basin_fraction=float((values[late_s + window_s] <= 0).mean()))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scheme", action="append", choices=sorted(INTEGRATOR))
    parser.add_argument("--late-s", type=float, default=300.0)
    parser.add_argument("--window-s", type=float, default=5.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "settling.toml"
        path.write_text("[flight_domain]\nmax_altitude_ft = 3000\n[envelope]\nfast_grid = [21, 21, 21]\n")
        problem = fast_problem(path)
    for scheme in args.scheme or ["first_order", "eno2", "weno5"]:
        print(json.dumps(settle(scheme, *problem, args.late_s, args.window_s)))


if __name__ == "__main__":
    main()
