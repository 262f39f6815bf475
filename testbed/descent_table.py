"""The energy-aware reading's descents, tabulated once per envelope.

Why: a reading of the energy-aware slow value (testbed.energy_read.read) flies each of its
60 pseudo-controls down from the state to the stored level below (energy_slow.descend: 4
midpoint steps, 8 lift inversions). Those descents were three quarters of a reading (46 of
62 us on random quickstart states, a scratch timing), and a controller decision reads
the envelope up to three times. A descent depends on the state only through its height and airspeed, so it
is computed here once, with the envelope, for every band (between two stored levels), on
DROP_NODES drops below the band's top and the slow V axis refined SPEED_REFINE times, and
a reading interpolates it bilinearly in (drop, V).

What stays exact: the table's nodes are the descents themselves, and the march's own (the
whole band at the V axis's nodes) are among them, read back to rounding (the V nodes are
the stored axis's, lo + step i; the air at a node is taken at its own height). Wherever
the four nodes around a state disagree on whether the pseudo-control can fly (its lift or
the speed limits run out inside the cell), or the state is off the table, the reading
flies the descent itself (status FLY). That assumes a pseudo-control that can fly at the
four corners of a cell can fly inside it: the limits are crossed once along V and along
the drop, not twice within 3.7 ft/s or a sixteenth of a band. The band's other rules
(wings level near the ground, the steepest final, the touchdown sink) stay the reader's,
on the interpolated end speed.

What is interpolated: the end speed is not linear in the drop where a shallow, banked
pseudo-control bleeds speed fast (-1 deg at 60 deg of bank loses tens of ft/s per 10 ft
of drop, across aero-table breakpoints). Measured on the quickstart grids (200,000 random
descents): the end speed's error at the 99th percentile 0.45 ft/s with 9 drop nodes, 0.14
with 17, 0.05 with 33 (largest 5.0, 2.1, 0.85 ft/s), against the V axis's 29.5 ft/s. 17
nodes: 61 MB and about 1.5 s per envelope. The table spans every band between stored
levels, but readings use only those above the runway and the terminal top (gamma a state
below it, testbed.energy_terminal, whose readings fly their own descents: a third input,
and their ground track would be off by up to 14 ft at the touchdown box from a table of
this size): 7 of the quickstart envelope's 34 bands are unused."""

import math

import numba as nb
import numpy as np

from testbed.energy_slow import band_air, descend

DROP_NODES = 17  # drops 0, 1/16, ..., 1 of the band: the band's own (the march's) is the last
SPEED_REFINE = 8  # table V nodes per slow V axis interval (3.7 ft/s on the quickstart axis)
# status of a tabulated descent
FLY, CANNOT, CAN = -1, 0, 1


def empty():
    """A table with no band: every reading flies its descents (the exact reading)."""
    return np.zeros((0, 1, 1, 1), dtype=np.int8), np.zeros((0, 1, 1, 1, 3)), np.zeros(4)


def refined_axis(v_step, n_v_axis):
    """(nodes, step ft/s) of the table's V axis: the slow V axis (n_v_axis nodes v_step ft/s
    apart) refined SPEED_REFINE times. The one rule build's callers and the table's check
    (envelope._check_descents) share."""
    return (n_v_axis - 1) * SPEED_REFINE + 1, v_step / SPEED_REFINE


