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

Work goes by blocks of consecutive lines of the last (contiguous) axis, taken along the axis
before it (about ``BLOCK_NODES`` nodes, so the vector loops run full SIMD iterations: a 30-node
line leaves most of a 16-lane loop to its scalar remainder): stencil rows are views into ``v``
(copies only in ghost buffers at the edges), derivatives of a block are computed axis by axis
into block-sized scratch, then the system's block functions (``reach.dynamics``; by default
its pointwise functions at each node) give H and alpha, and one loop over the block assembles
the rate with the loop over axes unrolled (``NDIM`` is a compile-time constant). Every inner
loop is branch-free over contiguous memory and LLVM vectorises it. Each thread allocates its
scratch once per call; nothing per point.

``stage_blocks`` is a template: ``stage_kernel`` binds HBLOCK and ABLOCK (the system's block
Hamiltonian and dissipation), NDIM, DERIV (the scheme kernel for the value dtype) and HALF (its
half-width). The compiled kernel releases the GIL, and the solver runs even ranges of blocks
(``block_ranges``) in as many threads: a numba ``prange`` wrapper around it would compile the
whole kernel again inside its parallel region, about doubling the compile time of every
(system, scheme, dtype).
"""

import numpy as np

from reach.boundary_conditions import block_rows, last_rows, outer_rows
from reach.finite_differences import upwind
from reach.specialize import specialize

HAM = DISS = NDIM = DERIV = HALF = HBLOCK = ABLOCK = None  # bound per specialisation
BLOCK_NODES = 256  # the solver's block size: a few full SIMD iterations per loop, the scratch in L1


def pointwise_hamiltonian(idx, count, n, xs, ps, params, work, out):
    """The default block Hamiltonian: the system's ``hamiltonian`` (HAM) at each node."""
    xs_t, ps_t = xs.T, ps.T  # column views by integer index are cheaper than xs[:, i]
    for i in range(count * n):
        out[i] = HAM(xs_t[i], ps_t[i], params)


def pointwise_dissipation(idx, count, n, xs, params, out):
    """The default block dissipation: the system's ``dissipation`` (DISS) at each node and axis."""
    xs_t = xs.T
    for i in range(count * n):
        for k in range(NDIM):
            out[k, i] = DISS(xs_t[i], params, k)


