"""Control and disturbance sets: boxes (closed-form optima) and finite lists (searched exhaustively).

Systems turn a set into parameter arrays for their compiled Hamiltonian: a ``Box`` into its ``lo``
and ``hi`` arrays, a ``FiniteSet`` into a (k, m) array of points. For dynamics affine in the input a
box optimum is a vertex, so ``Box.vertices()`` lets an exhaustive-search Hamiltonian treat a box
exactly.
"""

import itertools

import numpy as np


class Box:
    """Axis-aligned box ``lo <= u <= hi`` (one entry per input component)."""

    def __init__(self, lo, hi):
        self.lo = np.atleast_1d(np.asarray(lo, dtype=np.float64)).copy()
        self.hi = np.atleast_1d(np.asarray(hi, dtype=np.float64)).copy()
        if self.lo.shape != self.hi.shape or self.lo.ndim != 1 or np.any(self.hi < self.lo):
            raise ValueError("a Box needs 1-D lo <= hi of equal length")

    @property
    def ndim(self):
        return self.lo.size

    @property
    def max_magnitudes(self):
        return np.maximum(np.abs(self.lo), np.abs(self.hi))

    def vertices(self):
        """All 2**ndim corners as a (2**ndim, ndim) array."""
        return np.array(list(itertools.product(*zip(self.lo, self.hi))), dtype=np.float64)

    def to_dict(self):
        return {"type": "box", "lo": self.lo.tolist(), "hi": self.hi.tolist()}


class FiniteSet:
    """A finite list of inputs, one per row of ``points`` (k, m); a 1-D list means m = 1."""

    def __init__(self, points):
        pts = np.asarray(points, dtype=np.float64)
        self.points = np.ascontiguousarray(pts.reshape(-1, 1) if pts.ndim == 1 else pts)
        if self.points.ndim != 2 or self.points.shape[0] == 0:
            raise ValueError("a FiniteSet needs a non-empty (k, m) array of points")

    @property
    def ndim(self):
        return self.points.shape[1]

    @property
    def max_magnitudes(self):
        return np.abs(self.points).max(axis=0)

    def vertices(self):
        return self.points

    def to_dict(self):
        return {"type": "finite", "points": self.points.tolist()}
