"""Compiled point queries of the envelope's value functions, shared by the envelope's
margin and the safety controller.

The slow value is stored on height levels (testbed.envelope.slow_by_height). Between two
levels it is not interpolated in height: near the ground the slow safe set is a thin
wedge slanting along the glide path, which a linear blend of two levels hundreds of feet
of ground track apart misses. A descending state is instead carried down along its own
flight path (its V, gamma and psi held, the wind at a corner of the bound) to a stored
level, and the value is read there; the worst of the four corners counts. Holding the
flight path is one admissible choice among the controls the value minimises over, so
this reads the margin low, never high.

The reading is continuous along a trajectory, which a threshold on it needs (a margin
that jumps lets the safety controller take over already outside). A state between
levels k and k+1 blends its readings at level k and at level k-1, weighted by where it
lies in the band, so that at every level the reading from above meets the one from
below (both are then one full band down). A state that is level or climbing (gamma >=
-0.5 deg) is read by plain interpolation; between -0.5 and -2 deg the two readings are
blended linearly in gamma.
"""

import math

import numba as nb
import numpy as np

from reach import interpolation
from testbed.pointmass import lift_drag_gravity
from testbed.rlv_systems import _periodic_cell
from testbed.winds import wind_bound

MIN_DESCENT_RAD = math.radians(0.5)  # shallower: read by plain interpolation
FULL_DESCENT_RAD = math.radians(2.0)  # steeper: read along the flight path alone


def lookup_args(vf):
    """A value function as the arrays the compiled lookup reads."""
    g = vf.grid
    return (np.ascontiguousarray(vf.values).ravel(), g.shape_array, g.strides_array, g.lo, g.hi, g.spacing,
            g.periodic_array)


@nb.njit(cache=True)
def stretch(q, s, c):
    """Physical q to grid coordinate (testbed.stretch.to_grid) for one number."""
    return s * math.asinh((q - c) / s) if s > 0.0 else q


@nb.njit(cache=True)
def lookup(vf, x, grad):
    """Clamp x (grid coordinates) onto the grid's non-periodic bounds in place, then the
    interpolated value there (writing its gradient into grad) and whether x was on the grid."""
    flat, shape, strides, lo, hi, dx, periodic = vf
    on_grid = True
    for k in range(x.shape[0]):
        if not periodic[k]:
            if x[k] < lo[k]:
                x[k], on_grid = lo[k], False
            elif x[k] > hi[k]:
                x[k], on_grid = hi[k], False
    value = interpolation.value_and_gradient(flat, shape, strides, lo, dx, periodic, x, grad)
    return value, on_grid and math.isfinite(value)


@nb.njit(cache=True)
def _along_path(state, vf, level, drop_ft, maps, wind, cot, sink, point, grad):
    """(value, on grid) at the stored level (an index) after the state's own flight path
    has descended drop_ft (cot: ground feet per foot of descent; sink ft/s), the worst of
    the wind box's corners (wind = wx_lo, wx_hi, wy_lo, wy_hi ft/s); point and grad (4)
    receive that corner's grid point (h unset) and gradient (x, y, psi; grad[0] unset)."""
    psi = state[5]
    best, best_on = -1e300, True
    for corner in range(4):
        wx = wind[0] if corner < 2 else wind[1]
        wy = wind[2] if corner % 2 == 0 else wind[3]
        x = stretch(state[1] + (cot * math.cos(psi) + wx / sink) * drop_ft, maps[1], 0.0)
        y = stretch(state[2] + (cot * math.sin(psi) + wy / sink) * drop_ft, maps[2], 0.0)
        value, dvdx, dvdy, dvdpsi, on = level_value(vf, level, x, y, psi)
        if value > best:
            best, best_on = value, on
            point[1], point[2], point[3] = x, y, psi
            grad[1], grad[2], grad[3] = dvdx, dvdy, dvdpsi
    return best, best_on


@nb.njit(cache=True)
def _add_gradient(acc, weight, grad, point, maps):
    """acc += weight * grad, grad taken from grid units at point to per physical ft (x, y)."""
    for axis in (1, 2):
        s = maps[axis]
        acc[axis] += weight * grad[axis] / (math.cosh(point[axis] / s) if s > 0.0 else 1.0)
    acc[3] += weight * grad[3]


