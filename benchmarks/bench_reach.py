"""Benchmark of the reach solver: ``python benchmarks/bench_reach.py [--json] [--case NAME ...]``.

Each case reports the wall time of one solve after compilation (median of ``--repeats``), the
compile time (the first solve minus a compiled one; with a fresh numba cache directory unless
``--warm-cache``), RK steps, grid-point updates per second (points x steps / seconds; each step is
one stage evaluation per RK stage), the peak resident memory of the process (compilation
included) and the peak of the solver's own numpy allocations in units of one value array
(tracemalloc; the design bound is 6). With ``--json`` the last line is a JSON list, one object
per case. Add a case with a function returning a ``Case`` decorated ``@case("name")``.

FLOP count per point and RK stage (a multiply and an add count 2 whether fused or not; abs,
min, max, floor and selects count 0), from the kernel source:
  WENO5, per axis: 6 differences and 6 scalings (12) + 2 one-sided reconstructions of 65 each
  (smoothness indicators 36, three weights 6 with 3 divisions, candidate stencils 14, weighted
  sum and normalisation 9 with 1 division): 142, float32.
  Per axis, float64: costate mean 2, dissipation term 4, CFL bound 2: 8.
  Per point: RK combination 5; the system's Hamiltonian and dissipation bounds: Air3D 63
  (sin/cos polynomial 40, H 15, bounds 8), double integrator 10.
  Air3D: 3 * 150 + 5 + 63 = 518; double integrator: 2 * 150 + 5 + 10 = 315.
The peak used for the fraction is 2 cores x the measured clock x 32 float32 FLOP/cycle (two
256-bit FMA pipes on this Zen 4, which executes AVX-512 as two halves); the clock comes from a
dependent FMA chain (4 cycles latency each).
"""

import argparse
import atexit
import json
import os
import resource
import shutil
import statistics
import sys
import tempfile
import time
import tracemalloc
from typing import Callable, NamedTuple, Optional


def _parse():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true", help="print a JSON list of results as the last line")
    p.add_argument("--case", action="append", help="case to run (repeatable; default: all)")
    p.add_argument("--repeats", type=int, default=5, help="timed solves per case (median reported)")
    p.add_argument("--warm-cache", action="store_true", help="use numba's on-disk cache (compile time = load time)")
    p.add_argument("--no-reference", action="store_true", help="skip the hj_reachability comparison")
    return p.parse_args()


ARGS = _parse() if __name__ == "__main__" else None
if ARGS is not None and not ARGS.warm_cache:
    os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="reach-bench-cache-")  # before numba is imported
    atexit.register(shutil.rmtree, os.environ["NUMBA_CACHE_DIR"], ignore_errors=True)

import numba as nb  # noqa: E402
import numpy as np  # noqa: E402

import reach  # noqa: E402
from reach.systems import Air3D, DoubleIntegrator  # noqa: E402

FLOPS_PER_AXIS = 142 + 8
FLOPS_PER_POINT = 5
FMA_FLOPS_PER_CYCLE = 32


class Case(NamedTuple):
    system: object
    grid: object
    values: np.ndarray
    solve: dict                     # keyword arguments of reach.solve besides system, grid, values
    system_flops: int               # FLOPs of the system's Hamiltonian + dissipation per point
    reference: Optional[Callable] = None  # runs an outside solver: dict(seconds, steps, values, name)


CASES = {}


def case(name):
    def register(fn):
        CASES[name] = fn
        return fn
    return register


@case("air3d")
def air3d():
    grid = reach.Grid([-6, -10, 0], [20, 10, 2 * np.pi], (51, 40, 50), periodic=(2,))
    x, y, _ = grid.mesh()
    values = grid.broadcast(np.hypot(x, y) - 5)
    settings = dict(horizon=2.8, formulation="brt", scheme="weno5", integrator="tvd_rk3", cfl=0.75, dtype="float32")
    return Case(Air3D(), grid, values, settings, 63, _air3d_reference)


@case("dint")
def dint():
    grid = reach.Grid([-1.5, -2.5], [1.5, 2.5], (201, 201))
    x, v = grid.mesh()
    values = grid.broadcast(1 - np.abs(x))
    settings = dict(horizon=None, formulation="viability", scheme="weno5", integrator="tvd_rk3", cfl=0.75,
                    dtype="float32", converge=reach.Convergence(tolerance=1e-4, window=0.5, max_horizon=20.0))
    return Case(DoubleIntegrator(), grid, values, settings, 10)


def _air3d_reference(repeats):
    """hj_reachability on the same problem (float32, WENO5 + TVD-RK3, CFL 0.75), if installed."""
    try:
        import jax
        import jax.numpy as jnp
        import hj_reachability as hj
    except ImportError:
        return None
    grid = hj.Grid.from_lattice_parameters_and_boundary_conditions(
        hj.sets.Box(np.array([-6., -10., 0.]), np.array([20., 10., 2 * np.pi])), (51, 40, 50), periodic_dims=2)
    values = jnp.linalg.norm(grid.states[..., :2], axis=-1) - 5
    settings = hj.SolverSettings.with_accuracy("very_high",
                                               hamiltonian_postprocessor=hj.solver.backwards_reachable_tube)
    dynamics = hj.systems.Air3d()
    run = lambda: hj.step(settings, dynamics, grid, 0., values, -2.8, progress_bar=False).block_until_ready()  # noqa
    start = time.perf_counter()
    out = run()
    first = time.perf_counter() - start
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        out = run()
        times.append(time.perf_counter() - start)
    step = jax.jit(lambda t, v: settings.time_integrator(settings, dynamics, grid, t, v, -2.8))
    t, v, steps = 0.0, values, 0  # count the steps with the same integrator (not timed)
    while t > np.float32(-2.8):  # hj keeps time in float32 and lands on float32(-2.8)
        t, v = step(t, v)
        t, steps = float(t), steps + 1
    from importlib.metadata import version
    return dict(name=f"hj_reachability {version('hj-reachability')} (jax {jax.__version__}, CPU, float32)",
                seconds=statistics.median(times), seconds_min=min(times),
                compile_seconds=first - statistics.median(times), steps=steps, values=np.asarray(out))


