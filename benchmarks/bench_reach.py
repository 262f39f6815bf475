"""Benchmark of the reach solver: ``python benchmarks/bench_reach.py [--json] [--case NAME ...]``.

Each case reports the wall time of one solve after compilation (median of ``--repeats``), the
compile time (the first solve minus a compiled one; with a fresh numba cache directory unless
``--warm-cache``), RK steps, grid-point updates per second (points x steps / seconds; each step is
one stage evaluation per RK stage), the peak resident memory of the process (compilation
included) and the peak of the solver's own numpy allocations in units of one value array
(tracemalloc; the design bound is 6). With ``--json`` each case prints one JSON object on one
line as it finishes, so a run of one case ends with its object. Add a case with a function
returning a ``Case`` decorated ``@case("name")``.

The envelope cases (issue 4's Performance section) run what ``testbed.envelope`` runs:
``fast-paper`` (the paper's fast problem, 30^3, 5 x 5 controls, T = 6 s) and ``slow-paper``
(30^4, T = 20 s, after a real fast solve for its pseudo-controls) time the one ``reach.solve``
call of that problem, intercepted from ``envelope.compute``; ``reach-avoid`` times one
``envelope.compute`` at 30^3 and 30^4 (seconds: the fast plus the slow stage, to
convergence; wall_seconds adds the set-up); ``sixd`` one ``envelope.compute_sixd`` at 15^6.
compile_seconds is a first pass over the same case at 8 points per axis (6 on most axes
for sixd) minus a second one. The real grid is measured after that (median of --repeats
when one solve takes under 10 s, else once). ``--grid N`` or ``--grid N,N,...``
(repeatable: one per problem of the case, fast then slow) overrides the grids;
``--scenario`` the scenario (default: the schema's defaults, the paper's flight domain).
The paper cases and sixd also report the solve's process CPU time (all threads; on a shared machine the
wall time includes waiting for a core), sixd the nodes inside its basin (V <= 0), and with ``--pointwise`` the same solve with the
system's pointwise functions in place of its block functions (the solver's generic path, the
one every step took before the block functions), its time and its difference (max |dV| and the
nodes on the other side of 0; both 0 when the block functions equal the pointwise ones).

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
import copy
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
    p.add_argument("--grid", action="append", help="envelope cases: grid of the case's next problem (N or N,N,...)")
    p.add_argument("--scenario", help="envelope cases: scenario file (default: the schema's defaults)")
    p.add_argument("--pointwise", action="store_true",
                   help="paper cases and sixd: also solve with the system's pointwise functions (no block functions)")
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
        cache="cold" if ARGS is not None and not ARGS.warm_cache else "warm",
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


# The envelope cases ------------------------------------------------------------------------------

class EnvelopeCase(NamedTuple):
    formulation: str
    grids: dict            # scenario [envelope] grid keys -> default sizes, in solve order
    target_seconds: float
    target_peak_rss_mb: Optional[float] = None


ENVELOPE_CASES = {
    "fast-paper": EnvelopeCase("paper", {"fast_grid": [30] * 3}, 0.2),
    "slow-paper": EnvelopeCase("paper", {"slow_grid": [30] * 4}, 30.0),
    "reach-avoid": EnvelopeCase("reach-avoid", {"fast_grid": [30] * 3, "slow_grid": [30] * 4}, 120.0),
    "sixd": EnvelopeCase("reach-avoid", {"sixd_grid": [15] * 6}, 1800.0, 12 * 1024.0),
}


class _Enough(Exception):
    pass


def _envelope_problem(case, scenario_path, grids):
    """The envelope Problem of a case: the scenario with the case's formulation and grids."""
    import dataclasses

    from testbed import envelope, scenario
    problem = envelope.Problem.from_scenario(scenario.load(scenario_path or _default_scenario()))
    spec = dict(problem.spec, formulation=case.formulation, sixd_grid=[])
    spec.update(grids)
    return dataclasses.replace(problem, spec=spec)


def _default_scenario():
    path = os.path.join(tempfile.mkdtemp(prefix="bench-envelope-"), "default.toml")
    with open(path, "w") as f:
        f.write("# the schema's defaults\n")
    atexit.register(shutil.rmtree, os.path.dirname(path), ignore_errors=True)
    return path


def _quiet(message):
    print(message, file=sys.stderr)


