"""Where run K starts: its random streams, its initial state and the group it counts in.

Every draw of run K comes from `np.random.SeedSequence([campaign seed, K])`, spawned into
independent streams (initial state, wind, pilot, turbulence), so run K is the same
whatever order or worker flies it, and changing one stream's use leaves the others alone.

Initial states ([initial] in the scenario): uniform in the box (h, x, y, V, gamma, psi);
with distribution "inside", "outside" or "boundary" the box is sampled until a state
has envelope margin >= margin, <= -margin, or |margin| <= boundary_band (states off the
envelope's grids, margin NaN, are rejected), giving up after max_draws draws.

Groups, for the campaign's statistics: a start drawn for "inside", "outside" or
"boundary" counts in that group. A "box" start is grouped by its margin m: "boundary"
if |m| <= boundary_band, else "inside" if m > 0, else "outside" (also m NaN: off the
grids is outside the flight domain). So every box start has a group, and the boundary
band is the only place where the envelope's verdict is called uncertain.
"""

import math

import numpy as np

from testbed.aero import alpha_for_lift_coefficient
from testbed.atmosphere import density_speed_of_sound
from testbed.errors import InputError
from testbed.units import FPS_PER_KT, RAD_PER_DEG

STREAMS = ("initial", "wind", "pilot", "turbulence")
_BATCH = 512  # rejection sampling draws this many states at a time
# ... and queries their margins this many at a time, in draw order, up to the first
# accepted: a margin of the energy-aware envelope is about 0.1 ms, so a whole batch of
# 512 was 45 ms of each quickstart run (about a tenth of it) where the first accepted
# state comes within the first few dozen. The same state is chosen either way: each
# margin of a batch is computed on its own, whatever the batch.
_QUERY = 16


def streams(scenario, run_index):
    """{name: numpy Generator} for the STREAMS of run K, from (campaign seed, K) alone."""
    if int(run_index) != run_index or run_index < 0:
        raise InputError(f"run index must be a non-negative integer, got {run_index!r}")
    seq = np.random.SeedSequence([int(scenario.raw["campaign"]["seed"]), int(run_index)])
    return {name: np.random.default_rng(child) for name, child in zip(STREAMS, seq.spawn(len(STREAMS)))}


def box(scenario):
    """(lo, hi) of the initial-state box, each (6,) in ft, ft/s and rad."""
    r = scenario.raw["initial"]
    lo = [r["min_altitude_ft"], r["min_x_ft"], r["min_y_ft"], r["min_speed_kt"] * FPS_PER_KT,
          r["min_gamma_deg"] * RAD_PER_DEG, r["min_heading_deg"] * RAD_PER_DEG]
    hi = [r["max_altitude_ft"], r["max_x_ft"], r["max_y_ft"], r["max_speed_kt"] * FPS_PER_KT,
          r["max_gamma_deg"] * RAD_PER_DEG, r["max_heading_deg"] * RAD_PER_DEG]
    return np.array(lo), np.array(hi)


def group_of(margin, scenario):
    """The group of a "box" start with envelope margin `margin` (module docstring)."""
    band = scenario.raw["initial"]["boundary_band"]
    if math.isfinite(margin) and abs(margin) <= band:
        return "boundary"
    return "inside" if margin > 0.0 else "outside"  # NaN compares False: outside


def initial_state(scenario, envelope, run_index, rng=None):
    """(state6, margin, group) of run K: state (h, x, y, V, gamma, psi) in ft, ft/s, rad,
    its envelope margin (dimensionless, of the envelope the controller guards: [controller]
    source) and its group (module docstring). rng: the run's "initial" stream (drawn from
    (seed, K) when None)."""
    rng = streams(scenario, run_index)["initial"] if rng is None else rng
    r, source = scenario.raw["initial"], scenario.raw["controller"]["source"]
    lo, hi = box(scenario)
    mode = r["distribution"]
    if mode == "box":
        state = rng.uniform(lo, hi)
        m = float(envelope.margin(state, source))
        return state, m, group_of(m, scenario)
    accept = {"inside": lambda m: m >= r["margin"], "outside": lambda m: m <= -r["margin"],
              "boundary": lambda m: np.abs(m) <= r["boundary_band"]}[mode]
    drawn, limit = 0, r["max_draws"]
    while drawn < limit:
        n = min(_BATCH, limit - drawn)
        states = rng.uniform(lo, hi, size=(n, 6))
        for first in range(0, n, _QUERY):
            chunk = states[first:first + _QUERY]
            margins = np.asarray(envelope.margin(chunk, source), dtype=float)
            ok = np.flatnonzero(np.isfinite(margins) & accept(margins))
            if ok.size:
                return chunk[ok[0]], float(margins[ok[0]]), mode
        drawn += n
    want = {"inside": f"margin >= {r['margin']:g}", "outside": f"margin <= -{r['margin']:g}",
            "boundary": f"|margin| <= {r['boundary_band']:g}"}[mode]
    raise InputError(f"{scenario.source}: [initial] max_draws = {limit}: no initial state with envelope {want} "
                     f"(distribution {mode!r}) in {limit} draws from the initial-state box; widen the box, "
                     "change [initial] margin or boundary_band, or raise max_draws")


def trim_alpha(vehicle, state, runway_elevation_ft, alpha_box_rad):
    """The angle of attack (rad) whose lift holds the flight-path angle (L = W cos gamma,
    wings level) at the state, clipped to the control box: the attitude a run starts in."""
    h, _x, _y, v, gamma, _psi = state
    rho, a = density_speed_of_sound(runway_elevation_ft + h)
    cl = vehicle.weight_lbf * math.cos(gamma) / (0.5 * rho * v * v * vehicle.S_ft2)
    alpha = alpha_for_lift_coefficient(cl, v / a, vehicle.alpha_bp_deg, vehicle.mach_bp, vehicle.CL)
    return min(max(alpha, alpha_box_rad[0]), alpha_box_rad[1])