def _clock_hz():
    @nb.njit(fastmath={"contract"})
    def chain(n, s):
        for _ in range(n):
            s = s * 0.9999999 + 1e-9
        return s
    chain(10, 1.0)
    n = 100_000_000
    start = time.perf_counter()
    chain(n, 1.0)
    return 4 * n / (time.perf_counter() - start)


def run_case(name, repeats, with_reference):
    c = CASES[name]()
    kwargs = dict(c.solve)
    horizon = kwargs.pop("horizon")
    start = time.perf_counter()
    vf = reach.solve(c.system, c.grid, c.values, horizon, **kwargs)
    first = time.perf_counter() - start
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        vf = reach.solve(c.system, c.grid, c.values, horizon, **kwargs)
        times.append(time.perf_counter() - start)
    seconds = statistics.median(times)
    tracemalloc.start()
    reach.solve(c.system, c.grid, c.values, horizon, **kwargs)
    array_peak = tracemalloc.get_traced_memory()[1] / (c.grid.size * np.dtype(kwargs["dtype"]).itemsize)
    tracemalloc.stop()
    m = vf.metadata
    stages = len(reach.time_integration.TVD_RK[m["integrator"]])
    point_stages = c.grid.size * m["steps"] * stages
    flops = point_stages * (FLOPS_PER_AXIS * c.grid.ndim + FLOPS_PER_POINT + c.system_flops)
    clock = _clock_hz()
    peak = nb.get_num_threads() * clock * FMA_FLOPS_PER_CYCLE
    result = dict(
        case=name, grid=list(c.grid.shape), points=c.grid.size, formulation=m["formulation"], scheme=m["scheme"],
        integrator=m["integrator"], precision=m["dtype"], cfl=m["cfl"], dissipation=m["dissipation"],
        horizon=m["horizon"], converged=m["converged"], seconds=seconds, seconds_min=min(times), seconds_all=times,
        compile_seconds=max(0.0, first - seconds),
        cache="warm" if os.environ.get("NUMBA_CACHE_DIR") is None else "cold",
        steps=m["steps"], point_updates_per_second=c.grid.size * m["steps"] / seconds,
        point_stage_updates_per_second=point_stages / seconds, peak_rss_mb=_peak_rss_mb(),
        solver_array_peak_in_values=round(array_peak, 3), threads=nb.get_num_threads(),
        load_average_1min=os.getloadavg()[0],
        flops_per_point_stage=FLOPS_PER_AXIS * c.grid.ndim + FLOPS_PER_POINT + c.system_flops,
        gflops=flops / seconds / 1e9, clock_ghz=clock / 1e9, peak_gflops_fp32_fma=peak / 1e9,
        fraction_of_peak=flops / seconds / peak)
    if with_reference and c.reference is not None:
        ref = c.reference(repeats)
        if ref is not None:
            mine = vf.values
            result["reference"] = dict(
                name=ref["name"], seconds=ref["seconds"], seconds_min=ref["seconds_min"],
                compile_seconds=ref["compile_seconds"], steps=ref["steps"],
                speedup=ref["seconds"] / seconds, max_abs_difference=float(np.abs(mine - ref["values"]).max()),
                set_disagreements=int(((mine <= 0) != (ref["values"] <= 0)).sum()))
    return result


def _peak_rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(args):
    names = args.case or list(CASES)
    unknown = [n for n in names if n not in CASES]
    if unknown:
        sys.exit(f"unknown case(s) {unknown}; known: {sorted(CASES)}")
    results = []
    for name in names:
        r = run_case(name, args.repeats, not args.no_reference)
        results.append(r)
        line = (f"{name}: grid {r['grid']} {r['precision']} {r['scheme']}+{r['integrator']} cfl {r['cfl']}: "
                f"{r['seconds']:.3f} s (median of {args.repeats}; min {r['seconds_min']:.3f}), "
                f"compile {r['compile_seconds']:.1f} s ({r['cache']} cache), "
                f"{r['steps']} steps to t = -{r['horizon']:.3f}, "
                f"{r['point_updates_per_second'] / 1e6:.1f} M point updates/s, "
                f"{r['gflops']:.1f} GFLOP/s = {100 * r['fraction_of_peak']:.0f}% of {r['peak_gflops_fp32_fma']:.0f}, "
                f"peak RSS {r['peak_rss_mb']:.0f} MB, solver arrays {r['solver_array_peak_in_values']} values")
        print(line)
        if "reference" in r:
            ref = r["reference"]
            print(f"  reference {ref['name']}: {ref['seconds']:.3f} s (min {ref['seconds_min']:.3f}), "
                  f"{ref['steps']} steps -> "
                  f"{ref['speedup']:.1f}x; "
                  f"max |dV| {ref['max_abs_difference']:.2e}, {ref['set_disagreements']} nodes on the other side of 0")
    if args.json:
        print(json.dumps(results))


if __name__ == "__main__":
    main(ARGS)
