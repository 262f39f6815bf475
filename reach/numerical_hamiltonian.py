"""The fused stage kernel: upwind derivatives, Lax-Friedrichs Hamiltonian and RK combination.

One pass over the grid computes, per point and without storing any derivative array,

    rate = H(x, (p- + p+)/2) + sum_k alpha_k (p+_k - p-_k) / 2          (Lax-Friedrichs)
    rate = min(rate, 0)                                                  (tube formulations)
    out  = a * u0 + b * v + c * rate

where p-/p+ are the left/right derivatives of ``v`` from the scheme and ``rate`` is dV/dtau for the
backward time tau = -t (value units per time unit), and returns the CFL bound
``max_x sum_k alpha_k(x) / dx_k`` (1 / time unit). ``alpha_k`` is the system's local bound
(``local=True``, local Lax-Friedrichs) or the per-axis grid maximum ``alpha_global``
(Lax-Friedrichs). ``out`` may be ``u0`` (read and written at the same point only), never ``v``.

Work goes by lines of the last (contiguous) axis: stencil rows are views into ``v`` (copies only
in ghost buffers at the edges), derivatives of a line are computed axis by axis into line-sized
scratch, then one loop over the line evaluates the Hamiltonian with the loop over axes unrolled
(``NDIM`` is a compile-time constant), so every inner loop is branch-free over contiguous memory
and LLVM vectorises it. Each thread allocates its scratch once per call; nothing per point.

``stage`` is a template: ``stage_kernel`` binds HAM and DISS (the system's hamiltonian and
dissipation), NDIM, DERIV (the scheme kernel for the value dtype) and HALF (its half-width).
"""

import numba as nb
import numpy as np

from reach.boundary_conditions import last_rows, outer_rows
from reach.finite_differences import upwind
from reach.specialize import specialize

HAM = DISS = NDIM = DERIV = HALF = LINES = None  # bound per specialisation


def stage_lines(first, stop, v, u0, out, a, b, c, shape, strides, periodic, lo, dx, local, alpha_global, tube,
                params):
    """The stage for lines ``first .. stop - 1``; returns their CFL bound."""
    last = NDIM - 1
    n = shape[last]
    ftype = v.dtype
    ghost = np.empty((7, n), ftype)
    pad = np.empty(n + 6, ftype)
    dl = np.empty((NDIM, n), ftype)
    dr = np.empty((NDIM, n), ftype)
    xs = np.empty((NDIM, n))
    ps = np.empty((NDIM, n))
    cfl = np.empty(n)
    rate = np.empty(n)
    idx = np.zeros(NDIM, np.int64)
    inv_dx = 1.0 / dx
    xs_t, ps_t = xs.T, ps.T  # column views by integer index are cheaper than xs[:, i]
    for i in range(n):
        xs[last, i] = lo[last] + i * dx[last]
    bound = 0.0
    for line in range(first, stop):
        rem = line
        base = 0
        for k in range(last - 1, -1, -1):
            idx[k] = rem % shape[k]
            rem //= shape[k]
            base += idx[k] * strides[k]
        for k in range(last):
            rows = outer_rows(v, ghost, base - idx[k] * strides[k], strides[k], idx[k], shape[k],
                              periodic[k], HALF, n)
            DERIV(rows, n, ftype.type(inv_dx[k]), dl[k], dr[k])
            xs[k, :] = lo[k] + idx[k] * dx[k]
        DERIV(last_rows(v, pad, base, n, periodic[last]), n, ftype.type(inv_dx[last]), dl[last], dr[last])
        for i in range(n):  # kept apart: storing ps in the loop below would stop its vectorisation
            for k in range(NDIM):
                ps[k, i] = 0.5 * (np.float64(dl[k, i]) + np.float64(dr[k, i]))
        for i in range(n):
            x = xs_t[i]
            r = HAM(x, ps_t[i], params)
            bound_i = 0.0
            for k in range(NDIM):
                ak = DISS(x, params, k) if local else alpha_global[k]
                r += 0.5 * ak * (np.float64(dr[k, i]) - np.float64(dl[k, i]))
                bound_i += ak * inv_dx[k]
            rate[i] = min(r, 0.0) if tube else r
            cfl[i] = bound_i
        for i in range(n):  # kept apart: this store in the loop above stops its vectorisation
            out[base + i] = a * u0[base + i] + b * v[base + i] + c * rate[i]
        for i in range(n):
            bound = max(bound, cfl[i])
    return bound


def stage(v, u0, out, a, b, c, shape, strides, periodic, lo, dx, local, alpha_global, tube, params, nthreads):
    """Split the lines of the last axis evenly over ``nthreads`` threads (``LINES`` = stage_lines)."""
    nlines = v.size // shape[shape.size - 1]
    bounds = np.zeros(nthreads)
    for t in nb.prange(nthreads):
        bounds[t] = LINES(t * nlines // nthreads, (t + 1) * nlines // nthreads, v, u0, out, a, b, c, shape, strides,
                          periodic, lo, dx, local, alpha_global, tube, params)
    return bounds.max()


def global_alpha(shape, lo, dx, params, out):
    """Per-axis maximum over the grid nodes of the system's dissipation bound (for Lax-Friedrichs)."""
    x = np.empty(NDIM)
    idx = np.zeros(NDIM, np.int64)
    out[:] = 0.0
    total = 1
    for k in range(NDIM):
        total *= shape[k]
    for flat in range(total):
        rem = flat
        for k in range(NDIM - 1, -1, -1):
            idx[k] = rem % shape[k]
            rem //= shape[k]
            x[k] = lo[k] + idx[k] * dx[k]
        for k in range(NDIM):
            out[k] = max(out[k], DISS(x, params, k))


_OPTIONS = dict(error_model="numpy", fastmath={"contract"})


def stage_kernel(system, scheme_name, dtype):
    """The compiled stage kernel for this system's functions, this scheme and this value dtype."""
    scheme = upwind.SCHEMES[scheme_name]
    bindings = dict(HAM=system.hamiltonian, DISS=system.dissipation, NDIM=system.ndim,
                    DERIV=upwind.kernel(scheme_name, dtype), HALF=scheme.half_width)
    lines = specialize(stage_lines, bindings, **_OPTIONS)
    return specialize(stage, dict(LINES=lines), parallel=True, **_OPTIONS)


def global_alpha_kernel(system):
    return specialize(global_alpha, dict(DISS=system.dissipation, NDIM=system.ndim), **_OPTIONS)
