"""Compiled point queries of the envelope's value functions, shared by the envelope's
margin and the safety controller.

The slow value is stored on height levels (testbed.envelope.slow_by_height). Between two
levels it is not interpolated in height: near the ground the slow safe set is a thin
wedge slanting along the glide path, which a linear blend of two levels hundreds of feet
of ground track apart misses. A state between levels is instead carried down to the
level below along its own flight path (its V, gamma and psi held, the wind at a corner
of the bound), and the value is read there; the worst of the four corners counts. Holding
the flight path is one admissible choice among the controls the value minimises over, so
this reads the margin low, never high. A state that is not descending (gamma >= -0.5
deg) is read by plain interpolation.
"""

import math

import numba as nb
import numpy as np

from reach import interpolation
from testbed.pointmass import lift_drag_gravity
from testbed.winds import wind_bound

MIN_DESCENT_RAD = math.radians(0.5)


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
def slow_value(state, vf, levels_ft, maps, wind_altitude_ft, wind_bounds, point, grad, work):
    """(value, on grid) of the slow value function for state (h, x, y, V, gamma, psi),
    read as the module docstring says; point (4) and grad (4) receive the grid point read
    and the gradient there (for the worst corner); work: scratch of at least 8. levels_ft:
    the physical heights of the slow grid's h nodes; maps = [s_h, s_x, s_y]."""
    h, v, gamma, psi = state[0], state[3], state[4], state[5]
    n = levels_ft.shape[0]
    k = 0
    while k + 1 < n and levels_ft[k + 1] <= h:
        k += 1
    drop = h - levels_ft[k]
    if gamma > -MIN_DESCENT_RAD or drop <= 0.0 or k + 1 >= n:
        point[0], point[1] = stretch(h, maps[0], 0.0), stretch(state[1], maps[1], 0.0)
        point[2], point[3] = stretch(state[2], maps[2], 0.0), psi
        return lookup(vf, point, grad)
    sink = -v * math.sin(gamma)
    cot = v * math.cos(gamma) / sink
    wx_lo, wx_hi, wy_lo, wy_hi = wind_bound(wind_altitude_ft, wind_bounds, max(h, 0.0))
    q, gq = work[0:4], work[4:8]
    best, best_on = -1e300, True
    for corner in range(4):
        wx = wx_lo if corner < 2 else wx_hi
        wy = wy_lo if corner % 2 == 0 else wy_hi
        q[0] = stretch(levels_ft[k], maps[0], 0.0)
        q[1] = stretch(state[1] + (cot * math.cos(psi) + wx / sink) * drop, maps[1], 0.0)
        q[2] = stretch(state[2] + (cot * math.sin(psi) + wy / sink) * drop, maps[2], 0.0)
        q[3] = psi
        value, on = lookup(vf, q, gq)
        if value > best:
            best, best_on = value, on
            point[:] = q
            grad[:] = gq
    return best, best_on


@nb.njit(cache=True)
def slow_values(states, vf, levels_ft, maps, wind_altitude_ft, wind_bounds, sign):
    """sign * slow_value for each row of states (n, 6); NaN off the grid."""
    out = np.empty(states.shape[0])
    point, grad, work = np.empty(4), np.empty(4), np.empty(8)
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
def slow_plan(state, vf, levels_ft, maps, wind_altitude_ft, wind_bounds, combo_v, combo_gamma, combo_turn,
              combo_count, work):
    """The slow problem's plan at state (h, x, y, V, gamma, psi): the pseudo-control (its
    gamma rad and signed turn rate rad/s) whose arc down to the highest stored level at
    least PLAN_LOOK_AHEAD_FT below ends where the stored value, worst over the wind
    bound, is lowest: nearly the choice the height march makes (testbed.envelope
    .slow_by_height), read at the state. The worst wind is taken to first order: one
    lookup at the mid-wind arc end plus the gradient times the drift of the wind's
    half-range (the march takes the corners exactly). combo_*: SlowRLV's pseudo-controls per h level
    (rows), combo_count their number. Returns (gamma, turn, value); value 1e300 when no
    level lies below or no pseudo-control is offered. work: scratch of at least 8."""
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
    q, gq = work[0:4], work[4:8]
    s0, c0 = math.sin(psi0), math.cos(psi0)
    level = stretch(levels_ft[k], maps[0], 0.0)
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
            q[0], q[1], q[2], q[3] = level, stretch(x1, maps[1], 0.0), stretch(y1, maps[2], 0.0), p1
            value = lookup(vf, q, gq)[0]
            # the worst corner to first order: the gradient (per physical ft) times the
            # drift the wind's half-range adds over the drop
            value += (abs(gq[1]) * _inv_stretch_slope(x1, maps[1]) * wx_half
                      + abs(gq[2]) * _inv_stretch_slope(y1, maps[2]) * wy_half) * drop / sink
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
