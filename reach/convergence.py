"""Run-to-convergence: stop once the value stops changing over a window of simulated time."""

from dataclasses import dataclass

import numba as nb
import numpy as np


@dataclass(frozen=True)
class Convergence:
    """Stop when ``max |V(t) - V(t + window)| < tolerance`` (value units; window in time units),
    checked every window; give up (``converged=False``) after ``max_horizon`` time units."""
    tolerance: float = 1e-3
    window: float = 0.5
    max_horizon: float = 100.0

    def __post_init__(self):
        if not (self.tolerance > 0 and self.window > 0 and self.max_horizon >= self.window):
            raise ValueError("need tolerance > 0, window > 0 and max_horizon >= window")


@nb.njit(parallel=True, cache=True, error_model="numpy")
def max_abs_difference(a, b, nchunk):
    """max |a - b| over flat arrays (NaN-propagating), in ``nchunk`` parallel chunks."""
    n = a.size
    partial = np.zeros(nchunk)
    for c in nb.prange(nchunk):
        m = 0.0
        for i in range(c * n // nchunk, (c + 1) * n // nchunk):
            d = abs(np.float64(a[i]) - np.float64(b[i]))
            if d > m or d != d:
                m = d
            if m != m:
                break
        partial[c] = m
    return partial.max()
