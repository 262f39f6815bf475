"""The terminal part of the energy-aware march: gamma a state below a set height.

Why: the energy-aware march (testbed.energy_slow) holds a flight-path angle over each
height band and switches it for free at every band top. Near the ground its bands are 20
ft deep and last well under a second, so its plan can end a -10 deg glide at 20 ft and ask
for -3 deg over the last band, which the vehicle cannot follow: it needs about 2 s to pull
up, and the x-short touchdowns follow (careless-pilot.toml: 51 of 56 misses were
touchdowns, 48 of them outside the box in x, 35 of those short; a reading at h = 1.4 ft,
gamma = -3.4 deg, 144 ft short still said inside, as -1 deg over the last 1.4 ft would
float to the box). Below the scenario key gamma_state_below_ft gamma is therefore a state
of the march, (x, y, psi, V, gamma), and a pseudo-control is a *target* flight-path angle
gamma_c and a bank |mu| held over the band, flown as the safety controller flies the plan
(testbed.safety): the lift that brings gamma to gamma_c at GAMMA_GAIN_PER_S,
L cos(mu) = V k (gamma_c - gamma) + g cos(gamma), clipped to what alpha in its box gives.
So gamma, V, psi, the time and the ground track are integrated down the band together
(midpoint rule in height, SUBSTEPS), and the touchdown sink is the one gamma reaches.

The target at h = 0 adds the touchdown sink -V sin(gamma) to energy_slow's, in units of
its limit (as the box's terms are in theirs), so the plan keeps a margin on the sink it
actually reaches (with the sink only a hard limit, the first terminal march flew to 20
ft/s and JSBSim's attitude lag took 53 of 200 careless-pilot.toml touchdowns over
it). The rest is energy_slow's: the same box and speed targets, wind corners, constraint, wings level below
wings_level_below_ft and targets no steeper than FINAL_MIN_GAMMA_RAD. The fast basin is not
a condition here: the terminal march models the flare itself (the fast margin still
enters the envelope's margin). The 4-D band just above the top reads the terminal value
at its own held gamma (the 4-D model arrives with it); the 4-D value stored at the top is
the best gamma's (min over the gamma nodes), for the pictures. Above that band the 4-D
march switches gamma for free as before.
Gamma axis: from the scenario's [envelope] gamma_state_min_deg (-11.5 deg by default)
to GAMMA_HI_DEG, uniform in GAMMA_STEP_DEG; a reading steeper than the axis is outside (it
cannot pull up in time, by the march's own standard), shallower is read at the axis end.
The default axis serves a terminal march near the ground; a march carried up to where the
glide is steeper (a 6-D value over the whole domain, scenarios/quickstart-6d.toml) needs
the axis down to the steep glides it flies.
"""

import math

import numba as nb
import numpy as np

from testbed.energy_slow import FINAL_BELOW_FT, FINAL_MIN_GAMMA_RAD, OUTSIDE, _admissible, located_ends
from testbed.pointmass import air_at, lift_drag_for_lift_in
from testbed.rlv_systems import _grid_index, _periodic_cell

GAMMA_GAIN_PER_S = 1.0  # k of the controller's flight-path law (testbed.safety flies the same)
SUBSTEPS = 8  # midpoint steps per band: gamma moves at up to k (gamma_c - gamma) per second
GAMMA_HI_DEG, GAMMA_STEP_DEG = -1.0, 1.5  # the gamma axis's top and step (deg): -10 and -1 on nodes


def gamma_axis(lo_deg):
    """(lo rad, step rad, n) of the terminal march's gamma axis from lo_deg (deg, a whole
    number of GAMMA_STEP_DEG below GAMMA_HI_DEG: testbed.scenario checks it) to GAMMA_HI_DEG."""
    n = int(round((GAMMA_HI_DEG - lo_deg) / GAMMA_STEP_DEG)) + 1
    return math.radians(GAMMA_HI_DEG - GAMMA_STEP_DEG * (n - 1)), math.radians(GAMMA_STEP_DEG), n


