"""Readings of the energy-aware slow value (testbed.energy_slow) at any state: the
march's own step from the stored level below (its descents interpolated from the
envelope's table, testbed.descent_table), its plan and worst wind. Kept apart from
the march so that the controller's choices can change without changing the envelope's
cache key."""

import math

import numba as nb
import numpy as np

from testbed.descent_table import CAN, FLY, cell, descent
from testbed.energy_slow import (FINAL_MIN_GAMMA_RAD, OUTSIDE, SUBSTEPS, _arc, _fast_inside, band_admits, band_air, descend,
                                 quad, sink_within, worst_corner)
from testbed.energy_terminal import arc_end, on_gamma_axis, quad5, speed_gamma_cell, worst_corner5
from testbed.energy_terminal import band_air as terminal_air
from testbed.energy_terminal import band_step as terminal_step
from testbed.queries import flare_margin, lookup, stretch
from testbed.winds import wind_bound

# The plan's tie (slow-value units, the box's tolerances): given the vehicle's actual bank
# and flight-path angle, the plan is the pseudo-control within PLAN_TIE of the best nearest
# the vehicle's attitude, |bank - actual bank| + PLAN_TIE_GAMMA_WEIGHT |gamma - actual
# gamma| (rad). The best of 60 pseudo-controls flips between near-equal ones from one
# decision to the next, which the inner loop cannot follow: +-30 and +-60 deg of bank every
# few tenths of a second in JSBSim traces (it overshoots: 47 deg of bank left at 18 ft),
# and target gammas 3 to 9 deg apart, each an alpha command from 0 to 20 deg and back
# within half a second (the flight-path law's lift saturates alpha for a 3 deg error), a
# dive begun at 90 ft and a touchdown 255 ft short. The margin read stays the best value.
# careless-pilot.toml (200 runs, seed 11, with the terminal march), the bank alone:
# 154, 172, 166 and 151 land with ties of 0, 0.005, 0.01 and 0.02. With the flight-path
# angle too (docs/envelope.md), weight 3 and tie 0.005: 197 land, 189 under the worst-case
# wind (183 and 183 with the bank alone); tie 0.01: 199 and 187; tie 0.02: 176 and 171;
# weight 10: 195; the gamma only after the bank (weight 0.001): 193.
PLAN_TIE = 0.005
# rad of bank per rad of flight-path angle in the plan's tie (the banks are 30 deg apart,
# the gammas 0.5 to 6 deg)
PLAN_TIE_GAMMA_WEIGHT = 3.0
# The tie measures the flight-path angle from the vehicle's, but from no steeper than
# this (rad; the final's steepest target, energy_slow.FINAL_MIN_GAMMA_RAD): nearest the
# attitude of a vehicle diving at -17 deg is another steep plan, and near-ties chosen
# that way held careless-pilot.toml's run 134 in a -17 to -20 deg dive from 1,600 ft to
# 130 ft, 1,800 ft short (docs/envelope.md). Measured (careless-pilot.toml, 200 runs each,
# seeds 11 and 12, sampled and worst-case winds): 780 of 800 land against 767 measured from
# the attitude itself (198, 192, 195, 195 against 197, 189, 193, 188), 2 severe misses
# against 7; touchdowns short of the box 1 against 7 (two of those 7 over 1,700 ft short).
PLAN_TIE_STEEPEST_RAD = FINAL_MIN_GAMMA_RAD


