"""Ghost cells: gather a stencil of rows around a grid line, padding past the grid's edges.

A derivative stencil of half-width ``h`` at node ``j`` of an axis needs nodes ``j-h .. j+h``.
``gather_rows`` copies them, for a whole line of the last (contiguous) axis at once, into rows
``R[0 .. 2h]`` of a float64 scratch array, so the derivative kernels read plain contiguous rows.
Past a non-periodic edge the ghost value is the linear extrapolation away from zero used by
hj_reachability (``v0 + sign(v0) * |v0 - v1| * distance``: the slope is kept, its sign chosen so
the ghost does not approach zero, which keeps spurious sets from entering at the boundary); a
periodic axis wraps around. No allocation happens here.
"""

import math

import numba as nb

_JIT = dict(cache=True, error_model="numpy", inline="always")


@nb.njit(**_JIT)
def _ghost(edge, inner, distance):
    return edge + math.copysign(abs(edge - inner) * distance, edge)


@nb.njit(**_JIT)
def gather_rows(v, base, stride, j, n, periodic, h, width, rows):
    """Rows ``m = 0..2h`` hold node ``j + m - h`` of an outer axis, for ``width`` points of the line.

    ``base`` is the flat index of the line's first point at node 0 of this axis, ``stride`` the
    axis' element stride and ``n`` its node count.
    """
    for m in range(2 * h + 1):
        jj = j + m - h
        if 0 <= jj < n or periodic:
            off = base + (jj % n) * stride
            for i in range(width):
                rows[m, i] = v[off + i]
        else:
            if jj < 0:
                edge, inner, dist = base, base + stride, -jj
            else:
                edge, inner, dist = base + (n - 1) * stride, base + (n - 2) * stride, jj - n + 1
            for i in range(width):
                rows[m, i] = _ghost(v[edge + i], v[inner + i], dist)


@nb.njit(**_JIT)
def gather_last(v, base, n, periodic, h, rows):
    """Rows ``m = 0..2h`` hold the line shifted by ``m - h`` nodes along the last axis itself."""
    for m in range(2 * h + 1):
        s = m - h
        lo = max(0, -s)
        hi = min(n, n - s)
        for i in range(lo, hi):
            rows[m, i] = v[base + i + s]
        for i in range(0, lo):
            if periodic:
                rows[m, i] = v[base + (i + s) % n]
            else:
                rows[m, i] = _ghost(v[base], v[base + 1], -(i + s))
        for i in range(hi, n):
            if periodic:
                rows[m, i] = v[base + (i + s) % n]
            else:
                rows[m, i] = _ghost(v[base + n - 1], v[base + n - 2], i + s - n + 1)