@nb.njit(cache=True)
def build(pm, levels_ft, v_lo, v_step, n_v, fine, gammas, mus, alpha_lo, alpha_hi, v_min, v_max):
    """(good int8 (n_bands, DROP_NODES, n_v, n_c), flight (..., 3): end V ft/s, heading change
    rad (for mu > 0), time s, table axes [V lo ft/s, V step ft/s, n_v, DROP_NODES]) for the
    bands between consecutive levels_ft (band b from levels_ft[b + 1] down), on the slow V
    axis (v_lo, v_step ft/s) refined to n_v nodes fine ft/s apart (refined_axis). A node at
    l = SPEED_REFINE i is the axis node i (v_lo + v_step i), and the whole band's drop is
    the last: there the descent is the march's (to the rounding of the axis's step)."""
    n_b, n_c = levels_ft.shape[0] - 1, gammas.shape[0]
    good = np.zeros((n_b, DROP_NODES, n_v, n_c), dtype=np.int8)
    flight = np.zeros((n_b, DROP_NODES, n_v, n_c, 3))
    for b in range(n_b):
        lo, hi = levels_ft[b], levels_ft[b + 1]
        for j in range(DROP_NODES):
            last = j == DROP_NODES - 1
            ds = hi - lo if last else (hi - lo) * j / (DROP_NODES - 1)
            air = band_air(pm, hi if last else lo + ds, ds)
            for l in range(n_v):
                v0 = v_lo + v_step * (l // SPEED_REFINE) + fine * (l % SPEED_REFINE)
                for c in range(n_c):
                    ok, ve, dp, tt = descend(pm, air, ds, v0, gammas[c], mus[c], alpha_lo, alpha_hi, v_min, v_max)
                    good[b, j, l, c] = 1 if ok else 0
                    flight[b, j, l, c, 0], flight[b, j, l, c, 1], flight[b, j, l, c, 2] = ve, dp, tt
    return good, flight, np.array([v_lo, fine, float(n_v), float(DROP_NODES)])


@nb.njit(cache=True)
def _snap(f):
    """A node's fractional index read as the node itself (within rounding)."""
    r = math.floor(f + 0.5)
    return r if abs(f - r) < 1e-9 else f


@nb.njit(cache=True)
def cell(table_axes, n_bands, levels_ft, k, drop, v0):
    """(j, t, l, u): the table cell of a state drop ft above level k (in band k) at airspeed
    v0 ft/s, its lower drop node j and V node l and the weights t and u of the upper ones;
    j = -1 off the table (no band k, V off the table, or an empty table)."""
    n_d, n_v = int(table_axes[3]), int(table_axes[2])
    if k < 0 or k >= n_bands or n_d < 2 or n_v < 2:
        return -1, 0.0, 0, 0.0
    width = levels_ft[k + 1] - levels_ft[k]
    fd = _snap(drop / width * (n_d - 1))
    fv = _snap((v0 - table_axes[0]) / table_axes[1])
    if not (0.0 <= fd <= n_d - 1 and 0.0 <= fv <= n_v - 1):
        return -1, 0.0, 0, 0.0
    j, l = min(int(fd), n_d - 2), min(int(fv), n_v - 2)
    return j, fd - j, l, fv - l


@nb.njit(cache=True)
def descent(good, flight, k, j, t, l, u, c):
    """(status, V end ft/s, heading change rad, time s) of pseudo-control c in band k's
    cell (j, t, l, u) (cell): CAN, interpolated, where the four nodes can fly; CANNOT where
    none can; FLY (the caller descends) where they disagree or j < 0."""
    if j < 0:
        return FLY, 0.0, 0.0, 0.0
    n = good[k, j, l, c] + good[k, j, l + 1, c] + good[k, j + 1, l, c] + good[k, j + 1, l + 1, c]
    if n == 0:
        return CANNOT, 0.0, 0.0, 0.0
    if n < 4:
        return FLY, 0.0, 0.0, 0.0
    w00, w01, w10, w11 = (1.0 - t) * (1.0 - u), (1.0 - t) * u, t * (1.0 - u), t * u
    ve = w00 * flight[k, j, l, c, 0] + w01 * flight[k, j, l + 1, c, 0] + w10 * flight[k, j + 1, l, c, 0] \
        + w11 * flight[k, j + 1, l + 1, c, 0]
    dp = w00 * flight[k, j, l, c, 1] + w01 * flight[k, j, l + 1, c, 1] + w10 * flight[k, j + 1, l, c, 1] \
        + w11 * flight[k, j + 1, l + 1, c, 1]
    tt = w00 * flight[k, j, l, c, 2] + w01 * flight[k, j, l + 1, c, 2] + w10 * flight[k, j + 1, l, c, 2] \
        + w11 * flight[k, j + 1, l + 1, c, 2]
    return CAN, ve, dp, tt