@nb.njit(cache=True)
def slow_value(state, vf, levels_ft, maps, wind_altitude_ft, wind_bounds, point, grad, work):
    """(value, on grid) of the slow value function for state (h, x, y, V, gamma, psi),
    read as the module docstring says. point (4) receives the state's grid point; grad (4)
    the reading's gradient in x and y (per ft, the state's own: a path reading shifts with
    it) and psi (per rad, with the path's direction held), grad[0] = 0; at a path reading
    the worst corner's. work: scratch of at least 24. levels_ft: the physical heights of
    the slow grid's h nodes; maps = [s_h, s_x, s_y]."""
    h, v, gamma, psi = state[0], state[3], state[4], state[5]
    n = levels_ft.shape[0]
    k = 0
    while k + 1 < n and levels_ft[k + 1] <= h:
        k += 1
    q, gq, wind, acc = work[0:4], work[4:8], work[8:12], work[12:16]
    acc[:] = 0.0
    w_path = min((-gamma - MIN_DESCENT_RAD) / (FULL_DESCENT_RAD - MIN_DESCENT_RAD), 1.0)
    if k + 1 >= n:
        w_path = 0.0
    value, on = 0.0, True
    if w_path > 0.0:
        sink = -v * math.sin(gamma)
        cot = v * math.cos(gamma) / sink
        wind[0], wind[1], wind[2], wind[3] = wind_bound(wind_altitude_ft, wind_bounds, max(h, 0.0))
        at, at_grad = work[16:20], work[20:24]
        # between levels k and k+1, blend the readings at levels k and k-1 by where the state
        # lies in the band: at each level the reading from above meets the one from below
        # (the runway's level has none below: the grid's levels under h = 0 are padding)
        frac = (h - levels_ft[k]) / (levels_ft[k + 1] - levels_ft[k]) if k >= 1 and levels_ft[k - 1] >= 0.0 else 1.0
        for level, weight in ((k, frac), (k - 1, 1.0 - frac)):
            if weight > 0.0:
                read, read_on = _along_path(state, vf, level, h - levels_ft[level], maps, wind, cot, sink, at, at_grad)
                value += w_path * weight * read
                on = on and read_on
                _add_gradient(acc, w_path * weight, at_grad, at, maps)
    point[0], point[1] = stretch(h, maps[0], 0.0), stretch(state[1], maps[1], 0.0)
    point[2], point[3] = stretch(state[2], maps[2], 0.0), psi
    if w_path < 1.0:  # level, climbing or shallow: the plain reading, blended in gamma
        q[:] = point
        plain, plain_on = lookup(vf, q, gq)
        value += (1.0 - w_path) * plain
        on = on and plain_on
        _add_gradient(acc, 1.0 - w_path, gq, q, maps)
    grad[0], grad[1], grad[2], grad[3] = 0.0, acc[1], acc[2], acc[3]
    return value, on


@nb.njit(cache=True)
def slow_values(states, vf, levels_ft, maps, wind_altitude_ft, wind_bounds, sign):
    """sign * slow_value for each row of states (n, 6); NaN off the grid."""
    out = np.empty(states.shape[0])
    point, grad, work = np.empty(4), np.empty(4), np.empty(24)
    for i in range(states.shape[0]):
        value, on = slow_value(states[i], vf, levels_ft, maps, wind_altitude_ft, wind_bounds, point, grad, work)
        out[i] = sign * value if on else np.nan
    return out


PLAN_LOOK_AHEAD_FT = 50.0  # the slow plan looks at least this far down


@nb.njit(cache=True)
def _inv_stretch_slope(q, s):
    """d(xi)/dq of the stretch (testbed.stretch) at physical q: 1 / sqrt(1 + (q / s)^2)."""
    return 1.0 / math.sqrt(1.0 + (q / s) ** 2) if s > 0.0 else 1.0


@nb.njit(cache=True)
def level_value(vf, level, x, y, psi):
    """(value, dV/dx, dV/dy, dV/dpsi, on grid) of a slow value function (axes h, x, y,
    psi; psi periodic) on its h node `level` (an index) at grid coordinates x, y (clamped
    onto the grid; on grid False where they were outside it) and psi: trilinear in (x, y,
    psi), the gradient per grid unit. Every path reading and every plan arc ends on a
    stored level, where half the corners of a 4-D lookup carry zero weight; scalar locals
    keep it free of allocation."""
    flat, shape, strides, lo, hi, dx, _periodic = vf
    on_grid = lo[1] <= x <= hi[1] and lo[2] <= y <= hi[2]
    sx = (min(max(x, lo[1]), hi[1]) - lo[1]) / dx[1]
    i = min(int(sx), shape[1] - 2)
    fx = sx - i
    sy = (min(max(y, lo[2]), hi[2]) - lo[2]) / dx[2]
    j = min(int(sy), shape[2] - 2)
    fy = sy - j
    k0, k1, fp = _periodic_cell(psi, lo[3], dx[3], shape[3])
    base = level * strides[0] + i * strides[1] + j * strides[2]
    a0, a1 = base + k0 * strides[3], base + k1 * strides[3]
    ox, oy = strides[1], strides[2]
    d00, d10 = flat[a1] - flat[a0], flat[a1 + ox] - flat[a0 + ox]
    d01, d11 = flat[a1 + oy] - flat[a0 + oy], flat[a1 + ox + oy] - flat[a0 + ox + oy]
    # psi-blended values at the four (x, y) corners of the cell
    v00, v10 = flat[a0] + fp * d00, flat[a0 + ox] + fp * d10
    v01, v11 = flat[a0 + oy] + fp * d01, flat[a0 + ox + oy] + fp * d11
    low, high = v00 + fx * (v10 - v00), v01 + fx * (v11 - v01)
    dvdx = ((1.0 - fy) * (v10 - v00) + fy * (v11 - v01)) / dx[1]
    dvdpsi = ((1.0 - fy) * (d00 + fx * (d10 - d00)) + fy * (d01 + fx * (d11 - d01))) / dx[3]
    value = low + fy * (high - low)
    return value, dvdx, (high - low) / dx[2], dvdpsi, on_grid and math.isfinite(value)