@nb.njit(cache=True)
def _rates(pm, rho, a, g, v, gamma, gamma_c, cos_mu, sin_mu, alpha_lo, alpha_hi):
    """(ok, dV, dgamma, dpsi, dt, dtrack) per ft of descent flying the controller's law
    toward gamma_c banked mu (cos and sin) in air (rho, a, g); ok False where the vehicle
    is not descending."""
    cg = math.cos(gamma)
    want = (v * GAMMA_GAIN_PER_S * (gamma_c - gamma) + g * cg) / cos_mu
    lift, drag = lift_drag_for_lift_in(pm, rho, a, v, want, alpha_lo, alpha_hi)
    sink = -v * math.sin(gamma)
    if sink <= 0.0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0
    return (True, (-drag - g * math.sin(gamma)) / sink, (lift * cos_mu - g * cg) / v / sink,
            lift * sin_mu / (v * cg) / sink, 1.0 / sink, v * cg / sink)


@nb.njit(cache=True)
def band_air(pm, h_top, ds):
    """(3,): pointmass.air_at at the middle of the band from h_top down ds ft (floored at
    the runway)."""
    air = np.empty(3)
    air[0], air[1], air[2] = air_at(pm, max(h_top - 0.5 * ds, 0.0))
    return air


@nb.njit(cache=True)
def descend(pm, air, ds, v0, gamma0, gamma_c, mu, alpha_lo, alpha_hi, v_min, v_max):
    """Fly toward gamma_c banked |mu| down ds ft from (V0 ft/s, gamma0 rad) in the air at
    the band's middle (air: pointmass.air_at there; a terminal band is at most a few tens
    of feet deep), SUBSTEPS midpoint steps in height: (admissible, V ft/s and gamma rad at
    the bottom, heading change rad (for mu > 0), time s, ground track ft)."""
    rho, a, g = air[0], air[1], air[2]
    cos_mu, sin_mu = math.cos(mu), math.sin(mu)  # once, not at each of the 8 rates
    v, gamma, dpsi, t, track = v0, gamma0, 0.0, 0.0, 0.0
    if ds <= 0.0:
        return True, v, gamma, 0.0, 0.0, 0.0
    step = ds / SUBSTEPS
    for s in range(SUBSTEPS):
        ok, dv1, dg1, _p, _t, _x = _rates(pm, rho, a, g, v, gamma, gamma_c, cos_mu, sin_mu, alpha_lo, alpha_hi)
        if not ok:
            return False, v, gamma, dpsi, t, track
        vm, gm = v + 0.5 * step * dv1, gamma + 0.5 * step * dg1
        if vm <= 1.0 or gm >= 0.0:
            return False, v, gamma, dpsi, t, track
        ok, dv2, dg2, dp2, dt2, dx2 = _rates(pm, rho, a, g, vm, gm, gamma_c, cos_mu, sin_mu, alpha_lo, alpha_hi)
        if not ok:
            return False, v, gamma, dpsi, t, track
        v += step * dv2
        gamma += step * dg2
        dpsi += step * dp2
        t += step * dt2
        track += step * dx2
        if v < v_min - 1e-6 or v > v_max + 1e-6 or gamma >= 0.0:
            return False, v, gamma, dpsi, t, track
    return True, v, gamma, dpsi, t, track


@nb.njit(cache=True)
def band_step(pm, air, h_top, ds, v0, gamma0, gamma_c, mu, alpha_lo, alpha_hi, v_min, v_max, ends_on_runway,
              max_sink, wings_level_ft):
    """One pseudo-control (target gamma_c, |mu|) from (V0, gamma0) at h_top down ds ft (air:
    band_air(pm, h_top, ds)) with the terminal march's admissibility (module docstring;
    wings level in a band ending below wings_level_ft): (admissible, V, gamma at the
    bottom, heading change rad, time s, ground track ft)."""
    if mu != 0.0 and h_top - ds < wings_level_ft - 1e-6:
        return False, v0, gamma0, 0.0, 0.0, 0.0
    if gamma_c < FINAL_MIN_GAMMA_RAD and h_top - ds < FINAL_BELOW_FT - 1e-6:
        return False, v0, gamma0, 0.0, 0.0, 0.0
    good, ve, ge, dp, tt, track = descend(pm, air, ds, v0, gamma0, gamma_c, mu, alpha_lo, alpha_hi, v_min, v_max)
    if good and ends_on_runway and -ve * math.sin(ge) > max_sink:
        good = False
    return good, ve, ge, dp, tt, track


