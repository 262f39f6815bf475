"""Stretched grid coordinates: fine near the runway, coarse far from it.

The touchdown box (+/-100 ft) is smaller than a cell of any affordable uniform grid over
+/-10,000 ft, and the flare happens in the lowest few hundred feet. A grid that is uniform
in xi = s asinh(q / s) has spacing about d_xi near q = 0 and d_xi sqrt(1 + (q/s)^2) far
away: s (ft) sets where the resolution goes (s = 0: no stretch, xi = q). An axis may be
stretched around a centre c other than 0 (the flight-path angle, around the touchdown
angles). The HJ equation
in xi is the same game with the costate p_q = p_xi / (dq/dxi), dq/dxi = cosh(xi / s), so
the RLV systems apply that factor at every node and the solver stays uniform.
"""

import numpy as np


def to_grid(q, s, c=0.0):
    """Physical coordinate(s) q to grid coordinate(s) xi = s asinh((q - c) / s), finest
    around q = c (same units as q); s = 0 leaves q as it is."""
    q = np.asarray(q, dtype=np.float64)
    return q.copy() if s == 0 else s * np.arcsinh((q - c) / s)


def to_physical(xi, s, c=0.0):
    """Grid coordinate(s) xi to the physical coordinate(s) q = c + s sinh(xi / s)."""
    xi = np.asarray(xi, dtype=np.float64)
    return xi.copy() if s == 0 else c + s * np.sinh(xi / s)


def jacobian(xi, s):
    """dq/dxi at grid coordinate(s) xi (dimensionless, >= 1)."""
    xi = np.asarray(xi, dtype=np.float64)
    return np.ones_like(xi) if s == 0 else np.cosh(xi / s)