@nb.njit(cache=True)
def slow_plan(state, vf, levels_ft, maps, wind_altitude_ft, wind_bounds, combo_v, combo_gamma, combo_turn,
              combo_count):
    """The slow problem's plan at state (h, x, y, V, gamma, psi): the pseudo-control (its
    gamma rad and signed turn rate rad/s) whose arc down to the highest stored level at
    least PLAN_LOOK_AHEAD_FT below ends where the stored value, worst over the wind
    bound, is lowest: nearly the choice the height march makes (testbed.envelope
    .slow_by_height), read at the state. The worst wind is taken to first order: one
    lookup at the mid-wind arc end plus the gradient times the drift of the wind's
    half-range (the march takes the corners exactly). combo_*: SlowRLV's pseudo-controls per h level
    (rows), combo_count their number. Returns (gamma, turn, value); value 1e300 when no
    level lies below or no pseudo-control is offered."""
    h, x0, y0, psi0 = state[0], state[1], state[2], state[5]
    n = levels_ft.shape[0]
    k, target = -1, max(h - PLAN_LOOK_AHEAD_FT, 0.0)
    for i in range(n):  # the highest level at least the look-ahead below (the runway's at worst)
        if levels_ft[i] <= target + 1e-9:
            k = i
    row = 0
    for i in range(n):  # the pseudo-controls of the level nearest the state
        if abs(levels_ft[i] - h) < abs(levels_ft[row] - h):
            row = i
    best, best_gamma, best_turn = 1e300, 0.0, 0.0
    if k < 0:
        return best_gamma, best_turn, best
    drop = max(h - levels_ft[k], 1.0)
    wx_lo, wx_hi, wy_lo, wy_hi = wind_bound(wind_altitude_ft, wind_bounds, max(h, 0.0))
    wx_mid, wy_mid = 0.5 * (wx_lo + wx_hi), 0.5 * (wy_lo + wy_hi)
    wx_half, wy_half = 0.5 * (wx_hi - wx_lo), 0.5 * (wy_hi - wy_lo)
    s0, c0 = math.sin(psi0), math.cos(psi0)
    for c in range(int(combo_count[row])):
        v, gamma = combo_v[row, c], combo_gamma[row, c]
        sink = -v * math.sin(gamma)
        if sink <= 0.0:
            continue
        cot, omega_max = v * math.cos(gamma) / sink, combo_turn[row, c] / sink
        for side in range(-1, 2):
            if side != 0 and omega_max == 0.0:
                continue
            w = side * omega_max
            p1 = psi0 + w * drop
            if w != 0.0:
                dx, dy = cot * (math.sin(p1) - s0) / w, -cot * (math.cos(p1) - c0) / w
            else:
                dx, dy = cot * c0 * drop, cot * s0 * drop
            x1, y1 = x0 + dx + wx_mid / sink * drop, y0 + dy + wy_mid / sink * drop
            value, dvdx, dvdy, _dpsi, _on = level_value(vf, k, stretch(x1, maps[1], 0.0), stretch(y1, maps[2], 0.0), p1)
            # the worst corner to first order: the gradient (per physical ft) times the
            # drift the wind's half-range adds over the drop
            value += (abs(dvdx) * _inv_stretch_slope(x1, maps[1]) * wx_half
                      + abs(dvdy) * _inv_stretch_slope(y1, maps[2]) * wy_half) * drop / sink
            if value < best:
                best, best_gamma, best_turn = value, gamma, side * combo_turn[row, c]
    return best_gamma, best_turn, best


@nb.njit(cache=True)
def flare_margin(state, pm, alpha_max_rad, max_sink_fps):
    """How far inside the flare limit the state is, in units of the sink limit: the sink
    rate (ft/s) from which the hardest wings-level pull-up (the lift at alpha_max less the
    weight, held) still reaches max_sink_fps by the ground, sqrt(max_sink^2 + 2 a h), less
    the state's sink, over max_sink_fps. The fast grid's lowest cell is about a hundred
    feet tall, and a state inside it is judged as if it had that height to flare in: this
    necessary condition (it ignores the speed lost on the way) closes that gap."""
    h, v, gamma = max(state[0], 0.0), state[3], state[4]
    lift, _drag, g = lift_drag_gravity(pm, h, v, alpha_max_rad)
    pull = max(lift - g, 0.0)
    allowed = math.sqrt(max_sink_fps * max_sink_fps + 2.0 * pull * h)
    return (allowed + v * math.sin(gamma)) / max_sink_fps


@nb.njit(cache=True)
def flare_margins(states, pm, alpha_max_rad, max_sink_fps):
    """flare_margin for each row of states (n, 6)."""
    out = np.empty(states.shape[0])
    for i in range(states.shape[0]):
        out[i] = flare_margin(states[i], pm, alpha_max_rad, max_sink_fps)
    return out
