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
between two levels is the march's step from the level below, its descents interpolated
from a table made with the envelope, testbed.descent_table):
- a pseudo-control is a flight-path angle gamma (GAMMAS_DEG) and a bank |mu| (BANKS_DEG)
  on either side, held over the band: the lift holds gamma, L cos(mu) = g cos(gamma)
  (quasi-steady flight path, the command testbed.safety flies), alpha from the C_L table;
  V' = -D - g sin(gamma), psi' = g tan(mu) / V; ground track cot(gamma) ft per ft of
  descent; the wind (a corner of the bound at the band's middle) drifts it for the band's
  time. V, psi and the time are integrated down the band (midpoint rule, SUBSTEPS).
- admissible where the lift is available (alpha <= alpha_max), wings level in a band that
  ends below the scenario's wings_level_below_ft (wing-tip clearance, the roll-out), no steeper than
  FINAL_MIN_GAMMA_RAD in a band that ends below FINAL_BELOW_FT (a final approach the
  flare can follow), V stays in the flight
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

from testbed.pointmass import air_at, lift_drag_for_lift_in
from testbed.queries import lookup, stretch
from testbed.rlv_systems import _grid_index, _periodic_cell

GAMMAS_DEG = np.array([-1.0, -1.5, -2.0, -2.5, -3.0, -3.5, -4.0, -5.0, -6.0, -7.0, -8.0, -9.0, -10.0, -11.5, -13.0,
                       -15.0, -17.5, -20.0, -24.0, -30.0])
BANKS_DEG = np.array([0.0, 30.0, 60.0])
SPEED_STEP_KT = 17.5  # V axis spacing, adjusted so that the touchdown speed limits are nodes
SUBSTEPS = 4
# A final approach no steeper than FINAL_MIN_GAMMA_RAD in any band that ends below
# FINAL_BELOW_FT (ft). The march switches gamma for free at each band top, and near the
# ground its bands last under a second, so without this rule its plan keeps a -20 to -30
# deg descent down to a few hundred feet and then asks for -3 deg. The vehicle needs about
# 2 s at full lift to pull up from -20 deg and loses 100 to 170 ft of height doing it, so it
# lands short: 66 of 198 careless-pilot.toml touchdowns were short of the box, 2
# long. 10 deg is about the best-L/D glide (L/D near 6), so the final is not forced to
# bleed speed. Measured (careless-pilot.toml, 200 runs, seed 11) in docs/envelope.md: -10
# deg lands 144 against 121 without the rule (-8 and -6 deg: 157 and 146, but -8 deg
# empties the coarse test grid's envelope).
FINAL_BELOW_FT = 400.0
FINAL_MIN_GAMMA_RAD = math.radians(-10.0)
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
def _rates(pm, rho, a, g, v, sg, cg, cos_mu, tan_mu, alpha_lo, alpha_hi):
    """(ok, dV, dpsi, dt) per ft of descent holding gamma (sin sg, cos cg) banked mu (cos
    and tan), in air of density rho, speed of sound a and gravity g (pointmass.air_at)."""
    need = g * cg / cos_mu
    lift, drag = lift_drag_for_lift_in(pm, rho, a, v, need, alpha_lo, alpha_hi)
    sink = -v * sg
    if lift < 0.999 * need or sink <= 0.0:
        return False, 0.0, 0.0, 0.0
    return True, (-drag - g * sg) / sink, g * tan_mu / v / sink, 1.0 / sink


@nb.njit(cache=True)
def band_air(pm, h_top, ds):
    """(2 SUBSTEPS, 3): pointmass.air_at at the heights descend evaluates from h_top down
    ds ft (each substep's top and middle, floored at the runway), the same for every
    airspeed and pseudo-control of a band: computed once per band."""
    air = np.empty((2 * SUBSTEPS, 3))
    step = ds / SUBSTEPS
    h = h_top
    for s in range(SUBSTEPS):
        for half in range(2):
            air[2 * s + half, 0], air[2 * s + half, 1], air[2 * s + half, 2] = air_at(pm, max(h - 0.5 * half * step, 0.0))
        h -= step
    return air


@nb.njit(cache=True)
def descend(pm, air, ds, v0, gamma, mu, alpha_lo, alpha_hi, v_min, v_max):
    """Hold gamma banked |mu| down ds ft starting at V = v0 (ft/s), in the band's air
    (band_air of its top and ds): (admissible, V at the bottom ft/s, heading change rad
    (for mu > 0), time s)."""
    sg, cg = math.sin(gamma), math.cos(gamma)
    cos_mu, tan_mu = math.cos(mu), math.tan(mu)  # once, not at each of the 8 rates
    v, dpsi, t = v0, 0.0, 0.0
    if ds <= 0.0:
        return True, v0, 0.0, 0.0
    step = ds / SUBSTEPS
    for s in range(SUBSTEPS):
        ok, dv1, _p1, _t1 = _rates(pm, air[2 * s, 0], air[2 * s, 1], air[2 * s, 2], v, sg, cg, cos_mu, tan_mu,
                                   alpha_lo, alpha_hi)
        if not ok:
            return False, v, dpsi, t
        vm = v + 0.5 * step * dv1
        if vm <= 1.0:
            return False, v, dpsi, t
        ok, dv2, dp2, dt2 = _rates(pm, air[2 * s + 1, 0], air[2 * s + 1, 1], air[2 * s + 1, 2], vm, sg, cg, cos_mu,
                                   tan_mu, alpha_lo, alpha_hi)
        if not ok:
            return False, v, dpsi, t
        v += step * dv2
        dpsi += step * dp2
        t += step * dt2
        if v < v_min - 1e-6 or v > v_max + 1e-6:
            return False, v, dpsi, t
    return True, v, dpsi, t


@nb.njit(cache=True)
def _quad_cell(v, i, fx, j, fy, k, k1, fp, l, fv):
    """quad's sum on a located cell: the same terms in the same order, so the same value."""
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
def quad(v, x, y, psi, speed, axes):
    """values v (nx, ny, npsi, nV) at physical (x ft, y ft, psi rad, V ft/s), multilinear;
    axes = [s_x, x_lo, dx, nx, s_y, y_lo, dy, ny, psi_lo, dpsi, npsi, V_lo, dV, nV]."""
    i, fx = _grid_index(x, axes[0], axes[1], axes[2], int(axes[3]))
    j, fy = _grid_index(y, axes[4], axes[5], axes[6], int(axes[7]))
    l, fv = _grid_index(speed, 0.0, axes[11], axes[12], int(axes[13]))
    k, k1, fp = _periodic_cell(psi, axes[8], axes[9], int(axes[10]))
    return _quad_cell(v, i, fx, j, fy, k, k1, fp, l, fv)


@nb.njit(cache=True)
def _arc(x0, y0, p0, length, turn):
    """End (x, y, psi) of a track of `length` ft from heading p0 turning by `turn` rad."""
    p1 = p0 + turn
    if abs(turn) > 1e-12:
        r = length / turn
        return x0 + r * (math.sin(p1) - math.sin(p0)), y0 - r * (math.cos(p1) - math.cos(p0)), p1
    return x0 + length * math.cos(p0), y0 + length * math.sin(p0), p1


@nb.njit(cache=True)
def worst_corner(v, x1, y1, p1, speed, t_s, wind, axes, bound):
    """(max over the wind box's corners of quad(v, x1 + W_x t_s, y1 + W_y t_s, p1, speed),
    its corner a, b: W_x = wind[a], W_y = wind[2 + b]). Stops at the first corner at or
    above `bound`: the maximum is then at least bound, which is all a minimising search
    with bound as its best so far needs to know (pass 1e300 for the exact maximum). The
    corners share their psi and V cells, and each x or y cell is located once, when first
    needed (the stretch's asinh is most of a lookup's cost)."""
    l, fv = _grid_index(speed, 0.0, axes[11], axes[12], int(axes[13]))
    k, k1, fp = _periodic_cell(p1, axes[8], axes[9], int(axes[10]))
    i, fx = _grid_index(x1 + wind[0] * t_s, axes[0], axes[1], axes[2], int(axes[3]))
    j0, fy0 = _grid_index(y1 + wind[2] * t_s, axes[4], axes[5], axes[6], int(axes[7]))
    j1, fy1 = j0, fy0
    worst, wa, wb = -1e300, 0, 0
    for a in range(2):
        if a:
            i, fx = _grid_index(x1 + wind[1] * t_s, axes[0], axes[1], axes[2], int(axes[3]))
        for b in range(2):
            if a == 0 and b:
                j1, fy1 = _grid_index(y1 + wind[3] * t_s, axes[4], axes[5], axes[6], int(axes[7]))
            val = _quad_cell(v, i, fx, j1 if b else j0, fy1 if b else fy0, k, k1, fp, l, fv)
            if val > worst:
                worst, wa, wb = val, a, b
                if worst >= bound:
                    return worst, wa, wb
    return worst, wa, wb


@nb.njit(cache=True, parallel=True)
def axis_cells(nodes, offset, t_s, w_lo, w_hi, s, lo, step, n, cell_i, cell_f):
    """(cell_i, cell_f)[i, k, q, a]: the cell of nodes[i] + offset[k, q] + w_a t_s[q] (ft) on
    a stretched axis (s, lo, step, n as _grid_index), w_0 = w_lo, w_1 = w_hi (ft/s). A band
    end's x depends on the x node, the psi node k and the candidate q only (y likewise), so
    the asinh of each lookup is taken here once instead of at every (x, y, psi) node."""
    n_p, n_q = offset.shape
    for i in nb.prange(nodes.shape[0]):
        for k in range(n_p):
            for q in range(n_q):
                x1 = nodes[i] + offset[k, q]
                cell_i[i, k, q, 0], cell_f[i, k, q, 0] = _grid_index(x1 + w_lo * t_s[q], s, lo, step, n)
                cell_i[i, k, q, 1], cell_f[i, k, q, 1] = _grid_index(x1 + w_hi * t_s[q], s, lo, step, n)


def located_ends(nodes_x, nodes_y, dx, dy, t_s, wind, axes):
    """The x and y cells (axis_cells) of every band end x_i + dx[k, q], y_j + dy[k, q] under
    the wind box's corners (wind = [wx_lo, wx_hi, wy_lo, wy_hi] ft/s, t_s per candidate)."""
    shape_x, shape_y = (len(nodes_x),) + dx.shape + (2,), (len(nodes_y),) + dy.shape + (2,)
    xi, xf = np.empty(shape_x, dtype=np.int64), np.empty(shape_x)
    yi, yf = np.empty(shape_y, dtype=np.int64), np.empty(shape_y)
    axis_cells(nodes_x, dx, t_s, wind[0], wind[1], axes[0], axes[1], axes[2], int(axes[3]), xi, xf)
    axis_cells(nodes_y, dy, t_s, wind[2], wind[3], axes[4], axes[5], axes[6], int(axes[7]), yi, yf)
    return xi, xf, yi, yf


@nb.njit(cache=True, inline="always")
def _admissible(ok, dpsi, l, c, side):
    """Control c of V node l flown to this turn side (-1, 0, +1): admissible, and straight
    exactly when it does not turn."""
    return ok[l, c] and (side != 0) == (dpsi[l, c] != 0.0)


@nb.njit(cache=True)
def _speed_candidates(psis, l, ok, dpsi, cot, ds, axes):
    """The admissible (control c, turn side) of V node l in search order (c * 3 + side + 1
    ascending) and, per psi node k, each one's end offset (dx, dy ft: x_end = x + dx, the
    arc's sine and cosine by the angle sum, as the march always took them) and psi cell
    (cells[k, q] = its two nodes, fp the fraction). Returns (c, dx, dy, cells, fp)."""
    n_c, n_p = cot.shape[0], psis.shape[0]
    n_q = 0
    for m in range(3 * n_c):
        if _admissible(ok, dpsi, l, m // 3, m % 3 - 1):
            n_q += 1
    sin_p, cos_p = np.sin(psis), np.cos(psis)
    sin_t, cos_t = np.sin(dpsi[l]), np.cos(dpsi[l])
    control = np.empty(n_q, dtype=np.int64)
    dx, dy, fp = np.empty((n_p, n_q)), np.empty((n_p, n_q)), np.empty((n_p, n_q))
    cells = np.empty((n_p, n_q, 2), dtype=np.int64)
    q = 0
    for m in range(3 * n_c):
        c, side = m // 3, m % 3 - 1
        turn = dpsi[l, c]
        if not _admissible(ok, dpsi, l, c, side):
            continue
        control[q] = c
        length = cot[c] * ds
        for k in range(n_p):
            s0, c0 = sin_p[k], cos_p[k]
            if side == 0:
                dx[k, q], dy[k, q] = length * c0, length * s0
            else:
                st = side * sin_t[c]
                r = length / (side * turn)
                dx[k, q] = r * (s0 * cos_t[c] + c0 * st - s0)
                dy[k, q] = -(r * (c0 * cos_t[c] - s0 * st - c0))
            cells[k, q, 0], cells[k, q, 1], fp[k, q] = _periodic_cell(psis[k] + side * turn, axes[8], axes[9],
                                                                       int(axes[10]))
        q += 1
    return control, dx, dy, cells, fp


@nb.njit(cache=True)
def _worst_located(v, xi0, xi1, xf0, xf1, yi0, yi1, yf0, yf1, k, k1, fp, l, fv, bound):
    """worst_corner on located cells: x cell (xi_a, xf_a) and y cell (yi_b, yf_b) of wind
    corner (a, b), in worst_corner's corner order and with its stop at `bound`. Scalars,
    not views of the located arrays: a view made per candidate in the sweep took about a
    third of its time."""
    worst = -1e300
    for a in range(2):
        i, fx = (xi1, xf1) if a else (xi0, xf0)
        for b in range(2):
            j, fy = (yi1, yf1) if b else (yi0, yf0)
            val = _quad_cell(v, i, fx, j, fy, k, k1, fp, l, fv)
            if val > worst:
                worst = val
                if worst >= bound:
                    return worst
    return worst


@nb.njit(cache=True, parallel=True)
def _speed_band_node(v_old, l, xi, xf, yi, yf, cells, fp, v_cell, v_frac, constraint, out, prune):
    """out[:, :, :, l] of glide_band_speed for V node l, its candidates located."""
    n_x, n_y, n_p = constraint.shape
    n_q = v_cell.shape[0]
    for i in nb.prange(n_x):
        first = -1  # the best candidate at the previous node
        for j in range(n_y):
            for k in range(n_p):
                floor = constraint[i, j, k]
                if floor > 0.0:
                    out[i, j, k, l] = v_old[i, j, k, l]
                    continue
                best, best_at = 1e300, -1
                for n in range(-1, n_q):
                    if n == -1:  # the previous node's best first
                        if not prune or first < 0:
                            continue
                        q = first
                    else:
                        q = n
                        if q == first and prune:
                            continue
                    worst = _worst_located(v_old, xi[i, k, q, 0], xi[i, k, q, 1], xf[i, k, q, 0], xf[i, k, q, 1],
                                           yi[j, k, q, 0], yi[j, k, q, 1], yf[j, k, q, 0], yf[j, k, q, 1],
                                           cells[k, q, 0], cells[k, q, 1], fp[k, q], v_cell[q], v_frac[q],
                                           best if prune else 1e300)
                    if worst < best:
                        best, best_at = worst, q
                        if prune and best <= floor:
                            break
                first = best_at
                if best == 1e300:
                    best = max(OUTSIDE, floor)
                out[i, j, k, l] = max(best, floor)


def glide_band_speed(v_old, xs, ys, psis, axes, ok, v_end, dpsi, t_band, cot, ds, wind, constraint, out, prune):
    """One band of the march: out[i, j, k, l] = max(constraint, min over admissible
    (gamma, |mu|) (ok[l, c]) and turn sides of max over wind corners of v_old at the end).
    Tables per (V node l, control c): v_end ft/s, dpsi rad (|mu|'s turn), t_band s; cot
    (per control) ft of ground per ft of descent; ds ft; wind = [wx_lo, wx_hi, wy_lo, wy_hi].
    prune (exact, the same values): try first the pseudo-control that was best at the
    previous psi node, stop a control's wind corners once one is no better than the best
    so far, and stop the search once the best is at or below the constraint (the max with
    it decides). prune False searches everything, for the benchmark's baseline. One V node
    at a time: its candidates' end offsets, psi, V, x and y cells are located before the
    sweep over the (x, y, psi) nodes (the same numbers, in the same order, as locating
    them at each node)."""
    for l in range(v_old.shape[3]):
        control, dx, dy, cells, fp = _speed_candidates(psis, l, ok, dpsi, cot, ds, axes)
        t_s = np.ascontiguousarray(t_band[l, control])
        v_cell, v_frac = np.empty(len(control), dtype=np.int64), np.empty(len(control))
        for q, c in enumerate(control):
            v_cell[q], v_frac[q] = _grid_index(v_end[l, c], 0.0, axes[11], axes[12], int(axes[13]))
        xi, xf, yi, yf = located_ends(xs, ys, dx, dy, t_s, wind, axes)
        _speed_band_node(v_old, l, xi, xf, yi, yf, cells, fp, v_cell, v_frac, constraint, out, prune)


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
def band_step(pm, air, fast_vf, fmaps, h_top, ds, v0, gamma, mu, alpha_lo, alpha_hi, v_min, v_max, ends_on_runway,
              max_sink, wings_level_ft, work):
    """One pseudo-control (gamma, |mu|) held from h_top down ds ft from V = v0 (air:
    band_air(pm, h_top, ds)), with the march's admissibility (descend's, the touchdown
    sink in the band that ends on the runway, (h, V, gamma) at the band's middle in the
    fast basin, wings level in a band ending below wings_level_ft, no steeper than
    FINAL_MIN_GAMMA_RAD in a band ending below FINAL_BELOW_FT): (admissible, V at the
    bottom ft/s, heading change rad, time s). work: float64 scratch of at least 6."""
    good, ve, dp, tt = band_flight(pm, air, h_top, ds, v0, gamma, mu, alpha_lo, alpha_hi, v_min, v_max,
                                   ends_on_runway, max_sink, wings_level_ft)
    if good and not _fast_inside(fast_vf, fmaps, h_top - 0.5 * ds, v0, gamma, work):
        good = False
    return good, ve, dp, tt


@nb.njit(cache=True)
def band_flight(pm, air, h_top, ds, v0, gamma, mu, alpha_lo, alpha_hi, v_min, v_max, ends_on_runway, max_sink,
                wings_level_ft):
    """band_step's descent and rules without its fast-basin test (testbed.energy_read
    applies the same rules to a tabulated descent: band_admits, then sink_within)."""
    if not band_admits(h_top - ds, gamma, mu, wings_level_ft):
        return False, v0, 0.0, 0.0
    good, ve, dp, tt = descend(pm, air, ds, v0, gamma, mu, alpha_lo, alpha_hi, v_min, v_max)
    return good and sink_within(ve, gamma, ends_on_runway, max_sink), ve, dp, tt


@nb.njit(cache=True)
def band_admits(h_end, gamma, mu, wings_level_ft):
    """The band's rules before its descent, by the height h_end (ft) it ends at: wings
    level in a band that ends below wings_level_ft, no steeper than FINAL_MIN_GAMMA_RAD in
    one that ends below FINAL_BELOW_FT."""
    if mu != 0.0 and h_end < wings_level_ft - 1e-6:
        return False
    return not (gamma < FINAL_MIN_GAMMA_RAD and h_end < FINAL_BELOW_FT - 1e-6)


@nb.njit(cache=True)
def sink_within(ve, gamma, ends_on_runway, max_sink):
    """The band's rule after its descent: in the band that ends on the runway, the
    touchdown sink -V sin(gamma) (ft/s, V the end speed) within max_sink."""
    return not (ends_on_runway and -ve * math.sin(gamma) > max_sink)


@nb.njit(cache=True)
def band_tables(pm, fast_vf, fmaps, h_top, ds, v_nodes, gammas, mus, alpha_lo, alpha_hi, v_min, v_max,
                ends_on_runway, max_sink, wings_level_ft):
    """(ok, v_end, dpsi, t) per (V node, control) for the band from h_top down ds ft."""
    n_v, n_c = v_nodes.shape[0], gammas.shape[0]
    ok = np.zeros((n_v, n_c), dtype=np.bool_)
    v_end, dpsi, t = np.zeros((n_v, n_c)), np.zeros((n_v, n_c)), np.zeros((n_v, n_c))
    work, air = np.empty(6), band_air(pm, h_top, ds)
    for l in range(n_v):
        for c in range(n_c):
            ok[l, c], v_end[l, c], dpsi[l, c], t[l, c] = band_step(
                pm, air, fast_vf, fmaps, h_top, ds, v_nodes[l], gammas[c], mus[c], alpha_lo, alpha_hi, v_min, v_max,
                ends_on_runway, max_sink, wings_level_ft, work)
    return ok, v_end, dpsi, t
