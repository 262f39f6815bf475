"""The energy-aware slow problem: (x, y, psi, V) marched in height, V a state.

Why: the decomposition's slow problem (testbed.envelope.slow_by_height) takes the airspeed
as a pseudo-control, free to jump between height bands to any V of the fast basin (up to
300 kt at 100 ft, 292 kt at the runway on the quickstart grids). A state with more energy
than the distance to go can dissipate is then inside both halves: the fast half can bleed
the speed in a long float, the slow half reaches the box on a straight glide, but no one
control does both (benchmarks/trace_consistency.py: 29 of the 31 quickstart failures are
above 220 kt where their margin first goes negative). Here V is a state of the slow
problem, evolved by the point-mass drag, so the slow value accounts for the energy.

Model, per height band (the bands of testbed.envelope._band_tops; every band top is a
stored level, its height in the value function's metadata "levels_ft", so the value read
between two levels is exactly the march's step from the level below):
- a pseudo-control is a flight-path angle gamma (GAMMAS_DEG) and a bank |mu| (BANKS_DEG)
  on either side, held over the band: the lift holds gamma, L cos(mu) = g cos(gamma)
  (quasi-steady flight path, the command testbed.safety flies), alpha from the C_L table;
  V' = -D - g sin(gamma), psi' = g tan(mu) / V; ground track cot(gamma) ft per ft of
  descent; the wind (a corner of the bound at the band's middle) drifts it for the band's
  time. V, psi and the time are integrated down the band (midpoint rule, SUBSTEPS).
- admissible where the lift is available (alpha <= alpha_max), wings level in a band that
  ends below WINGS_LEVEL_BELOW_FT (wing-tip clearance), V stays in the flight
  domain, (h, V, gamma) at the band's middle (V at its top) is in the fast basin (the flare is still
  possible), and, in the band that ends on the runway, the touchdown sink
  -V sin(gamma) is within the limit;
- the target at h = 0 is the touchdown box and heading (in their tolerances, as the 4-D
  slow value) and the touchdown speed band (in units of max_sink_fps, the fast margin's
  unit).
Value: max over the wind corners, min over the pseudo-controls, max with the domain
constraint, like testbed.rlv_systems.glide_band. Positive outside (the control minimises).
"""

import math

import numba as nb
import numpy as np

from testbed.pointmass import alpha_for_lift, lift_drag_gravity
from testbed.queries import lookup, stretch
from testbed.rlv_systems import _grid_index, _periodic_cell

GAMMAS_DEG = np.array([-1.0, -1.5, -2.0, -2.5, -3.0, -3.5, -4.0, -5.0, -6.0, -7.0, -8.0, -9.0, -10.0, -11.5, -13.0,
                       -15.0, -17.5, -20.0, -24.0, -30.0])
BANKS_DEG = np.array([0.0, 30.0, 60.0])
SPEED_STEP_KT = 17.5  # V axis spacing, adjusted so that the touchdown speed limits are nodes
SUBSTEPS = 4
# Wing-tip clearance: banked beyond about 36 deg a wing tip (rlv.xml: 10.4 ft outboard of
# and 7.5 ft above the main gear) is lower than the gear, at 60 deg by 5.3 ft, and the
# inner loop overshoots a bank change near the ground by up to 10 deg; so a band that ends
# below this height (ft) is flown wings level (JSBSim campaigns flying the plan from t = 0
# struck a wing tip in 6 of 40 calm runs without this rule).
WINGS_LEVEL_BELOW_FT = 20.0
OUTSIDE = 1.0  # the value where no pseudo-control can fly (outside)


def speed_axis(domain, touchdown, step_kt=SPEED_STEP_KT):
    """(lo ft/s, step ft/s, n): a uniform V axis from the domain's slowest speed with both
    touchdown speed limits on nodes, reaching the domain's fastest speed."""
    kt = 1.6878098571011957
    lo = domain.min_speed_fps
    span_td = touchdown.max_speed_fps - lo
    m = max(1, int(round(span_td / (step_kt * kt))))
    step = span_td / m
    n = int(math.ceil((domain.max_speed_fps - lo) / step - 1e-9)) + 1
    return float(lo), float(step), n


