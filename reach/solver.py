"""``solve``: evolve a terminal value backward in time on a grid and return a ValueFunction.

Conventions (all formulations): the terminal condition l(x) is given at t = 0 and the value is
evolved to t = -horizon, as in hj_reachability; see ``reach.formulations`` for the sets each
formulation describes. ``SolverSettings`` is the small data object whose fields choose the
compiled kernels: the upwind scheme, the TVD-RK integrator, the dissipation, the CFL number and
the value precision.

Memory: the solve keeps at most six value-sized arrays: the value, one or two RK buffers, for
``reach_avoid`` the target and the constraint, and when converging the window snapshot. Stored
time slices (``times=``) are outputs on top of that.
"""

import time as _time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass

import numba as nb
import numpy as np

from reach import __version__, convergence, formulations, numerical_hamiltonian, time_integration
from reach.finite_differences import SCHEMES
from reach.specialize import PACKAGE_DIGEST
from reach.value_function import ValueFunction


@dataclass(frozen=True)
class SolverSettings:
    """scheme: ``first_order``, ``eno2``, ``eno3``, ``weno5``; integrator: ``tvd_rk1|2|3``;
    dissipation: ``llf`` (local Lax-Friedrichs: the system's bound at each node, what
    hj_reachability's default amounts to for these systems) or ``lf`` (its maximum over the grid);
    cfl: the CFL number (dt = cfl / max_x sum_k alpha_k / dx_k, recomputed every step); dtype:
    ``float32`` (default; derivatives in float32, Hamiltonian in float64) or ``float64``."""
    scheme: str = "weno5"
    integrator: str = "tvd_rk3"
    dissipation: str = "llf"
    cfl: float = 0.75
    dtype: str = "float32"

    def __post_init__(self):
        if self.scheme not in SCHEMES:
            raise ValueError(f"unknown scheme {self.scheme!r}; choose from {sorted(SCHEMES)}")
        if self.integrator not in time_integration.TVD_RK:
            raise ValueError(f"unknown integrator {self.integrator!r}; choose from {sorted(time_integration.TVD_RK)}")
        if self.dissipation not in ("lf", "llf"):
            raise ValueError("dissipation must be 'lf' or 'llf'")
        if not 0 < self.cfl <= 1:
            raise ValueError("the CFL number must be in (0, 1]")
        if np.dtype(self.dtype) not in (np.float32, np.float64):
            raise ValueError("dtype must be float32 or float64")