@nb.njit(cache=True)
def read(state, values, levels_ft, axes, pm, fast_vf, fmaps, gammas, mus, limits, wind_altitude_ft, wind_bounds,
         constraint_box, t_values, t_levels_ft, t_axes, d_good, d_flight, d_axes, out, bank_now=math.nan,
         stop_below=-math.inf):
    """The slow value at state (h, x, y, V, gamma, psi): the march's own step from the
    highest stored level below h, each pseudo-control's descent down to that level
    interpolated from the envelope's descent table (d_good, d_flight, d_axes:
    testbed.descent_table; exact at its nodes, flown where they disagree on whether it can
    fly; an empty table flies every descent: the march's step exactly). values (n_h, nx, ny, npsi, nV);
    limits = [alpha_lo, alpha_hi, V_min, V_max, max_sink, wings level below (ft)];
    constraint_box = [x_min, x_max, |y| max, x tolerance, y tolerance] (ft). At or below the terminal top (t_levels_ft[-1],
    when t_levels_ft has levels) the reading is the terminal march's step instead
    (read_terminal: t_values (n_t, nx, ny, npsi, nV, ngamma), t_axes quad5's), and the
    band just above it ends on the terminal value at each pseudo-control's own gamma
    (envelope._junction_band, the march's step). out (4, or 5: the warm
    start below) receives the plan: gamma rad (the target gamma in the terminal bands), signed bank rad,
    and the worst wind corner (W_x, W_y ft/s) of the best pseudo-control; given the
    vehicle's actual bank bank_now (rad), of the pseudo-control within PLAN_TIE of the best
    nearest its bank and its flight-path angle state[4] (_choose). Returns (value, on
    grid): the best value, whichever plan; OUTSIDE where no pseudo-control can fly.

    stop_below: the reading stops at the first pseudo-control that proves the value below
    it, returning that pseudo-control's value (an upper bound of the value, below
    stop_below) and out[:4] all NaN (no plan); the controller asks only "is the margin above
    the threshold?" of the states it does not fly to (SafetyController). Whether the value
    is below stop_below is exact either way; the value itself is exact when the reading
    did not stop (out finite), always with the default -inf.

    Warm start: where out has a fifth slot, the reading tries the pseudo-control out[4]
    first (then the others in their order, from it on) and leaves there the one of the
    best value (of a stopped reading: the one that proved the bound). A caller that keeps
    one buffer per kind of query (the controller's present, predicted and look-ahead
    states) reads, one decision after the last reading, a state near its last one, whose best
    pseudo-control is most often the same: tried first, it proves a stop at once, and the
    best so far it gives prunes the other pseudo-controls' wind corners sooner. The value
    and the plan do not depend on the order (every candidate within the tie of the best
    is evaluated in full, and the plan is chosen scanning them in the fixed order); a
    stopped reading's value (an upper bound) does."""
    h, x0, y0, v0, psi0 = state[0], state[1], state[2], state[3], state[5]
    n = levels_ft.shape[0]
    cons = -min(min((x0 - constraint_box[0]) / constraint_box[3], (constraint_box[1] - x0) / constraint_box[3]),
                (constraint_box[2] - abs(y0)) / constraint_box[4])
    on = axes[11] - 1e-9 <= v0 <= axes[11] + axes[12] * (axes[13] - 1) + 1e-9
    for q, base in ((x0, 0), (y0, 4)):
        xi = stretch(q, axes[base], 0.0)
        if not axes[base + 1] - 1e-9 <= xi <= axes[base + 1] + axes[base + 2] * (axes[base + 3] - 1) + 1e-9:
            on = False
    out[0], out[1], out[2], out[3] = state[4], 0.0, 0.0, 0.0
    stop = stop_below if cons < stop_below else -math.inf  # the domain term alone may keep the value above it
    if t_levels_ft.shape[0] > 1 and h <= t_levels_ft[t_levels_ft.shape[0] - 1] + 1e-9:
        value = read_terminal(state, t_values, t_levels_ft, t_axes, pm, gammas, mus, limits, wind_altitude_ft,
                              wind_bounds, out, bank_now, stop)
        return max(value, cons), on
    zero = 0
    while zero + 1 < n and levels_ft[zero] < -1e-6:
        zero += 1
    if h <= 1e-9:
        return max(quad(values[zero], x0, y0, psi0, v0, axes), cons), on
    k = zero
    while k + 1 < n and levels_ft[k + 1] < h - 1e-9:
        k += 1
    drop = h - levels_ft[k]
    w = np.empty(6)
    wind = wind_bound(wind_altitude_ft, wind_bounds, max(h - 0.5 * drop, 0.0))
    best, air, have_air = 1e300, np.empty((2 * SUBSTEPS, 3)), False
    dj, dt, dl, du = cell(d_axes, d_good.shape[0], levels_ft, k, drop, v0)  # the descent table's cell
    tie = PLAN_TIE if bank_now == bank_now else 0.0
    n_c, n_t = gammas.shape[0], t_levels_ft.shape[0]
    cand, first, best_c = _candidates(n_c), _first(out, n_c), -1
    # the band above the terminal top arrives with its held gamma: read there at that gamma
    junction = n_t > 1 and abs(levels_ft[k] - t_levels_ft[n_t - 1]) < 1e-6
    for step in range(n_c):
        c = (first + step) % n_c
        if not band_admits(h - drop, gammas[c], mus[c], limits[5]):
            continue
        status, ve, dp, tt = descent(d_good, d_flight, k, dj, dt, dl, du, c)
        if status == FLY:  # off the table, or the cell's nodes disagree: the descent itself
            if not have_air:
                air, have_air = band_air(pm, h, drop), True
            good, ve, dp, tt = descend(pm, air, drop, v0, gammas[c], mus[c], limits[0], limits[1], limits[2], limits[3])
        else:
            good = status == CAN
        if not (good and sink_within(ve, gammas[c], k == zero, limits[4])):
            continue
        fast = -1  # band_step's fast-basin test, made once the control could be recorded (exact)
        length = -drop / math.tan(gammas[c])
        for side in range(-1, 2):
            if (side != 0) != (mus[c] != 0.0):
                continue
            x1, y1, p1 = _arc(x0, y0, psi0, length, side * dp)
            # the wind corners stop once one is worse than the best so far plus the tie
            # (exact up to it)
            bound = np.nextafter(best + tie, np.inf)
            if junction:
                l, fv, m, fg = speed_gamma_cell(ve, gammas[c], t_axes)
                worst, a, b = worst_corner5(t_values[n_t - 1], x1, y1, p1, l, fv, m, fg, tt, wind, t_axes, bound)
            else:
                worst, a, b = worst_corner(values[k], x1, y1, p1, ve, tt, wind, axes, bound)
            if worst <= best + tie:
                if fast < 0:
                    fast = 1 if _fast_inside(fast_vf, fmaps, h - 0.5 * drop, v0, gammas[c], w) else 0
                if fast == 0:
                    break
                _record(cand, 3 * c + side + 1, worst, gammas[c], side * mus[c], wind[a], wind[2 + b])
                if worst < best:
                    best, best_c = worst, c
                if best < stop:
                    _stopped(out, best_c)
                    return max(best, cons), on
    if best == 1e300:
        return max(OUTSIDE, cons), on
    _choose(cand, best, tie, bank_now, state[4], out, best_c)
    return max(best, cons), on