def _intercepted(problem, count):
    """The first `count` reach.solve calls envelope.compute makes for `problem`, as (args,
    kwargs): the earlier ones are solved, the last only recorded, and compute stopped there."""
    from testbed import envelope
    calls, real = [], reach.solve

    def solve(*a, **k):
        calls.append((a, {name: v for name, v in k.items() if name != "progress"}))
        if len(calls) == count:
            raise _Enough
        return real(*a, **k)

    reach.solve = solve
    try:
        envelope.compute(problem, _quiet)
    except _Enough:
        pass
    finally:
        reach.solve = real
    return calls[count - 1]


def _timed_solves(a, k, repeats):
    """(median wall seconds, median process CPU seconds, value function) of repeated solves
    (once when a solve takes over 10 s). CPU time counts every thread; on a shared machine it
    shows what the solve costs apart from the wait for a core."""
    times, cpu = [], []
    while len(times) < repeats and (not times or times[0] <= 10.0):
        start, start_cpu = time.perf_counter(), time.process_time()
        vf = reach.solve(*a, **k)
        times.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return statistics.median(times), statistics.median(cpu), vf


def _measure(name, problem, repeats, pointwise=False):
    """{problem: (seconds, value function, extra)} of one measurement of the case on `problem`.
    paper cases: the one reach.solve call of that problem, median of repeats (once when a
    solve takes over 10 s), extra = CPU seconds and, with `pointwise`, the same solve with the
    system's pointwise functions (the solver's generic path) against it; reach-avoid: one
    envelope.compute, its fast and slow stage times; sixd: one envelope.compute_sixd."""
    from testbed import envelope
    if name == "reach-avoid":
        env = envelope.compute(problem, _quiet)
        return {"fast": (env.meta["timings"]["fast_s"], env.fast, {}),
                "slow": (env.meta["timings"]["slow_s"], env.slow, {})}
    if name == "sixd":
        cpu = time.process_time()
        vf, seconds = envelope.compute_sixd(problem, _quiet)
        extra = dict(cpu_seconds=time.process_time() - cpu, inside_nodes=int((vf.values <= 0).sum()))  # inside: V <= 0
        if pointwise:
            cpu = time.process_time()
            p_vf, p_seconds = _sixd_pointwise(problem)
            extra["pointwise"] = dict(seconds=p_seconds, cpu_seconds=time.process_time() - cpu,
                                      speedup=p_seconds / seconds,
                                      max_abs_difference=float(np.abs(vf.values - p_vf.values).max()),
                                      set_disagreements=int(((vf.values <= 0) != (p_vf.values <= 0)).sum()))
        return {"sixd": (seconds, vf, extra)}
    a, k = _intercepted(problem, 1 if name == "fast-paper" else 2)
    seconds, cpu, vf = _timed_solves(a, k, repeats)
    extra = dict(cpu_seconds=cpu)
    if pointwise:
        system = copy.copy(a[0])
        system.block_hamiltonian = system.block_dissipation = None
        reach.solve(system, a[1], a[2], 1e-3, **k)  # compile the generic kernel outside the timing
        p_seconds, p_cpu, p_vf = _timed_solves((system,) + tuple(a[1:]), k, repeats)
        sense = 1.0 if vf.metadata["set"] == "V >= 0" else -1.0
        extra["pointwise"] = dict(seconds=p_seconds, cpu_seconds=p_cpu, speedup=p_seconds / seconds,
                                  max_abs_difference=float(np.abs(vf.values - p_vf.values).max()),
                                  set_disagreements=int(((sense * vf.values >= 0) != (sense * p_vf.values >= 0)).sum()))
    return {name.split("-")[0]: (seconds, vf, extra)}


def _sixd_pointwise(problem):
    """envelope.compute_sixd with the 6D system's pointwise functions only (the solver's
    generic path, the baseline of its block functions): (value function, seconds)."""
    from testbed import envelope

    class Pointwise(envelope.SixDRLV):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.block_hamiltonian = self.block_dissipation = None

    envelope.SixDRLV, block = Pointwise, envelope.SixDRLV
    try:
        return envelope.compute_sixd(problem, _quiet)
    finally:
        envelope.SixDRLV = block


def _grid_override(texts, case):
    grids = dict(case.grids)
    for key, text in zip(case.grids, texts or []):
        sizes = [int(v) for v in text.split(",")]
        grids[key] = sizes * len(case.grids[key]) if len(sizes) == 1 else sizes
    return grids


