"""Ghost cells: the seven stencil rows around a grid line, padded past the grid's edges.

A derivative at node ``j`` of an axis reads nodes ``j-3 .. j+3`` (fewer for narrower schemes).
The solver works on blocks of consecutive lines of the last (contiguous) axis. ``outer_rows``
returns the rows of an outer axis as views into the value array wherever the nodes exist, and as
rows of a small ghost buffer where they do not; ``block_rows`` does the same for the axis whose
nodes are the block's lines; ``last_rows`` pads each line into a buffer and returns shifted views
of it. No allocation happens here. Past a non-periodic edge the ghost value is the linear
extrapolation away from zero of hj_reachability, ``v0 + sign(v0) * |v0 - v1| * distance`` (the
slope is kept, its sign chosen so the ghost does not approach zero, which keeps spurious sets
from entering at the boundary); a periodic axis wraps around.
"""

import math

import numba as nb

_JIT = dict(cache=True, error_model="numpy", inline="always")


@nb.njit(**_JIT)
def _ghost(edge, inner, distance):
    return edge + math.copysign(abs(edge - inner) * distance, edge)


@nb.njit(cache=True, error_model="numpy")
def _extrapolate(v, row, start, edge, inner, distance, width):
    """row[start:start + width] = the ghost values ``distance`` nodes past the edge row at flat
    index ``edge`` (``inner``: the row next to it). Not inlined: the seven rows share its code."""
    for i in range(width):
        row[start + i] = _ghost(v[edge + i], v[inner + i], distance)


@nb.njit(**_JIT)
def _outer_row(v, ghost, m, base, stride, j, n, periodic, h, width):
    s = m - 3 if abs(m - 3) <= h else 0
    jj = j + s
    if 0 <= jj < n or periodic:
        off = base + (jj % n) * stride
        return v[off:off + width]
    if jj < 0:
        _extrapolate(v, ghost[m], 0, base, base + stride, -jj, width)
    else:
        _extrapolate(v, ghost[m], 0, base + (n - 1) * stride, base + (n - 2) * stride, jj - n + 1, width)
    return ghost[m]


@nb.njit(cache=True, error_model="numpy")
def _fill_block_row(v, row, base, first, count, n, periodic, width):
    """row = lines first .. first + count - 1 of the axis (``width`` values each from flat index
    ``base`` at node 0), wrapped around or extrapolated past its edges."""
    for b in range(count):
        jj = first + b
        if 0 <= jj < n or periodic:
            off = base + (jj % n) * width
            for i in range(width):
                row[b * width + i] = v[off + i]
        elif jj < 0:
            _extrapolate(v, row, b * width, base, base + width, -jj, width)
        else:
            _extrapolate(v, row, b * width, base + (n - 1) * width, base + (n - 2) * width, jj - n + 1, width)


@nb.njit(**_JIT)
def _block_row(v, ghost, m, base, j0, count, n, periodic, h, width):
    s = m - 3 if abs(m - 3) <= h else 0
    size = count * width
    if 0 <= j0 + s and j0 + s + count <= n:
        off = base + (j0 + s) * width
        return v[off:off + size]
    _fill_block_row(v, ghost[m], base, j0 + s, count, n, periodic, width)
    return ghost[m][:size]


@nb.njit(**_JIT)
def _seven_rows(row, v, ghost, base, a, b, n, periodic, h, width):
    """The rows m = 0 .. 6 of ``row`` (``_outer_row`` or ``_block_row``) as a tuple."""
    return (row(v, ghost, 0, base, a, b, n, periodic, h, width), row(v, ghost, 1, base, a, b, n, periodic, h, width),
            row(v, ghost, 2, base, a, b, n, periodic, h, width), row(v, ghost, 3, base, a, b, n, periodic, h, width),
            row(v, ghost, 4, base, a, b, n, periodic, h, width), row(v, ghost, 5, base, a, b, n, periodic, h, width),
            row(v, ghost, 6, base, a, b, n, periodic, h, width))


@nb.njit(**_JIT)
def outer_rows(v, ghost, base, stride, j, n, periodic, h, width):
    """Rows for an outer axis at node ``j``: ``base`` is the flat index of the line at node 0 of
    this axis, ``stride`` the axis' element stride, ``n`` its node count, ``width`` the line length,
    ``ghost`` a (7, width) buffer of the value dtype."""
    return _seven_rows(_outer_row, v, ghost, base, stride, j, n, periodic, h, width)


@nb.njit(**_JIT)
def block_rows(v, ghost, base, j0, count, n, periodic, h, width):
    """Rows for the axis just outside the last one, over a block of ``count`` consecutive lines
    starting at its node ``j0`` (the block is ``count * width`` contiguous values, ``width`` the
    line length, which is this axis' stride): row ``m`` holds lines ``j0 + m - 3 ..``, a view
    into ``v`` when they all exist, else filled line by line in ``ghost`` ((7, count * width)).
    ``base`` is the flat index of node 0 of this axis."""
    return _seven_rows(_block_row, v, ghost, base, j0, count, n, periodic, h, width)


@nb.njit(**_JIT)
def last_rows(v, pad, base, n, count, periodic):
    """Rows for the last axis over ``count`` consecutive lines of ``n`` nodes from ``base``: each
    line padded by three nodes each side into ``pad`` (length count * (n + 6), the value dtype),
    returned as the seven shifted views of length count * (n + 6) - 6. Node ``i`` of line ``b``
    is at position ``b * (n + 6) + i`` of the rows (the positions between lines are padding)."""
    for b in range(count):
        src, dst = base + b * n, b * (n + 6)
        for i in range(n):
            pad[dst + 3 + i] = v[src + i]
        for g in range(1, 4):
            if periodic:
                pad[dst + 3 - g] = v[src + (-g) % n]
                pad[dst + n + 2 + g] = v[src + (n - 1 + g) % n]
            else:
                pad[dst + 3 - g] = _ghost(v[src], v[src + 1], g)
                pad[dst + n + 2 + g] = _ghost(v[src + n - 1], v[src + n - 2], g)
    size = count * (n + 6) - 6
    return (pad[0:size], pad[1:size + 1], pad[2:size + 2], pad[3:size + 3], pad[4:size + 4], pad[5:size + 5],
            pad[6:size + 6])