@nb.njit(cache=True)
def _rates(pm, h, v, sg, cg, mu, alpha_lo, alpha_hi):
    """(ok, dV, dpsi, dt) per ft of descent holding gamma (sin sg, cos cg) banked mu."""
    g = lift_drag_gravity(pm, h, v, 0.0)[2]
    need = g * cg / math.cos(mu)
    alpha = alpha_for_lift(pm, h, v, need, alpha_lo, alpha_hi)
    lift, drag, g = lift_drag_gravity(pm, h, v, alpha)
    sink = -v * sg
    if lift < 0.999 * need or sink <= 0.0:
        return False, 0.0, 0.0, 0.0
    return True, (-drag - g * sg) / sink, g * math.tan(mu) / v / sink, 1.0 / sink


@nb.njit(cache=True)
def descend(pm, h_top, ds, v0, gamma, mu, alpha_lo, alpha_hi, v_min, v_max):
    """Hold gamma banked |mu| from h_top down ds ft starting at V = v0 (ft/s):
    (admissible, V at the bottom ft/s, heading change rad (for mu > 0), time s)."""
    sg, cg = math.sin(gamma), math.cos(gamma)
    v, h, dpsi, t = v0, h_top, 0.0, 0.0
    if ds <= 0.0:
        return True, v0, 0.0, 0.0
    step = ds / SUBSTEPS
    for _ in range(SUBSTEPS):
        ok, dv1, _p1, _t1 = _rates(pm, max(h, 0.0), v, sg, cg, mu, alpha_lo, alpha_hi)
        if not ok:
            return False, v, dpsi, t
        vm = v + 0.5 * step * dv1
        if vm <= 1.0:
            return False, v, dpsi, t
        ok, dv2, dp2, dt2 = _rates(pm, max(h - 0.5 * step, 0.0), vm, sg, cg, mu, alpha_lo, alpha_hi)
        if not ok:
            return False, v, dpsi, t
        v += step * dv2
        dpsi += step * dp2
        t += step * dt2
        h -= step
        if v < v_min - 1e-6 or v > v_max + 1e-6:
            return False, v, dpsi, t
    return True, v, dpsi, t


@nb.njit(cache=True)
def quad(v, x, y, psi, speed, axes):
    """values v (nx, ny, npsi, nV) at physical (x ft, y ft, psi rad, V ft/s), multilinear;
    axes = [s_x, x_lo, dx, nx, s_y, y_lo, dy, ny, psi_lo, dpsi, npsi, V_lo, dV, nV]."""
    i, fx = _grid_index(x, axes[0], axes[1], axes[2], int(axes[3]))
    j, fy = _grid_index(y, axes[4], axes[5], axes[6], int(axes[7]))
    l, fv = _grid_index(speed, 0.0, axes[11], axes[12], int(axes[13]))
    k, k1, fp = _periodic_cell(psi, axes[8], axes[9], int(axes[10]))
    total = 0.0
    for a in range(2):
        wa = fx if a else 1.0 - fx
        for b in range(2):
            wb = wa * (fy if b else 1.0 - fy)
            for c in range(2):
                wc = wb * (fp if c else 1.0 - fp)
                kk = k1 if c else k
                for d in range(2):
                    wd = wc * (fv if d else 1.0 - fv)
                    if wd != 0.0:
                        total += wd * v[i + a, j + b, kk, l + d]
    return total


@nb.njit(cache=True)
def _arc(x0, y0, p0, length, turn):
    """End (x, y, psi) of a track of `length` ft from heading p0 turning by `turn` rad."""
    p1 = p0 + turn
    if abs(turn) > 1e-12:
        r = length / turn
        return x0 + r * (math.sin(p1) - math.sin(p0)), y0 - r * (math.cos(p1) - math.cos(p0)), p1
    return x0 + length * math.cos(p0), y0 + length * math.sin(p0), p1