def solve(system, grid, values, horizon, formulation="brt", scheme="weno5", integrator="tvd_rk3", cfl=0.75,
          dissipation="llf", dtype="float32", converge=None, constraint=None, times=None, settings=None,
          progress=None):
    """Solve the HJ(I) PDE for ``system`` on ``grid`` from the terminal values ``values`` (at t = 0).

    horizon: time units to integrate backward (the result is V(., -horizon)), or None to run to
    convergence (``converge`` defaults to ``Convergence()``); with both, stop at whichever comes
    first. formulation: ``brs``, ``brt``, ``viability`` or ``reach_avoid`` (then ``values`` is the
    target l and ``constraint`` the constraint g, same shape). times: optional increasing durations
    in (0, horizon] at which to store slices of V (at t = -duration). ``settings`` (a
    SolverSettings) overrides scheme, integrator, cfl, dissipation and dtype. progress: optional
    callable(elapsed, end, steps, change), called after each convergence window (change: the
    window's largest value change) or, without convergence, every 2 % of the horizon (change None).
    Returns a ValueFunction whose ``values`` has the grid's shape and dtype ``dtype``.
    """
    settings = settings or SolverSettings(scheme, integrator, dissipation, float(cfl), np.dtype(dtype).name)
    form = formulations.FORMULATIONS.get(formulation)
    if form is None:
        raise ValueError(f"unknown formulation {formulation!r}; choose from {sorted(formulations.FORMULATIONS)}")
    if system.ndim != grid.ndim:
        raise ValueError(f"a {system.ndim}-D system on a {grid.ndim}-D grid")
    if horizon is None and converge is None:
        converge = convergence.Convergence()
    if horizon is not None and not horizon > 0:
        raise ValueError("horizon must be positive (time units backward from t = 0)")
    end = horizon if horizon is not None else converge.max_horizon
    times = np.asarray([] if times is None else times, dtype=np.float64)
    if times.size and (np.any(np.diff(times) <= 0) or times[0] <= 0 or times[-1] > end):
        raise ValueError("times must increase within (0, horizon]")

    ftype = np.dtype(settings.dtype).type
    u = _grid_array(grid, values, ftype, "values", copy=True)
    if form.reach_avoid:
        if constraint is None:
            raise ValueError("reach_avoid needs constraint= (the g of the set to stay in, {g <= 0})")
        target = u.copy()
        g = _grid_array(grid, constraint, ftype, "constraint", copy=False)
        np.maximum(u, g, out=u)
    elif constraint is not None:
        raise ValueError(f"constraint= only applies to reach_avoid, not {formulation}")

    stage = _bind_stage(system, grid, settings, form.tube)
    stages = time_integration.TVD_RK[settings.integrator]
    scratch = [np.empty(grid.size, ftype) for _ in range(max(1, len(stages) - 1))]
    snapshot = u.ravel().copy() if converge is not None else None
    flat = u.ravel()

    elapsed, steps, converged, window_start, reported = 0.0, 0, None, 0.0, 0.0
    slices, slice_times = [], []
    started = _time.perf_counter()
    while elapsed < end:
        next_stop = times[len(slices)] if len(slices) < times.size else end
        if converge is not None:
            next_stop = min(next_stop, window_start + converge.window)
        dt = time_integration.step(stage, flat, scratch, stages, settings.cfl, next_stop - elapsed)
        elapsed = next_stop if next_stop - elapsed - dt <= 1e-12 * end else elapsed + dt
        steps += 1
        if form.reach_avoid:
            formulations.reach_avoid_projection(flat, target.ravel(), g.ravel())
        if len(slices) < times.size and elapsed >= times[len(slices)]:
            slices.append(u.copy())
            slice_times.append(-elapsed)
        if progress is not None and converge is None and elapsed >= reported + 0.02 * end:
            reported = elapsed
            progress(elapsed, end, steps, None)
        if converge is not None and elapsed >= window_start + converge.window:
            change = convergence.max_abs_difference(flat, snapshot, max(1, min(flat.size, 8 * nb.get_num_threads())))
            if progress is not None:
                progress(elapsed, end, steps, float(change))
            if change < converge.tolerance:
                converged = True
                break
            snapshot[:] = flat
            window_start = elapsed
    if converge is not None and converged is None:
        converged = False
    wall = _time.perf_counter() - started

    metadata = dict(
        formulation=formulation, set="V >= 0" if form.set_sign > 0 else "V <= 0", **asdict(settings),
        horizon=elapsed, requested_horizon=horizon, converged=converged,
        convergence=None if converge is None else asdict(converge), steps=steps,
        system=dict(name=system.name, **system.parameters), code_version=f"{__version__}+{PACKAGE_DIGEST[:12]}")
    return ValueFunction(grid, u, metadata, times=np.array(slice_times) if slices else None,
                         slices=np.stack(slices) if slices else None, wall_seconds=wall)


def _grid_array(grid, array, ftype, name, copy):
    array = np.asarray(array)
    if array.shape != grid.shape:
        raise ValueError(f"{name} of shape {array.shape} do not match the grid {grid.shape}")
    out = np.array(array, dtype=ftype, order="C", copy=True if copy else None)
    if not np.all(np.isfinite(out)):
        raise ValueError(f"{name} must be finite")
    return out


_POOL = {}  # numba's thread count -> the threads that run all block ranges but the caller's


def _stage_pool(threads):
    """The process's pool of `threads` - 1 stage threads (idle between solves, like numba's own)."""
    if threads not in _POOL:
        _POOL[threads] = ThreadPoolExecutor(max(1, threads - 1), thread_name_prefix="reach-stage")
    return _POOL[threads]


def _bind_stage(system, grid, settings, tube):
    """The stage with the grid, system and formulation arguments bound: stage(v, u0, out, a, b,
    c) -> CFL bound, the blocks split evenly over numba's thread count (NUMBA_NUM_THREADS) of
    threads, this one among them."""
    threads = nb.get_num_threads()
    pool = _stage_pool(threads)
    kernel = numerical_hamiltonian.stage_kernel(system, settings.scheme, np.dtype(settings.dtype).type)
    local = settings.dissipation == "llf"
    alpha = np.zeros(grid.ndim)
    if not local:
        numerical_hamiltonian.global_alpha_kernel(system)(grid.shape_array, grid.lo, grid.spacing, system.params, alpha)
    ranges, per_plane, lines = numerical_hamiltonian.block_ranges(grid.shape, numerical_hamiltonian.BLOCK_NODES,
                                                                  threads)
    fixed = (grid.shape_array, grid.strides_array, grid.periodic_array, grid.lo, grid.spacing, local, alpha, tube,
             system.params, per_plane, lines)
    (first, stop), others = ranges[0], ranges[1:]

    def stage(v, u0, out, a, b, c):
        running = [pool.submit(kernel, lo, hi, v, u0, out, a, b, c, *fixed) for lo, hi in others]
        bound = kernel(first, stop, v, u0, out, a, b, c, *fixed)
        for future in running:
            bound = max(bound, future.result())
        return bound

    return stage