@nb.njit(cache=True)
def _first(out, n_c):
    """The pseudo-control a reading tries first: out[4] where out has that slot and it
    names one of the n_c, else the first (read's docstring: the warm start)."""
    if out.shape[0] > 4 and 0.0 <= out[4] < n_c:
        return int(out[4])
    return 0


@nb.njit(cache=True)
def _stopped(out, best_c):
    """A reading that stopped: no plan (out[:4] NaN); the pseudo-control that proved the
    bound is the next reading's first (out[4], where out has it)."""
    out[0], out[1], out[2], out[3] = math.nan, math.nan, math.nan, math.nan
    if out.shape[0] > 4:
        out[4] = best_c


@nb.njit(cache=True)
def _candidates(n_c):
    """The candidate rows (value, gamma, bank, W_x, W_y) of a reading, one slot per
    pseudo-control and side in the fixed order (3 c + side + 1), all empty (value NaN):
    filled in whatever order the reading goes, chosen from in the fixed one (_choose)."""
    cand = np.empty((3 * n_c, 5))
    cand[:, 0] = np.nan
    return cand


@nb.njit(cache=True)
def _record(cand, slot, value, gamma, bank, wx, wy):
    """Fill the candidate row (value, gamma, bank, W_x, W_y) at its slot."""
    cand[slot, 0], cand[slot, 1], cand[slot, 2], cand[slot, 3], cand[slot, 4] = value, gamma, bank, wx, wy


