"""Ghost cells: the seven stencil rows around a grid line, padded past the grid's edges.

A derivative at node ``j`` of an axis reads nodes ``j-3 .. j+3`` (fewer for narrower schemes).
For a line of the last (contiguous) axis, ``outer_rows`` returns those rows for an outer axis as
views into the value array wherever the nodes exist, and as rows of a small ghost buffer where
they do not; ``last_rows`` pads the line itself into a buffer and returns shifted views of it. No
allocation happens here. Past a non-periodic edge the ghost value is the linear extrapolation away
from zero of hj_reachability, ``v0 + sign(v0) * |v0 - v1| * distance`` (the slope is kept, its sign
chosen so the ghost does not approach zero, which keeps spurious sets from entering at the
boundary); a periodic axis wraps around.
"""

import math

import numba as nb

_JIT = dict(cache=True, error_model="numpy", inline="always")


@nb.njit(**_JIT)
def _ghost(edge, inner, distance):
    return edge + math.copysign(abs(edge - inner) * distance, edge)


@nb.njit(**_JIT)
def _outer_row(v, ghost, m, base, stride, j, n, periodic, h, width):
    s = m - 3 if abs(m - 3) <= h else 0
    jj = j + s
    if 0 <= jj < n or periodic:
        off = base + (jj % n) * stride
        return v[off:off + width]
    if jj < 0:
        edge, inner, dist = base, base + stride, -jj
    else:
        edge, inner, dist = base + (n - 1) * stride, base + (n - 2) * stride, jj - n + 1
    row = ghost[m]
    for i in range(width):
        row[i] = _ghost(v[edge + i], v[inner + i], dist)
    return row


@nb.njit(**_JIT)
def outer_rows(v, ghost, base, stride, j, n, periodic, h, width):
    """Rows for an outer axis at node ``j``: ``base`` is the flat index of the line at node 0 of
    this axis, ``stride`` the axis' element stride, ``n`` its node count, ``width`` the line length,
    ``ghost`` a (7, width) buffer of the value dtype."""
    return (_outer_row(v, ghost, 0, base, stride, j, n, periodic, h, width),
            _outer_row(v, ghost, 1, base, stride, j, n, periodic, h, width),
            _outer_row(v, ghost, 2, base, stride, j, n, periodic, h, width),
            _outer_row(v, ghost, 3, base, stride, j, n, periodic, h, width),
            _outer_row(v, ghost, 4, base, stride, j, n, periodic, h, width),
            _outer_row(v, ghost, 5, base, stride, j, n, periodic, h, width),
            _outer_row(v, ghost, 6, base, stride, j, n, periodic, h, width))


@nb.njit(**_JIT)
def last_rows(v, pad, base, n, periodic):
    """Rows for the last axis: the line from ``base`` padded by three nodes each side into ``pad``
    (length n + 6, the value dtype), returned as its seven shifted views."""
    for i in range(n):
        pad[3 + i] = v[base + i]
    for g in range(1, 4):
        if periodic:
            pad[3 - g] = v[base + (-g) % n]
            pad[n + 2 + g] = v[base + (n - 1 + g) % n]
        else:
            pad[3 - g] = _ghost(v[base], v[base + 1], g)
            pad[n + 2 + g] = _ghost(v[base + n - 1], v[base + n - 2], g)
    return (pad[0:n], pad[1:n + 1], pad[2:n + 2], pad[3:n + 3], pad[4:n + 4], pad[5:n + 5], pad[6:n + 6])
