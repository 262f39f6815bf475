"""ValueFunction: a solved value on its grid, with metadata, saved to and loaded from one .npz file.

The file holds only numeric arrays and one JSON string (loaded with ``allow_pickle=False``, so
loading never executes code) plus the SHA-256 content hash, checked on load. The hash covers the
grid, the values, the time slices and the metadata, not the file's zip timestamps, so a saved and
reloaded value function has the same hash and bit-identical arrays.
"""

import hashlib
import json

import numpy as np

from reach import interpolation
from reach.grid import Grid


class ValueFunction:
    """``grid``, ``values`` (the grid's shape), optional ``times`` (t <= 0 of each slice) and
    ``slices`` (len(times), *grid.shape), and ``metadata`` (formulation, settings, horizon, system
    parameters, code version, ``set``: ``"V <= 0"`` or ``"V >= 0"``, the set ``contains`` tests)."""

    def __init__(self, grid, values, metadata, times=None, slices=None, wall_seconds=None):
        self.grid = grid
        self.values = np.ascontiguousarray(values)
        if self.values.shape != grid.shape:
            raise ValueError("values do not match the grid")
        self.metadata = dict(metadata)
        self.times = None if times is None else np.asarray(times, dtype=np.float64)
        self.slices = None if slices is None else np.ascontiguousarray(slices)
        self.wall_seconds = wall_seconds  # solve time in s, not part of the content
        self._flat = self.values.ravel()
        self._grid_args = (grid.shape_array, grid.strides_array, grid.lo, grid.spacing, grid.periodic_array)

    # Queries -------------------------------------------------------------------------------------
    def value(self, x):
        """Multilinear interpolant of V at a point (ndim,) -> float, or points (m, ndim) -> (m,)."""
        return self.grid.interpolate(self.values, x)

    def gradient(self, x):
        """Gradient of the interpolant at a point (ndim,) or points (m, ndim)."""
        return self.grid.interpolate_gradient(self.values, x)

    def value_and_gradient(self, x, grad):
        """Fast path for one float64 point: returns V(x) and writes the gradient into ``grad``."""
        shape, strides, lo, dx, periodic = self._grid_args
        return interpolation.value_and_gradient(self._flat, shape, strides, lo, dx, periodic, x, grad)

    def contains(self, x, margin=0.0):
        """Whether x is in the set with at least ``margin`` (value units) to spare: V(x) <= -margin
        for ``set == "V <= 0"``, V(x) >= margin for ``"V >= 0"``. False outside the grid."""
        v = self.value(x)
        return v >= margin if self.metadata["set"] == "V >= 0" else v <= -margin

    # Identity and storage ------------------------------------------------------------------------
    def _arrays(self):
        arrays = {
            "values": self.values,
            "grid_lo": self.grid.lo, "grid_hi": self.grid.hi,
            "grid_shape": np.array(self.grid.shape, dtype=np.int64),
            "grid_periodic": np.array([k for k, p in enumerate(self.grid.periodic) if p], dtype=np.int64),
        }
        if self.slices is not None:
            arrays["times"] = self.times
            arrays["slices"] = self.slices
        return arrays

    def _metadata_json(self):
        return json.dumps(self.metadata, sort_keys=True, separators=(",", ":"), allow_nan=True)

    def content_hash(self):
        """SHA-256 (hex) of the grid, values, slices and metadata."""
        h = hashlib.sha256()
        for name, array in sorted(self._arrays().items()):
            array = np.ascontiguousarray(array)
            h.update(f"{name}:{array.dtype.str}:{array.shape};".encode())
            h.update(memoryview(array).cast("B"))  # the bytes of tobytes(), not copied
        h.update(self._metadata_json().encode())
        return h.hexdigest()

    def save(self, path):
        """Write an .npz file (numpy appends ``.npz`` to a path without it)."""
        np.savez(path, metadata=np.array(self._metadata_json()), content_hash=np.array(self.content_hash()),
                 **self._arrays())

    @classmethod
    def load(cls, path):
        """Read a file written by ``save``; raises ValueError if its content hash does not match."""
        with np.load(path, allow_pickle=False) as data:
            grid = Grid(data["grid_lo"], data["grid_hi"], tuple(int(n) for n in data["grid_shape"]),
                        periodic=tuple(int(a) for a in data["grid_periodic"]))
            has_slices = "slices" in data.files
            vf = cls(grid, data["values"], json.loads(str(data["metadata"])),
                     times=data["times"] if has_slices else None, slices=data["slices"] if has_slices else None)
            stored = str(data["content_hash"])
        if vf.content_hash() != stored:
            raise ValueError(f"{path}: content hash mismatch (file corrupted or edited)")
        return vf

    def __repr__(self):
        m = self.metadata
        return (f"ValueFunction({m.get('formulation')}, {m.get('system', {}).get('name')}, grid={self.grid.shape}, "
                f"horizon={m.get('horizon')})")