@nb.njit(cache=True)
def band_tables(pm, air, h_top, ds, v_nodes, g_nodes, gammas, mus, alpha_lo, alpha_hi, v_min, v_max, ends_on_runway,
                max_sink, wings_level_ft):
    """(ok, v_end, g_end, dpsi, t, track) per (V node, gamma node, control) for the band
    from h_top down ds ft (air: band_air(pm, h_top, ds))."""
    n_v, n_g, n_c = v_nodes.shape[0], g_nodes.shape[0], gammas.shape[0]
    ok = np.zeros((n_v, n_g, n_c), dtype=np.bool_)
    v_end, g_end = np.zeros((n_v, n_g, n_c)), np.zeros((n_v, n_g, n_c))
    dpsi, t, track = np.zeros((n_v, n_g, n_c)), np.zeros((n_v, n_g, n_c)), np.zeros((n_v, n_g, n_c))
    for l in range(n_v):
        for m in range(n_g):
            for c in range(n_c):
                ok[l, m, c], v_end[l, m, c], g_end[l, m, c], dpsi[l, m, c], t[l, m, c], track[l, m, c] = band_step(
                    pm, air, h_top, ds, v_nodes[l], g_nodes[m], gammas[c], mus[c], alpha_lo, alpha_hi, v_min, v_max,
                    ends_on_runway, max_sink, wings_level_ft)
    return ok, v_end, g_end, dpsi, t, track


@nb.njit(cache=True)
def _speed_gamma(v, i, j, k, l, fv, m, fg):
    """Bilinear in (V, gamma) of v at the (x, y, psi) node (i, j, k): four neighbours in
    memory (gamma is the last axis)."""
    a = v[i, j, k, l, m] * (1.0 - fg) + v[i, j, k, l, m + 1] * fg
    b = v[i, j, k, l + 1, m] * (1.0 - fg) + v[i, j, k, l + 1, m + 1] * fg
    return a * (1.0 - fv) + b * fv


@nb.njit(cache=True)
def _quad5_cell(v, i, fx, j, fy, k, k1, fp, l, fv, m, fg):
    """Multilinear value of v (nx, ny, npsi, nV, ngamma) on a located cell."""
    total = 0.0
    for a in range(2):
        wa = fx if a else 1.0 - fx
        if wa == 0.0:
            continue
        for b in range(2):
            wb = wa * (fy if b else 1.0 - fy)
            if wb == 0.0:
                continue
            p0 = _speed_gamma(v, i + a, j + b, k, l, fv, m, fg)
            p1 = _speed_gamma(v, i + a, j + b, k1, l, fv, m, fg)
            total += wb * (p0 * (1.0 - fp) + p1 * fp)
    return total


@nb.njit(cache=True)
def speed_gamma_cell(speed, gamma, axes):
    """(l, fv, m, fg): the V and gamma cells of (speed ft/s, gamma rad) on axes (quad5's)."""
    l, fv = _grid_index(speed, 0.0, axes[11], axes[12], int(axes[13]))
    m, fg = _grid_index(gamma, 0.0, axes[14], axes[15], int(axes[16]))
    return l, fv, m, fg


@nb.njit(cache=True)
def quad5(v, x, y, psi, speed, gamma, axes):
    """values v (nx, ny, npsi, nV, ngamma) at physical (x ft, y ft, psi rad, V ft/s, gamma
    rad), multilinear; axes = energy_slow.quad's 14 entries then [gamma_lo, dgamma, ngamma]."""
    i, fx = _grid_index(x, axes[0], axes[1], axes[2], int(axes[3]))
    j, fy = _grid_index(y, axes[4], axes[5], axes[6], int(axes[7]))
    l, fv, m, fg = speed_gamma_cell(speed, gamma, axes)
    k, k1, fp = _periodic_cell(psi, axes[8], axes[9], int(axes[10]))
    return _quad5_cell(v, i, fx, j, fy, k, k1, fp, l, fv, m, fg)


@nb.njit(cache=True)
def worst_corner5(v, x1, y1, p1, l, fv, m, fg, t_s, wind, axes, bound):
    """energy_slow.worst_corner on the 5-D value, its V and gamma cell (l, fv, m, fg)
    located by the caller (speed_gamma_cell): (max over the wind box's corners of the value
    at (x1 + W_x t_s, y1 + W_y t_s, p1), its corner a, b), stopping at the first corner at
    or above `bound`."""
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
            val = _quad5_cell(v, i, fx, j1 if b else j0, fy1 if b else fy0, k, k1, fp, l, fv, m, fg)
            if val > worst:
                worst, wa, wb = val, a, b
                if worst >= bound:
                    return worst, wa, wb
    return worst, wa, wb