@nb.njit(cache=True)
def _attitude_distance(bank, gamma, bank_now, gamma_now):
    """How far a pseudo-control (bank, gamma) is from the vehicle's attitude (bank_now,
    gamma_now), rad of bank: the plan's tie (PLAN_TIE_GAMMA_WEIGHT), gamma measured from
    no steeper than PLAN_TIE_STEEPEST_RAD."""
    return abs(bank - bank_now) + PLAN_TIE_GAMMA_WEIGHT * abs(gamma - max(gamma_now, PLAN_TIE_STEEPEST_RAD))


@nb.njit(cache=True)
def _choose(cand, best, tie, bank_now, gamma_now, out, best_c):
    """The plan (out: gamma, bank, W_x, W_y) among the filled candidate rows (value, gamma,
    bank, W_x, W_y; _candidates), scanned in the fixed order: with tie 0 the first of the
    best value; else, of those within tie of the best, the one nearest the vehicle's bank
    bank_now and flight-path angle gamma_now (rad), by _attitude_distance (then the lower
    value). Every row within the tie is filled whatever order the reading went in, so the
    scan, and the plan, are the fixed order's. out[4], where out has it, receives best_c,
    the pseudo-control of the best value: the next reading's first."""
    pick = -1
    for r in range(cand.shape[0]):
        if not cand[r, 0] <= best + tie:  # empty (NaN) or beyond the tie
            continue
        if pick < 0:
            pick = r
        elif tie == 0.0:
            if cand[r, 0] < cand[pick, 0]:
                pick = r
        else:
            d_r = _attitude_distance(cand[r, 2], cand[r, 1], bank_now, gamma_now)
            d_p = _attitude_distance(cand[pick, 2], cand[pick, 1], bank_now, gamma_now)
            if d_r < d_p - 1e-12 or (abs(d_r - d_p) <= 1e-12 and cand[r, 0] < cand[pick, 0]):
                pick = r
    out[0], out[1], out[2], out[3] = cand[pick, 1], cand[pick, 2], cand[pick, 3], cand[pick, 4]
    if out.shape[0] > 4:
        out[4] = best_c


@nb.njit(cache=True)
def read_terminal(state, t_values, t_levels_ft, t_axes, pm, gammas, mus, limits, wind_altitude_ft, wind_bounds, out,
                  bank_now, stop_below):
    """The terminal value (testbed.energy_terminal) at state, h at most the terminal top:
    the terminal march's step from the stored level below h, from the state's own gamma
    (clamped to the gamma axis: steeper than it is OUTSIDE, the plan still the best pull-up
    from the axis end); out, bank_now and stop_below as read's. Where no pseudo-control meets the
    limits the plan is the shallowest target gamma wings level (out[2:] zero): the hardest
    flare, what limits the damage of a touchdown that is already too steep or too short,
    rather than the state's own gamma held. The domain constraint is the caller's."""
    h, x0, y0, v0, psi0 = state[0], state[1], state[2], state[3], state[5]
    gamma0 = on_gamma_axis(state[4], t_axes)
    steep = state[4] < t_axes[14] - 1e-9
    stop = -math.inf if steep else stop_below  # a steep state's value is at least OUTSIDE
    if h <= 1e-9:
        value = quad5(t_values[0], x0, y0, psi0, v0, gamma0, t_axes)
        return max(value, OUTSIDE) if steep else value
    k = 0
    while k + 1 < t_levels_ft.shape[0] and t_levels_ft[k + 1] < h - 1e-9:
        k += 1
    drop = h - t_levels_ft[k]
    wind = wind_bound(wind_altitude_ft, wind_bounds, max(h - 0.5 * drop, 0.0))
    best, air = 1e300, terminal_air(pm, h, drop)
    s0, c0 = math.sin(psi0), math.cos(psi0)
    tie = PLAN_TIE if bank_now == bank_now else 0.0
    n_c = gammas.shape[0]
    cand, first, best_c = _candidates(n_c), _first(out, n_c), -1
    for step in range(n_c):
        c = (first + step) % n_c
        good, ve, ge, dp, tt, track = terminal_step(pm, air, h, drop, v0, gamma0, gammas[c], mus[c], limits[0],
                                                    limits[1], limits[2], limits[3], k == 0, limits[4], limits[5])
        if not good:
            continue
        for side in range(-1, 2):
            if (side != 0) != (mus[c] != 0.0):
                continue
            x1, y1 = arc_end(x0, y0, s0, c0, track, side * dp)
            l, fv, m, fg = speed_gamma_cell(ve, ge, t_axes)
            worst, a, b = worst_corner5(t_values[k], x1, y1, psi0 + side * dp, l, fv, m, fg, tt, wind, t_axes,
                                        np.nextafter(best + tie, np.inf))
            if worst <= best + tie:
                _record(cand, 3 * c + side + 1, worst, gammas[c], side * mus[c], wind[a], wind[2 + b])
                if worst < best:
                    best, best_c = worst, c
                if best < stop:
                    _stopped(out, best_c)
                    return best
    if best == 1e300:  # no pseudo-control meets the limits: the plan is the hardest flare
        out[0], out[1], out[2], out[3] = gammas.max(), 0.0, 0.0, 0.0
        return OUTSIDE
    _choose(cand, best, tie, bank_now, state[4], out, best_c)
    return max(best, OUTSIDE) if steep else best