def block_ranges(shape, target, parts):
    """The stage's blocks split into ``parts`` even ranges: ([(first, stop), ...], blocks per
    plane, lines per block). The lines of the last axis are taken in blocks of consecutive
    lines along the axis before it (the whole line when the grid is 1-D), about ``target``
    nodes per block, split evenly; empty ranges are left out."""
    n = int(shape[-1])
    n_mid = int(shape[-2]) if len(shape) > 1 else 1
    per_plane = (n_mid + max(1, target // n) - 1) // max(1, target // n)
    lines = (n_mid + per_plane - 1) // per_plane
    nblocks = int(np.prod(shape[:-2], dtype=np.int64)) * per_plane
    ranges = [(t * nblocks // parts, (t + 1) * nblocks // parts) for t in range(parts)]
    return [r for r in ranges if r[1] > r[0]], per_plane, lines


def stage_blocks(first, stop, v, u0, out, a, b, c, shape, strides, periodic, lo, dx, local, alpha_global, tube,
                 params, per_plane, lines):
    """The stage for blocks ``first .. stop - 1`` (``lines`` lines each, ``per_plane`` blocks per
    plane of the last two axes); returns their CFL bound."""
    last = NDIM - 1
    mid = max(last - 1, 0)
    n = shape[last]
    n_mid = shape[mid] if NDIM > 1 else 1
    width = lines * n
    ftype = v.dtype
    ghost = np.empty((7, width), ftype)
    pad = np.empty(lines * (n + 6), ftype)
    dl = np.empty((NDIM, width), ftype)
    dr = np.empty((NDIM, width), ftype)
    dl_pad = np.empty(lines * (n + 6), ftype)
    dr_pad = np.empty(lines * (n + 6), ftype)
    xs = np.empty((NDIM, width))
    ps = np.empty((NDIM, width))
    work = np.empty((NDIM, width))
    alpha = np.empty((NDIM, width))
    cfl = np.empty(width)
    rate = np.empty(width)
    idx = np.zeros(NDIM, np.int64)
    inv_dx = 1.0 / dx
    for line in range(lines):
        for i in range(n):
            xs[last, line * n + i] = lo[last] + i * dx[last]
    if not local:
        for k in range(NDIM):
            alpha[k, :] = alpha_global[k]
    bound = 0.0
    for block in range(first, stop):
        rem = block // per_plane
        j0 = (block % per_plane) * lines
        count = min(lines, n_mid - j0)
        size = count * n
        base = j0 * n  # flat index of the block's first node
        for k in range(mid - 1, -1, -1):
            idx[k] = rem % shape[k]
            rem //= shape[k]
            base += idx[k] * strides[k]
        if NDIM > 1:
            idx[mid] = j0
            for line in range(count):
                xs[mid, line * n:(line + 1) * n] = lo[mid] + (j0 + line) * dx[mid]
        for k in range(NDIM):  # one call site of DERIV: it is large once inlined and vectorised
            if k < mid:
                rows = outer_rows(v, ghost, base - idx[k] * strides[k], strides[k], idx[k], shape[k], periodic[k],
                                  HALF, size)
                xs[k, :size] = lo[k] + idx[k] * dx[k]
            elif k < last:
                rows = block_rows(v, ghost, base - j0 * n, j0, count, n_mid, periodic[mid], HALF, n)
            else:
                rows = last_rows(v, pad, base, n, count, periodic[last])
            m = size if k < last else count * (n + 6) - 6
            DERIV(rows, m, ftype.type(inv_dx[k]), dl[k] if k < last else dl_pad, dr[k] if k < last else dr_pad)
        for line in range(count):
            for i in range(n):
                dl[last, line * n + i] = dl_pad[line * (n + 6) + i]
                dr[last, line * n + i] = dr_pad[line * (n + 6) + i]
        for k in range(NDIM):
            for i in range(size):
                ps[k, i] = 0.5 * (np.float64(dl[k, i]) + np.float64(dr[k, i]))
        HBLOCK(idx, count, n, xs, ps, params, work, rate)
        if local:
            ABLOCK(idx, count, n, xs, params, alpha)
        for i in range(size):
            r = rate[i]
            bound_i = 0.0
            for k in range(NDIM):
                r += 0.5 * alpha[k, i] * (np.float64(dr[k, i]) - np.float64(dl[k, i]))
                bound_i += alpha[k, i] * inv_dx[k]
            rate[i] = min(r, 0.0) if tube else r
            cfl[i] = bound_i
        for i in range(size):  # kept apart: this store in the loop above stops its vectorisation
            out[base + i] = a * u0[base + i] + b * v[base + i] + c * rate[i]
        for i in range(size):
            bound = max(bound, cfl[i])
    return bound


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
    """The compiled stage_blocks for this system's functions, this scheme and this value dtype
    (called without the GIL, from one thread per block range)."""
    scheme = upwind.SCHEMES[scheme_name]
    pointwise = dict(HAM=system.hamiltonian, DISS=system.dissipation, NDIM=system.ndim)
    hblock = system.block_hamiltonian or specialize(pointwise_hamiltonian, pointwise, inline="always", **_OPTIONS)
    ablock = system.block_dissipation or specialize(pointwise_dissipation, pointwise, inline="always", **_OPTIONS)
    bindings = dict(HBLOCK=hblock, ABLOCK=ablock, NDIM=system.ndim, DERIV=upwind.kernel(scheme_name, dtype),
                    HALF=scheme.half_width)
    return specialize(stage_blocks, bindings, nogil=True, **_OPTIONS)


def global_alpha_kernel(system):
    return specialize(global_alpha, dict(DISS=system.dissipation, NDIM=system.ndim), **_OPTIONS)
