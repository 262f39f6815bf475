"""Cartesian grids with uniform spacing per axis.

A non-periodic axis of ``n`` nodes spans ``[lo, hi]`` with both bounds as nodes, spacing
``(hi - lo) / (n - 1)``. A periodic axis of ``n`` nodes has spacing ``(hi - lo) / n`` and nodes
``lo, lo + dx, ..., hi - dx`` (no node at ``hi``, which is the same point as ``lo``), as in
hj_reachability and helperOC. Units are whatever the system's state uses.
"""

import numba as nb
import numpy as np

from reach import interpolation


def _chunks(m):
    return max(1, min(m, 4 * nb.get_num_threads()))


class Grid:
    """Uniform grid: ``Grid(lo, hi, shape, periodic=(axis, ...))``.

    Attributes: ``lo``, ``hi``, ``spacing`` (float64 arrays, one entry per axis), ``shape``
    (tuple of ints), ``periodic`` (tuple of bools, one per axis), ``ndim``, ``size``.
    """

    def __init__(self, lo, hi, shape, periodic=()):
        self.lo = np.asarray(lo, dtype=np.float64).copy()
        self.hi = np.asarray(hi, dtype=np.float64).copy()
        self.shape = tuple(int(n) for n in shape)
        self.ndim = len(self.shape)
        if self.lo.shape != (self.ndim,) or self.hi.shape != (self.ndim,):
            raise ValueError("lo, hi and shape must have one entry per axis")
        if not np.all(self.hi > self.lo):
            raise ValueError("each axis needs hi > lo")
        if min(self.shape) < 4:
            raise ValueError("each axis needs at least 4 nodes (the widest stencil reaches 3 nodes out)")
        axes = tuple(int(a) for a in np.atleast_1d(periodic)) if periodic is not None else ()
        if any(a < 0 or a >= self.ndim for a in axes):
            raise ValueError(f"periodic axes {axes} out of range for a {self.ndim}-D grid")
        self.periodic = tuple(k in axes for k in range(self.ndim))
        counts = np.array([n if p else n - 1 for n, p in zip(self.shape, self.periodic)], dtype=np.float64)
        self.spacing = (self.hi - self.lo) / counts
        self.size = int(np.prod(self.shape))

    @property
    def coordinate_vectors(self):
        """Node coordinates along each axis, a tuple of 1-D float64 arrays."""
        return tuple(self.lo[k] + self.spacing[k] * np.arange(n) for k, n in enumerate(self.shape))

    def mesh(self):
        """Open (sparse, broadcastable) mesh of node coordinates, one array per axis.

        Build initial values without ``ndim`` full-size coordinate arrays, e.g.
        ``x, y, _ = grid.mesh(); values = np.hypot(x, y) - 5``.
        """
        return tuple(np.meshgrid(*self.coordinate_vectors, indexing="ij", sparse=True))

    def broadcast(self, array):
        """Broadcast an expression of ``mesh()`` arrays to the full grid shape (a new C array)."""
        return np.ascontiguousarray(np.broadcast_to(array, self.shape))

    # Compiled-kernel views of the grid ----------------------------------------------------------
    @property
    def shape_array(self):
        return np.array(self.shape, dtype=np.int64)

    @property
    def strides_array(self):
        """Element strides of a C-ordered value array."""
        strides = np.ones(self.ndim, dtype=np.int64)
        for k in range(self.ndim - 2, -1, -1):
            strides[k] = strides[k + 1] * self.shape[k + 1]
        return strides

    @property
    def periodic_array(self):
        return np.array(self.periodic, dtype=np.bool_)

    # Interpolation --------------------------------------------------------------------------------
    def interpolate(self, values, x):
        """Multilinear interpolant of ``values`` at ``x``: shape (ndim,) gives a float, (m, ndim) an array.

        NaN outside the bounds of a non-periodic axis; periodic axes wrap.
        """
        values = self._check_values(values)
        x = np.asarray(x, dtype=np.float64)
        args = (values.ravel(), self.shape_array, self.strides_array, self.lo, self.spacing, self.periodic_array)
        if x.ndim == 1:
            return interpolation.value(*args, self._check_point(x))
        out = np.empty(x.shape[0])
        interpolation.value_many(*args, self._check_points(x), out, _chunks(len(out)))
        return out

    def interpolate_gradient(self, values, x):
        """Gradient of the multilinear interpolant (shape (ndim,) or (m, ndim)); NaN outside the grid.

        On a cell face the one-sided derivative from the cell above is returned.
        """
        values = self._check_values(values)
        x = np.asarray(x, dtype=np.float64)
        args = (values.ravel(), self.shape_array, self.strides_array, self.lo, self.spacing, self.periodic_array)
        if x.ndim == 1:
            out = np.empty(self.ndim)
            interpolation.value_and_gradient(*args, self._check_point(x), out)
            return out
        out = np.empty((x.shape[0], self.ndim))
        interpolation.gradient_many(*args, self._check_points(x), out, _chunks(len(out)))
        return out

    def _check_values(self, values):
        values = np.ascontiguousarray(values)
        if values.shape != self.shape:
            raise ValueError(f"values of shape {values.shape} do not match the grid {self.shape}")
        return values

    def _check_point(self, x):
        if x.shape != (self.ndim,):
            raise ValueError(f"a point needs {self.ndim} coordinates, got shape {x.shape}")
        return x

    def _check_points(self, x):
        if x.ndim != 2 or x.shape[1] != self.ndim:
            raise ValueError(f"points must have shape (m, {self.ndim}), got {x.shape}")
        return np.ascontiguousarray(x)

    # Identity -------------------------------------------------------------------------------------
    def __eq__(self, other):
        return (isinstance(other, Grid) and self.shape == other.shape and self.periodic == other.periodic
                and np.array_equal(self.lo, other.lo) and np.array_equal(self.hi, other.hi))

    def __repr__(self):
        per = tuple(k for k, p in enumerate(self.periodic) if p)
        return f"Grid(lo={self.lo.tolist()}, hi={self.hi.tolist()}, shape={self.shape}, periodic={per})"