@nb.njit(cache=True)
def reads(states, values, levels_ft, axes, pm, fast_vf, fmaps, gammas, mus, limits, wind_altitude_ft, wind_bounds,
          constraint_box, t_values, t_levels_ft, t_axes, d_good, d_flight, d_axes):
    """-read value for each row of states (n, 6) (positive inside); NaN off the V axis."""
    res = np.empty(states.shape[0])
    plan = np.empty(4)
    for i in range(states.shape[0]):
        value, on = read(states[i], values, levels_ft, axes, pm, fast_vf, fmaps, gammas, mus, limits,
                         wind_altitude_ft, wind_bounds, constraint_box, t_values, t_levels_ft, t_axes, d_good,
                         d_flight, d_axes, plan, math.nan, -math.inf)
        res[i] = -value if on else np.nan
    return res


@nb.njit(cache=True)
def margin_one(state, fast_sign, energy, work, out, above):
    """Envelope.margin at one state for an energy-aware envelope, compiled in one call:
    min(fast margin, flare limit, slow margin), NaN off the grids. energy: the arguments
    of read after state, up to out (envelope.energy_read_args; their pm, alpha max and
    sink limit are the flare limit's); work: float64 scratch of at least 6; out (4, or 5)
    receives the slow reading's plan, as read's (and its warm start). above: -inf for the margin itself; else
    only whether the margin is above it is exact (Envelope.margin_exceeds): the slow
    reading stops once it proves so (read's stop_below), and is skipped where the fast
    margin or the flare limit already is not above it (out is then all NaN)."""
    x, grad, fmaps = work[0:3], work[3:6], energy[5]
    x[0], x[1], x[2] = stretch(state[0], fmaps[0], 0.0), state[3], stretch(state[4], fmaps[1], fmaps[2])
    vf, on_fast = lookup(energy[4], x, grad)
    limits = energy[8]
    fast = min(fast_sign * vf, flare_margin(state, energy[3], limits[1], limits[4]))
    if above > -math.inf and on_fast and not fast > above:
        out[0], out[1], out[2], out[3] = math.nan, math.nan, math.nan, math.nan
        return fast
    vs, on_slow = read(state, energy[0], energy[1], energy[2], energy[3], energy[4], energy[5], energy[6],
                       energy[7], energy[8], energy[9], energy[10], energy[11], energy[12], energy[13], energy[14],
                       energy[15], energy[16], energy[17], out, math.nan, -above if above > -math.inf else -math.inf)
    if not (on_fast and on_slow):
        return math.nan
    return min(fast, -vs)
