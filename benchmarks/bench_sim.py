"""Simulation speed: raw JSBSim steps of the RLV, the wrapper's stepping, and the
point-mass right-hand side, measured side by side in one run.

    python benchmarks/bench_sim.py --json

Each figure is the median over --repeats timed repeats, after a warm-up (numba
compilation, JSBSim loading) that is not timed. Prints one JSON object as its last line.
"""

import argparse
import json
import math
import statistics
import time

import numba as nb
import numpy as np

from testbed.pointmass import make_params, rhs, rhs_batch, derivatives
from testbed.sim import RLVSim
from testbed.units import FPS_PER_KT
from testbed.vehicle import load_vehicle

STATE0 = [8000.0, -20000.0, 0.0, 230 * FPS_PER_KT, math.radians(-9.0), 0.0]


def _median_rate(fn, count, repeats):
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        rates.append(count / (time.perf_counter() - t0))
    return statistics.median(rates)


def bench_steps(steps, repeats, raw):
    """Steps per second of a fresh flight: raw=True times fdm.run() alone (commands fixed,
    nothing else: JSBSim's own stepping); raw=False times RLVSim.step() (the JSBSim step
    plus reading the runway-frame state and the contacts every step)."""
    def run():
        sim = RLVSim(STATE0, alpha0=math.radians(6.0))
        step = sim.fdm.run if raw else sim.step
        t0 = time.perf_counter()
        for _ in range(steps):
            step()
        return time.perf_counter() - t0
    run()
    return statistics.median(steps / run() for _ in range(repeats))


@nb.njit(cache=True)
def _rhs_loop(p, state, n):
    acc = 0.0
    for k in range(n):
        d = derivatives(p, state[0], state[3], state[4] + 1e-9 * k, state[5], 0.1, 0.2, -5.0, 3.0)
        acc += d[3]
    return acc


def bench_pointmass(n_single, n_batch, repeats):
    params = make_params(load_vehicle())
    state = np.array(STATE0)
    _rhs_loop(params, state, 10)
    rhs(params, state, 0.1, 0.2, -5.0, 3.0)
    single_numba = _median_rate(lambda: _rhs_loop(params, state, n_single), n_single, repeats)
    n_py = max(n_single // 100, 1000)

    def python_calls():
        for _ in range(n_py):
            rhs(params, state, 0.1, 0.2, -5.0, 3.0)
    single_python = _median_rate(python_calls, n_py, repeats)
    rng = np.random.default_rng(0)
    states = np.tile(state, (n_batch, 1)) + rng.normal(0.0, 1.0, (n_batch, 6)) * [500, 500, 500, 20, 0.05, 0.5]
    controls = np.column_stack([rng.uniform(0, 0.35, n_batch), rng.uniform(-1, 1, n_batch)])
    winds = rng.normal(0.0, 10.0, (n_batch, 2))
    rhs_batch(params, states[:10], controls[:10], winds[:10])
    batch = _median_rate(lambda: rhs_batch(params, states, controls, winds), n_batch, repeats)
    return single_numba, single_python, batch


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print only the JSON result line")
    parser.add_argument("--steps", type=int, default=12000, help="JSBSim steps per repeat (12,000 = 100 s of flight)")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    raw = bench_steps(args.steps, args.repeats, raw=True)
    wrapped = bench_steps(args.steps, args.repeats, raw=False)
    single_numba, single_python, batch = bench_pointmass(2_000_000, 1_000_000, args.repeats)
    result = {
        "case": "sim",
        "jsbsim_raw_steps_per_second": round(raw),
        "wrapper_steps_per_second": round(wrapped),
        "wrapper_fraction_of_raw": round(wrapped / raw, 3),
        "pointmass_rhs_per_second_single_numba": round(single_numba),
        "pointmass_rhs_per_second_single_python_call": round(single_python),
        "pointmass_rhs_per_second_vectorised": round(batch),
        "numba_threads": nb.get_num_threads(),
        "repeats": args.repeats,
        "statistic": "median",
    }
    if not args.json:
        for k, v in result.items():
            print(f"{k:45s} {v}")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