@nb.njit(cache=True)
def on_gamma_axis(gamma, axes):
    """gamma (rad) clamped to the gamma axis of axes (quad5's), as the terminal reading
    flies it."""
    return min(max(gamma, axes[14]), axes[14] + axes[15] * (axes[16] - 1))


@nb.njit(cache=True)
def arc_end(x0, y0, s0, c0, length, turn):
    """End (x, y) of a track of `length` ft from a heading of sine s0 and cosine c0,
    turning by `turn` rad (a circular arc: the terminal bands are thin)."""
    if abs(turn) > 1e-12:
        r = length / turn
        st, ct = math.sin(turn), math.cos(turn)
        return x0 + r * (s0 * ct + c0 * st - s0), y0 - r * (c0 * ct - s0 * st - c0)
    return x0 + length * c0, y0 + length * s0


@nb.njit(cache=True, parallel=True)
def _speed_gamma_slices(v_old, cells_i, cells_f, out):
    """out[c, i, j, k]: v_old (x, y, psi, V, gamma) at the (x, y, psi) node (i, j, k),
    bilinear in (V, gamma) at control c's end cell (cells_i[c] = (l, m), cells_f[c] =
    (fv, fg)): the 3-D field one control's band ends are read in."""
    n_c, n_x, n_y, n_p = out.shape
    for i in nb.prange(n_x):
        for c in range(n_c):
            l, fv, m, fg = cells_i[c, 0], cells_f[c, 0], cells_i[c, 1], cells_f[c, 1]
            for j in range(n_y):
                for k in range(n_p):
                    out[c, i, j, k] = _speed_gamma(v_old, i, j, k, l, fv, m, fg)


@nb.njit(cache=True)
def _slice_cell(s, c, i, fx, j, fy, k, k1, fp):
    """_quad5_cell on slice c of _speed_gamma_slices (s[c]): the same terms in the same
    order (a zero weight adds a zero to the sum of finite values, where _quad5_cell skips
    the term), so the same value."""
    gx, gy, gp = 1.0 - fx, 1.0 - fy, 1.0 - fp
    total = 0.0
    total += gx * gy * (s[c, i, j, k] * gp + s[c, i, j, k1] * fp)
    total += gx * fy * (s[c, i, j + 1, k] * gp + s[c, i, j + 1, k1] * fp)
    total += fx * gy * (s[c, i + 1, j, k] * gp + s[c, i + 1, j, k1] * fp)
    total += fx * fy * (s[c, i + 1, j + 1, k] * gp + s[c, i + 1, j + 1, k1] * fp)
    return total


@nb.njit(cache=True)
def _worst_slice(s, c, xi0, xi1, xf0, xf1, yi0, yi1, yf0, yf1, k, k1, fp, bound):
    """worst_corner5 on slice c, the x and y cells of the wind corners located (axis_cells);
    scalars and the slice's index, not views (energy_slow._worst_located)."""
    worst = -1e300
    for a in range(2):
        i, fx = (xi1, xf1) if a else (xi0, xf0)
        for b in range(2):
            j, fy = (yi1, yf1) if b else (yi0, yf0)
            val = _slice_cell(s, c, i, fx, j, fy, k, k1, fp)
            if val > worst:
                worst = val
                if worst >= bound:
                    return worst
    return worst


@nb.njit(cache=True)
def _arcs(psis, turns, lengths, axes, dx, dy, cells, fp):
    """Per psi node k and candidate q (turn rad, track ft): the end's offset (dx, dy ft,
    arc_end's numbers) and psi cell (cells[k, q] = its two nodes, fp the fraction)."""
    for k in range(psis.shape[0]):
        s0, c0 = math.sin(psis[k]), math.cos(psis[k])
        for q in range(turns.shape[0]):
            dx[k, q], dy[k, q] = arc_end(0.0, 0.0, s0, c0, lengths[q], turns[q])
            cells[k, q, 0], cells[k, q, 1], fp[k, q] = _periodic_cell(psis[k] + turns[q], axes[8], axes[9],
                                                                       int(axes[10]))


