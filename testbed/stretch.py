"""Stretched grid coordinates: fine near the runway, coarse far from it.

The touchdown box (+/-100 ft) is smaller than a cell of any affordable uniform grid over
+/-10,000 ft, and the flare happens in the lowest few hundred feet. A grid that is uniform
in xi = s asinh(q / s) has spacing about d_xi near q = 0 and d_xi sqrt(1 + (q/s)^2) far
away: s (ft) sets where the resolution goes (s = 0: no stretch, xi = q). The HJ equation
in xi is the same game with the costate p_q = p_xi / (dq/dxi), dq/dxi = cosh(xi / s), so
the RLV systems apply that factor at every node and the solver stays uniform.
"""

import numpy as np


def to_grid(q, s):
    """Physical coordinate(s) q (ft) to grid coordinate(s) xi; s = 0 leaves q as it is."""
    q = np.asarray(q, dtype=np.float64)
    return q.copy() if s == 0 else s * np.arcsinh(q / s)


def to_physical(xi, s):
    """Grid coordinate(s) xi to the physical coordinate(s) q (ft)."""
    xi = np.asarray(xi, dtype=np.float64)
    return xi.copy() if s == 0 else s * np.sinh(xi / s)


def jacobian(xi, s):
    """dq/dxi at grid coordinate(s) xi (dimensionless, >= 1)."""
    xi = np.asarray(xi, dtype=np.float64)
    return np.ones_like(xi) if s == 0 else np.cosh(xi / s)