def run_envelope_case(name, grid_texts, repeats, scenario_path, pointwise=False):
    case = ENVELOPE_CASES[name]
    load_start = os.getloadavg()[0]
    tiny = _envelope_problem(case, scenario_path, {k: [6, 8, 8, 6, 6, 6] if k == "sixd_grid" else [8] * len(v)
                                                   for k, v in case.grids.items()})
    passes = []
    for _ in range(2):  # the first pass compiles (system set-up and solver kernels), the second does not
        start = time.perf_counter()
        _measure(name, tiny, 1, pointwise)
        passes.append(time.perf_counter() - start)
    start = time.perf_counter()
    measured = _measure(name, _envelope_problem(case, scenario_path, _grid_override(grid_texts, case)), repeats,
                        pointwise)
    wall = time.perf_counter() - start
    problems = {}
    for key, (seconds, vf, extra) in measured.items():
        m = vf.metadata
        problems[key] = dict(grid=list(vf.grid.shape), points=vf.grid.size, seconds=seconds, **extra, steps=m["steps"],
                             horizon=m["horizon"], converged=m["converged"], scheme=m["scheme"],
                             integrator=m.get("integrator"), precision=m["dtype"], cfl=m.get("cfl"),
                             marched_in=m.get("marched_in"), point_updates_per_second=vf.grid.size * m["steps"] / seconds)
    seconds = sum(p["seconds"] for p in problems.values())
    one = next(iter(problems.values())) if len(problems) == 1 else None
    peak = _peak_rss_mb()
    return dict(case=name, formulation=case.formulation,
                grid=one["grid"] if one else {k: p["grid"] for k, p in problems.items()},
                points=sum(p["points"] for p in problems.values()), seconds=seconds,
                compile_seconds=max(0.0, passes[0] - passes[1]), wall_seconds=wall,
                cache="cold" if ARGS is not None and not ARGS.warm_cache else "warm",
                steps=sum(p["steps"] for p in problems.values()),
                point_updates_per_second=sum(p["points"] * p["steps"] for p in problems.values()) / seconds,
                peak_rss_mb=peak, problems=problems, threads=nb.get_num_threads(),
                load_average_1min_start=load_start, load_average_1min=os.getloadavg()[0],
                target_seconds=case.target_seconds, meets_time_target=seconds <= case.target_seconds,
                target_peak_rss_mb=case.target_peak_rss_mb,
                meets_memory_target=None if case.target_peak_rss_mb is None else peak <= case.target_peak_rss_mb)


def main(args):
    names = args.case or list(CASES)
    unknown = [n for n in names if n not in CASES and n not in ENVELOPE_CASES]
    if unknown:
        sys.exit(f"unknown case(s) {unknown}; known: {sorted(CASES) + sorted(ENVELOPE_CASES)}")
    for name in names:
        if name in ENVELOPE_CASES:
            r = run_envelope_case(name, args.grid, args.repeats, args.scenario, args.pointwise)
            print(f"{name}: grid {r['grid']}: {r['seconds']:.3f} s after compilation (target {r['target_seconds']} s), "
                  f"compile {r['compile_seconds']:.1f} s ({r['cache']} cache), {r['steps']} steps, "
                  f"{r['point_updates_per_second'] / 1e6:.1f} M point updates/s, peak RSS {r['peak_rss_mb']:.0f} MB, "
                  f"{r['threads']} threads, load {r['load_average_1min']:.2f}")
            for key, p in r["problems"].items():
                if "cpu_seconds" in p:
                    print(f"  {key}: {p['cpu_seconds']:.3f} s CPU (all threads)")
                if "pointwise" in p:
                    q = p["pointwise"]
                    print(f"  {key} with the pointwise functions: {q['seconds']:.3f} s ({q['cpu_seconds']:.3f} s CPU), "
                          f"{q['speedup']:.1f}x slower; max |dV| {q['max_abs_difference']:.2e}, "
                          f"{q['set_disagreements']} nodes on the other side of 0")
            if args.json:
                print(json.dumps(r), flush=True)
            continue
        r = run_case(name, args.repeats, not args.no_reference)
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
            print(json.dumps(r), flush=True)


if __name__ == "__main__":
    main(ARGS)