@nb.njit(cache=True, parallel=True)
def glide_band_speed(v_old, xs, ys, psis, v_nodes, axes, ok, v_end, dpsi, t_band, cot, ds, wind, constraint, out):
    """One band of the march: out[i, j, k, l] = max(constraint, min over admissible
    (gamma, |mu|) (ok[l, c]) and turn sides of max over wind corners of v_old at the end).
    Tables per (V node l, control c): v_end ft/s, dpsi rad (|mu|'s turn), t_band s; cot
    (per control) ft of ground per ft of descent; wind = [wx_lo, wx_hi, wy_lo, wy_hi]."""
    n_x, n_y, n_p, n_v = v_old.shape
    n_c = cot.shape[0]
    for i in nb.prange(n_x):
        for j in range(n_y):
            for k in range(n_p):
                if constraint[i, j, k] > 0.0:
                    for l in range(n_v):
                        out[i, j, k, l] = v_old[i, j, k, l]
                    continue
                for l in range(n_v):
                    best = 1e300
                    for c in range(n_c):
                        if not ok[l, c]:
                            continue
                        length = cot[c] * ds
                        for side in range(-1, 2):
                            if side != 0 and dpsi[l, c] == 0.0:
                                continue
                            if side == 0 and dpsi[l, c] != 0.0:
                                continue
                            x1, y1, p1 = _arc(xs[i], ys[j], psis[k], length, side * dpsi[l, c])
                            worst = -1e300
                            for a in range(2):
                                for b in range(2):
                                    val = quad(v_old, x1 + wind[a] * t_band[l, c], y1 + wind[2 + b] * t_band[l, c], p1,
                                               v_end[l, c], axes)
                                    worst = max(worst, val)
                            best = min(best, worst)
                    if best == 1e300:
                        best = max(OUTSIDE, constraint[i, j, k])
                    out[i, j, k, l] = max(best, constraint[i, j, k])


def controls():
    """(gamma rad, |mu| rad) of every pseudo-control, gamma-major."""
    g, m = np.meshgrid(np.radians(GAMMAS_DEG), np.radians(BANKS_DEG), indexing="ij")
    return g.ravel().copy(), m.ravel().copy()


@nb.njit(cache=True)
def _fast_inside(fast_vf, fmaps, h, v, gamma, work):
    """Whether (h, V, gamma) is in the fast basin (reach-avoid: value <= 0)."""
    x, grad = work[0:3], work[3:6]
    x[0], x[1], x[2] = stretch(h, fmaps[0], 0.0), v, stretch(gamma, fmaps[1], fmaps[2])
    value, _on = lookup(fast_vf, x, grad)
    return value <= 0.0


@nb.njit(cache=True)
def band_step(pm, fast_vf, fmaps, h_top, ds, v0, gamma, mu, alpha_lo, alpha_hi, v_min, v_max, ends_on_runway,
              max_sink, work):
    """One pseudo-control (gamma, |mu|) held from h_top down ds ft from V = v0, with the
    march's admissibility (descend's, the touchdown sink in the band that ends on the
    runway, (h, V, gamma) at the band's middle in the fast basin, wings level in a band
    ending below WINGS_LEVEL_BELOW_FT): (admissible, V at the
    bottom ft/s, heading change rad, time s). work: float64 scratch of at least 6."""
    if mu != 0.0 and h_top - ds < WINGS_LEVEL_BELOW_FT - 1e-6:
        return False, v0, 0.0, 0.0
    good, ve, dp, tt = descend(pm, h_top, ds, v0, gamma, mu, alpha_lo, alpha_hi, v_min, v_max)
    if good and ends_on_runway and -ve * math.sin(gamma) > max_sink:
        good = False
    if good and not _fast_inside(fast_vf, fmaps, h_top - 0.5 * ds, v0, gamma, work):
        good = False
    return good, ve, dp, tt


@nb.njit(cache=True)
def band_tables(pm, fast_vf, fmaps, h_top, ds, v_nodes, gammas, mus, alpha_lo, alpha_hi, v_min, v_max,
                ends_on_runway, max_sink):
    """(ok, v_end, dpsi, t) per (V node, control) for the band from h_top down ds ft."""
    n_v, n_c = v_nodes.shape[0], gammas.shape[0]
    ok = np.zeros((n_v, n_c), dtype=np.bool_)
    v_end, dpsi, t = np.zeros((n_v, n_c)), np.zeros((n_v, n_c)), np.zeros((n_v, n_c))
    work = np.empty(6)
    for l in range(n_v):
        for c in range(n_c):
            ok[l, c], v_end[l, c], dpsi[l, c], t[l, c] = band_step(
                pm, fast_vf, fmaps, h_top, ds, v_nodes[l], gammas[c], mus[c], alpha_lo, alpha_hi, v_min, v_max,
                ends_on_runway, max_sink, work)
    return ok, v_end, dpsi, t