@nb.njit(cache=True, parallel=True)
def _band_node(v_old, l, m, slices, slice_of, xi, xf, yi, yf, cells, fp, constraint, out):
    """out[:, :, :, l, m] of glide_band for the (V, gamma) node (l, m), its candidates
    located and read in their slices (slice_of[q])."""
    n_x, n_y, n_p = constraint.shape
    n_q = slice_of.shape[0]
    for i in nb.prange(n_x):
        first = -1  # the best candidate at the previous node
        for j in range(n_y):
            for k in range(n_p):
                floor = constraint[i, j, k]
                if floor > 0.0:
                    out[i, j, k, l, m] = v_old[i, j, k, l, m]
                    continue
                best, best_at = 1e300, -1
                for n in range(-1, n_q):
                    if n == -1:
                        if first < 0:
                            continue
                        q = first
                    else:
                        q = n
                        if q == first:
                            continue
                    worst = _worst_slice(slices, slice_of[q], xi[i, k, q, 0], xi[i, k, q, 1], xf[i, k, q, 0],
                                         xf[i, k, q, 1], yi[j, k, q, 0], yi[j, k, q, 1], yf[j, k, q, 0],
                                         yf[j, k, q, 1], cells[k, q, 0], cells[k, q, 1], fp[k, q], best)
                    if worst < best:
                        best, best_at = worst, q
                        if best <= floor:
                            break
                first = best_at
                if best == 1e300:
                    best = max(OUTSIDE, floor)
                out[i, j, k, l, m] = max(best, floor)


def glide_band(v_old, xs, ys, psis, axes, ok, v_end, g_end, dpsi, t_band, track, wind, constraint, out):
    """One terminal band: out[i, j, k, l, m] = max(constraint, min over admissible
    (gamma_c, |mu|) and turn sides of max over wind corners of v_old at the end). Tables per
    (V node l, gamma node m, control c) from band_tables; wind = [wx_lo, wx_hi, wy_lo,
    wy_hi] ft/s. Exact pruning as energy_slow.glide_band_speed: the previous psi node's
    best candidate first, wind corners stopped at the best so far, the search stopped at
    the constraint. One (V, gamma) node at a time: each control's end field in (x, y, psi)
    (its V and gamma interpolated once, _speed_gamma_slices) and each candidate's end
    offsets and cells are found before the sweep over the (x, y, psi) nodes (the same
    numbers, in the same order, as finding them at each node: the same values)."""
    n_v, n_g, n_c = ok.shape
    slices = np.empty((n_c,) + constraint.shape)
    for l in range(n_v):
        for m in range(n_g):
            controls = np.flatnonzero(ok[l, m])
            candidates = [(n, c, side) for n, c in enumerate(controls) for side in (-1, 0, 1)
                          if _admissible(ok[l], dpsi[l], m, c, side)]  # the search order: c * 3 + side + 1
            cells_i, cells_f = np.zeros((len(controls), 2), dtype=np.int64), np.zeros((len(controls), 2))
            for n, c in enumerate(controls):
                cells_i[n, 0], cells_f[n, 0], cells_i[n, 1], cells_f[n, 1] = speed_gamma_cell(
                    v_end[l, m, c], g_end[l, m, c], axes)
            _speed_gamma_slices(v_old, cells_i, cells_f, slices[:len(controls)])
            slice_of = np.array([n for n, _c, _s in candidates], dtype=np.int64)
            turns = np.array([side * dpsi[l, m, c] for _n, c, side in candidates])
            lengths = np.array([track[l, m, c] for _n, c, _s in candidates])
            t_s = np.array([t_band[l, m, c] for _n, c, _s in candidates])
            dx, dy = np.empty((len(psis), len(candidates))), np.empty((len(psis), len(candidates)))
            cells, fp = np.empty((len(psis), len(candidates), 2), dtype=np.int64), np.empty(dx.shape)
            _arcs(psis, turns, lengths, axes, dx, dy, cells, fp)
            xi, xf, yi, yf = located_ends(xs, ys, dx, dy, t_s, wind, axes)
            _band_node(v_old, l, m, slices, slice_of, xi, xf, yi, yf, cells, fp, constraint, out)
