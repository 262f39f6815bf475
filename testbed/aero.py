"""Clamped table lookups with JSBSim's semantics, and the aero coefficients C_L, C_D.

JSBSim's FGTable interpolates linearly in each variable and clamps the interpolation
factor to [0, 1]: outside its breakpoints a table holds its edge value and never
extrapolates. The kernels here do the same, so the point-mass model sees exactly the
coefficients JSBSim flies. Plain loops, compiled by numba, callable from other kernels.
"""

import numba as nb

from testbed.units import DEG_PER_RAD


@nb.njit(cache=True)
def segment(bp, x):
    """(i, f) with x = bp[i] + f (bp[i+1] - bp[i]), f clamped to [0, 1]; bp strictly
    increasing, at least 2 long. A NaN x gives a NaN f."""
    n = bp.shape[0]
    if x <= bp[0]:
        return 0, 0.0
    if x >= bp[n - 1]:
        return n - 2, 1.0
    i = 0
    while bp[i + 1] < x:
        i += 1
    return i, (x - bp[i]) / (bp[i + 1] - bp[i])


@nb.njit(cache=True)
def interp1(bp, values, x):
    """values (same length as bp) interpolated linearly at x, clamped at the ends."""
    i, f = segment(bp, x)
    return values[i] + f * (values[i + 1] - values[i])


@nb.njit(cache=True)
def _bilinear(table, i, fi, j, fj):
    """Along the rows first, then the columns, in FGTable's floating-point order."""
    lo = fi * table[i + 1, j] + (1.0 - fi) * table[i, j]
    hi = fi * table[i + 1, j + 1] + (1.0 - fi) * table[i, j + 1]
    return fj * (hi - lo) + lo


@nb.njit(cache=True)
def coefficients(alpha_rad, mach, alpha_bp_deg, mach_bp, CL, CD):
    """(C_L, C_D) at angle of attack alpha_rad (rad) and Mach number, from tables over
    alpha_bp_deg (deg) x mach_bp, clamped at the table edges."""
    i, fi = alpha_cell(alpha_rad, alpha_bp_deg)
    return coefficients_in_cell(i, fi, mach, mach_bp, CL, CD)


@nb.njit(cache=True)
def alpha_cell(alpha_rad, alpha_bp_deg):
    """The tables' alpha cell (i, f) of alpha_rad (rad), segment's: located once where
    alpha is held over many lookups (an RK4 step's four stages)."""
    return segment(alpha_bp_deg, alpha_rad * DEG_PER_RAD)


@nb.njit(cache=True)
def coefficients_in_cell(i, fi, mach, mach_bp, CL, CD):
    """(C_L, C_D) at the alpha cell (i, fi) (alpha_cell) and Mach number: coefficients'
    values, bit for bit."""
    j, fj = segment(mach_bp, mach)
    return _bilinear(CL, i, fi, j, fj), _bilinear(CD, i, fi, j, fj)


@nb.njit(cache=True)
def alpha_for_lift_coefficient(cl, mach, alpha_bp_deg, mach_bp, CL):
    """The smallest angle of attack (rad) at which C_L(alpha, mach) reaches cl, searching
    the table's alpha segments at this Mach; the table's alpha range clamps the answer
    (a cl beyond the table's maximum gives the alpha of that maximum)."""
    j, fj = segment(mach_bp, mach)
    return _alpha_deg_for_cl(cl, j, fj, alpha_bp_deg, CL) / DEG_PER_RAD


@nb.njit(cache=True)
def _alpha_deg_for_cl(cl, j, fj, alpha_bp_deg, CL):
    """alpha_for_lift_coefficient's search, in deg, on the located Mach cell (j, fj)."""
    n = alpha_bp_deg.shape[0]
    best_alpha, best_cl = alpha_bp_deg[0], -1e300
    prev = CL[0, j] + fj * (CL[0, j + 1] - CL[0, j])
    if cl <= prev:
        return alpha_bp_deg[0]
    for i in range(n - 1):
        nxt = CL[i + 1, j] + fj * (CL[i + 1, j + 1] - CL[i + 1, j])
        if prev <= cl <= nxt and nxt > prev:
            return alpha_bp_deg[i] + (cl - prev) / (nxt - prev) * (alpha_bp_deg[i + 1] - alpha_bp_deg[i])
        if nxt > best_cl:
            best_cl, best_alpha = nxt, alpha_bp_deg[i + 1]
        prev = nxt
    return best_alpha


@nb.njit(cache=True)
def coefficients_for_lift(cl, mach, alpha_lo_rad, alpha_hi_rad, alpha_bp_deg, mach_bp, CL, CD):
    """(C_L, C_D) at the angle of attack alpha_for_lift_coefficient gives for cl, clipped
    to [alpha_lo_rad, alpha_hi_rad]: coefficients(clip(alpha_for_lift_coefficient(...)))
    in one pass, the Mach cell located once and alpha kept in degrees (the energy-aware
    marches call it eight times per pseudo-control and band)."""
    j, fj = segment(mach_bp, mach)
    alpha_deg = min(max(_alpha_deg_for_cl(cl, j, fj, alpha_bp_deg, CL), alpha_lo_rad * DEG_PER_RAD),
                    alpha_hi_rad * DEG_PER_RAD)
    i, fi = segment(alpha_bp_deg, alpha_deg)
    return _bilinear(CL, i, fi, j, fj), _bilinear(CD, i, fi, j, fj)
