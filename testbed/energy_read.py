"""Readings of the energy-aware slow value (testbed.energy_slow) at any state: the
march's own step from the stored level below, its plan and worst wind. Kept apart from
the march so that the controller's choices can change without changing the envelope's
cache key."""

import math

import numba as nb
import numpy as np

from testbed.energy_slow import OUTSIDE, _arc, band_air, band_step, quad, worst_corner
from testbed.queries import stretch
from testbed.winds import wind_bound


@nb.njit(cache=True)
def read(state, values, levels_ft, axes, pm, fast_vf, fmaps, gammas, mus, limits, wind_altitude_ft, wind_bounds,
         constraint_box, out):
    """The slow value at state (h, x, y, V, gamma, psi): the march's own step from the
    highest stored level below h (exact between levels). values (n_h, nx, ny, npsi, nV);
    limits = [alpha_lo, alpha_hi, V_min, V_max, max_sink]; constraint_box = [x_min, x_max,
    |y| max, x tolerance, y tolerance] (ft). out (4) receives the plan: gamma rad, signed
    bank rad, and the worst wind corner (W_x, W_y ft/s) of the best pseudo-control. Returns
    (value, on grid); value OUTSIDE where no pseudo-control can fly."""
    h, x0, y0, v0, psi0 = state[0], state[1], state[2], state[3], state[5]
    n = levels_ft.shape[0]
    cons = -min(min((x0 - constraint_box[0]) / constraint_box[3], (constraint_box[1] - x0) / constraint_box[3]),
                (constraint_box[2] - abs(y0)) / constraint_box[4])
    on = axes[11] - 1e-9 <= v0 <= axes[11] + axes[12] * (axes[13] - 1) + 1e-9
    for q, base in ((x0, 0), (y0, 4)):
        xi = stretch(q, axes[base], 0.0)
        if not axes[base + 1] - 1e-9 <= xi <= axes[base + 1] + axes[base + 2] * (axes[base + 3] - 1) + 1e-9:
            on = False
    zero = 0
    while zero + 1 < n and levels_ft[zero] < -1e-6:
        zero += 1
    out[0], out[1], out[2], out[3] = state[4], 0.0, 0.0, 0.0
    if h <= 1e-9:
        return max(quad(values[zero], x0, y0, psi0, v0, axes), cons), on
    k = zero
    while k + 1 < n and levels_ft[k + 1] < h - 1e-9:
        k += 1
    drop = h - levels_ft[k]
    w = np.empty(6)
    wind = wind_bound(wind_altitude_ft, wind_bounds, max(h - 0.5 * drop, 0.0))
    best, air = 1e300, band_air(pm, h, drop)
    for c in range(gammas.shape[0]):
        good, ve, dp, tt = band_step(pm, air, fast_vf, fmaps, h, drop, v0, gammas[c], mus[c], limits[0], limits[1],
                                     limits[2], limits[3], k == zero, limits[4], w)
        if not good:
            continue
        length = -drop / math.tan(gammas[c])
        for side in range(-1, 2):
            if (side != 0) != (mus[c] != 0.0):
                continue
            x1, y1, p1 = _arc(x0, y0, psi0, length, side * dp)
            # the wind corners stop once one is no better than the best so far (exact)
            worst, a, b = worst_corner(values[k], x1, y1, p1, ve, tt, wind, axes, best)
            if worst < best:
                best = worst
                out[0], out[1], out[2], out[3] = gammas[c], side * mus[c], wind[a], wind[2 + b]
    if best == 1e300:
        return max(OUTSIDE, cons), on
    return max(best, cons), on


@nb.njit(cache=True)
def reads(states, values, levels_ft, axes, pm, fast_vf, fmaps, gammas, mus, limits, wind_altitude_ft, wind_bounds,
          constraint_box):
    """-read value for each row of states (n, 6) (positive inside); NaN off the V axis."""
    res = np.empty(states.shape[0])
    plan = np.empty(4)
    for i in range(states.shape[0]):
        value, on = read(states[i], values, levels_ft, axes, pm, fast_vf, fmaps, gammas, mus, limits,
                         wind_altitude_ft, wind_bounds, constraint_box, plan)
        res[i] = -value if on else np.nan
    return res
