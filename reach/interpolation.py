"""Compiled multilinear interpolation of a grid function and of the interpolant's gradient.

All kernels take the flat C-ordered value array plus the grid as arrays (shape, element strides,
lower bounds, spacing, periodic flags), so one compiled kernel serves every dimension. A point
outside the bounds of a non-periodic axis gives NaN; a periodic axis wraps. The gradient is the
exact gradient of the multilinear interpolant (so it is exact for multilinear functions); on a
cell face the derivative of the cell above is used.
"""

import math

import numba as nb
import numpy as np

_JIT = dict(cache=True, error_model="numpy")
_EDGE = 1e-9  # points within this fraction of a cell outside a closed bound are clamped onto it


@nb.njit(**_JIT)
def _locate(shape, strides, lo, dx, periodic, x, frac, step):
    """Flat index of the cell's lower corner; fills the fractions and the upper-neighbour offsets.

    Returns -1 when ``x`` lies outside a non-periodic axis.
    """
    base = 0
    for k in range(shape.size):
        n = shape[k]
        s = (x[k] - lo[k]) / dx[k]
        if periodic[k]:
            s = s - n * math.floor(s / n)
            i0 = min(int(math.floor(s)), n - 1)
            i1 = 0 if i0 == n - 1 else i0 + 1
        else:
            if not (s >= -_EDGE and s <= n - 1 + _EDGE):
                return -1
            s = min(max(s, 0.0), n - 1.0)
            i0 = min(int(math.floor(s)), n - 2)
            i1 = i0 + 1
        frac[k] = s - i0
        step[k] = (i1 - i0) * strides[k]
        base += i0 * strides[k]
    return base


@nb.njit(**_JIT)
def _value(v, base, frac, step):
    ndim = frac.size
    total = 0.0
    for corner in range(1 << ndim):
        w = 1.0
        idx = base
        for k in range(ndim):
            if (corner >> k) & 1:
                w *= frac[k]
                idx += step[k]
            else:
                w *= 1.0 - frac[k]
        total += w * v[idx]
    return total


@nb.njit(**_JIT)
def _gradient(v, base, frac, step, dx, out):
    ndim = frac.size
    for k in range(ndim):
        out[k] = 0.0
    for corner in range(1 << ndim):
        idx = base
        for k in range(ndim):
            if (corner >> k) & 1:
                idx += step[k]
        vc = v[idx]
        for k in range(ndim):
            w = 1.0 / dx[k] if (corner >> k) & 1 else -1.0 / dx[k]
            for j in range(ndim):
                if j != k:
                    w *= frac[j] if (corner >> j) & 1 else 1.0 - frac[j]
            out[k] += w * vc


@nb.njit(**_JIT)
def value(v, shape, strides, lo, dx, periodic, x):
    """Interpolated value at one point ``x`` (ndim,)."""
    frac = np.empty(shape.size)
    step = np.empty(shape.size, np.int64)
    base = _locate(shape, strides, lo, dx, periodic, x, frac, step)
    if base < 0:
        return np.nan
    return _value(v, base, frac, step)


@nb.njit(**_JIT)
def value_and_gradient(v, shape, strides, lo, dx, periodic, x, grad):
    """Interpolated value at one point; writes the interpolant's gradient into ``grad`` (ndim,)."""
    frac = np.empty(shape.size)
    step = np.empty(shape.size, np.int64)
    base = _locate(shape, strides, lo, dx, periodic, x, frac, step)
    if base < 0:
        grad[:] = np.nan
        return np.nan
    _gradient(v, base, frac, step, dx, grad)
    return _value(v, base, frac, step)


@nb.njit(parallel=True, **_JIT)
def value_many(v, shape, strides, lo, dx, periodic, xs, out, nchunk):
    """Interpolated values at the rows of ``xs`` (m, ndim) into ``out`` (m,), in ``nchunk`` parallel chunks."""
    m = xs.shape[0]
    for c in nb.prange(nchunk):
        frac = np.empty(shape.size)
        step = np.empty(shape.size, np.int64)
        for i in range(c * m // nchunk, (c + 1) * m // nchunk):
            base = _locate(shape, strides, lo, dx, periodic, xs[i], frac, step)
            out[i] = np.nan if base < 0 else _value(v, base, frac, step)


@nb.njit(parallel=True, **_JIT)
def gradient_many(v, shape, strides, lo, dx, periodic, xs, out, nchunk):
    """Gradients of the interpolant at the rows of ``xs`` (m, ndim) into ``out`` (m, ndim)."""
    m = xs.shape[0]
    for c in nb.prange(nchunk):
        frac = np.empty(shape.size)
        step = np.empty(shape.size, np.int64)
        for i in range(c * m // nchunk, (c + 1) * m // nchunk):
            base = _locate(shape, strides, lo, dx, periodic, xs[i], frac, step)
            if base < 0:
                out[i, :] = np.nan
            else:
                _gradient(v, base, frac, step, dx, out[i])
