"""The safe glide-back envelope: its computation, its cache and its queries.

Two formulations (scenario key [envelope] formulation):
- "paper": the paper's SUPMIN viability problems, fast (h, V, gamma) over 6 s then slow
  (h, x, y, psi) over 20 s, with the cone-extended constraints l1 and l2
  (testbed.constraints), a 5 x 5 control grid, and grids exactly on the flight domain.
  Safe set {V >= 0}. As ERRATA.md says, a glider cannot stay aloft, so this kernel only
  means "no constraint is violated for the horizon"; it reproduces the paper's setup.
- "reach-avoid" (default): the capture basin of the touchdown set, for every wind in the
  bound. Fast: from (h, V, gamma), reach h = 0 with sink <= max_sink and V in the
  touchdown speed band while staying in the flight domain; solved to convergence (no
  horizon), the control minimising; the basin is {V <= 0}. Slow: from (h, x, y, psi),
  with descending pseudo-controls (V, gamma) from the fast basin at each height
  (`pseudo_controls`), reach h = 0 inside the touchdown box with |psi| <= psi_half while
  staying in the domain; since every pseudo-control descends, the height is the clock and
  the slow value is marched upward from h = 0 (`slow_by_height`), so no h grid smears the
  touchdown box. The box aimed for may end [envelope] long_margin_ft short of the box's
  far end and its heading limit be heading_margin_deg tighter (the energy-aware defaults
  25 ft and 2.5 deg: the vehicle floats longer than the point-mass plan and rolls out of
  its last turn later); landings are judged on the whole box and limit.
  Boundary at h = 0: the fast grid extends two cells below the runway, where the dynamics
  stop (touchdown ends the flight: f = 0 for h < 0, so the value there is its terminal
  one). There the target is the touchdown set and the constraint excludes everything
  else (g > 0 below h = 0 outside the target), so a trajectory that reaches the ground
  outside the touchdown limits fails and one that reaches it inside succeeds; no
  boundary condition of the PDE decides it. The slow march starts from the box itself at
  h = 0. The basin therefore means what it claims: the states from which, for every
  admissible wind, some control lands within the limits without leaving the domain (up
  to the grids' resolution and the time-scale decomposition, which the 6D check measures).
- The direct 6D check is always reach-avoid, on a lower ceiling (scenario key
  sixd_max_altitude_ft), with the same target, constraint and winds.

The margin of a state is the envelope value made positive inside. The fast margin's unit
near the ground is the sink-rate limit (20 ft/s: 0.3 = touches down with 6 ft/s of sink
and of speed to spare; the problem is solved in the domain's units and rescaled, exactly,
since the Hamiltonian is positively homogeneous in the costate); the slow margin's unit near the ground is the
touchdown box's tolerances (`tolerances`: 0.3 = lands with 30 % of the box and heading
tolerances to spare in the worst case), its domain constraint in the same unit. For
the decomposition the margin is min(fast margin at (h, V, gamma), flare limit, slow margin
at (h, x, y, psi)) (testbed.queries); for 6D the 6D value.

Files: one .npz holding every value function's arrays, their metadata and the cache key
as JSON, never unpickled (loading executes no code), with a content hash checked on
load; its arrays are stored aligned and mapped, not copied, on load (testbed.arrayfile).
"""

import hashlib
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import reach
from reach.specialize import PACKAGE_DIGEST
from testbed import arrayfile, queries
from testbed.compiled_cache import project_imports, reachable
from testbed.constraints import l_fast, l_slow, wrap_angle
from testbed.errors import InputError
from testbed.aero import alpha_for_lift_coefficient
from testbed.atmosphere import density_speed_of_sound
from testbed.pointmass import PointMassParams, lift_drag_gravity, make_params
from testbed.rlv_systems import FastRLV, SixDRLV, SlowRLV, candidate_alphas, glide_band, hull_indices, turn_rate_bound
from testbed.stretch import to_grid, to_physical
from testbed.vehicle import load_vehicle

FORMAT_VERSION = 2
# The testbed modules whose code the envelope's values depend on are envelope.py's project
# imports, transitively (value_sources), but for these, which cannot change a value: the
# file format (arrayfile: a changed format is read or refused by the loader), error
# messages, the controller's readings (energy_read: kept apart so that they can change
# without recomputing every envelope), and the import walk itself (compiled_cache)
CODE_VERSION_EXEMPT = ("arrayfile.py", "errors.py", "energy_read.py", "compiled_cache.py")


def value_sources(root=None):
    """The testbed modules (paths, sorted by name) the envelope's values depend on:
    envelope.py and the testbed modules it imports, transitively, through their import
    statements (compiled_cache), but for CODE_VERSION_EXEMPT and what only they import.
    root: the source tree (default this one). Derived, not listed: a hand list missed four
    modules until stop 29, and an edit there reused stale envelopes."""
    root = Path(root) if root is not None else Path(__file__).resolve().parents[1]
    testbed = root / "testbed"

    def imports_of(path):
        return {m for m in project_imports(path, root)[1] if m.parent == testbed and m.name not in CODE_VERSION_EXEMPT}
    return sorted(reachable([testbed / "envelope.py"], imports_of), key=lambda path: path.name)


def code_version(root=None):
    """A digest of the code the envelope depends on: reach's (PACKAGE_DIGEST) and the
    value_sources of the source tree root (default this one), names and contents."""
    h = hashlib.sha256(PACKAGE_DIGEST.encode())
    for path in value_sources(root):
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()[:16]


@dataclass(frozen=True)
class Problem:
    """Everything an envelope depends on, in internal units."""

    vehicle: object
    runway_elevation_ft: float
    domain: object
    touchdown: object
    cones: object
    wind: object
    wind_bound_sigmas: float
    spec: dict

    @classmethod
    def from_scenario(cls, scenario):
        return cls(load_vehicle(scenario.vehicle_xml), scenario.runway.elevation_ft, scenario.domain,
                   scenario.touchdown, scenario.cones, scenario.wind, scenario.wind_bound_sigmas,
                   dict(scenario.envelope))

    def key(self):
        """The cache key: a hash of the vehicle file, constraints, winds, grids,
        formulation, solver settings and code version."""
        wind = {c: getattr(self.wind, c).tolist() for c in ("altitude_ft", "mean_wx_fps", "mean_wy_fps",
                                                            "sigma_wx_fps", "sigma_wy_fps")}
        record = dict(vehicle=self.vehicle.sha256, runway_elevation_ft=self.runway_elevation_ft,
                      domain=vars(self.domain), touchdown=vars(self.touchdown), cones=vars(self.cones),
                      wind=wind, wind_bound_sigmas=self.wind_bound_sigmas, spec=self.spec,
                      code=code_version(), format=FORMAT_VERSION)
        return hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()

    def point_mass(self):
        return make_params(self.vehicle, runway_elevation_ft=self.runway_elevation_ft)

    def wind_box(self, h_nodes):
        """(n, 4) wind bound [wx_lo, wx_hi, wy_lo, wy_hi] (ft/s) at heights h_nodes (ft);
        below the runway the runway's."""
        lo_x, hi_x, lo_y, hi_y = self.wind.bound(np.maximum(h_nodes, 0.0), self.wind_bound_sigmas)
        return np.column_stack([lo_x, hi_x, lo_y, hi_y])


# Grids -------------------------------------------------------------------------------------------

PAD_CELLS = 2


def _axis(lo, hi, n, pad_lo, pad_hi):
    """(lo, hi) of an axis of n nodes whose spacing puts pad_lo nodes below lo and pad_hi
    above hi, so that lo and hi are nodes."""
    step = (hi - lo) / (n - 1 - pad_lo - pad_hi)
    return lo - pad_lo * step, hi + pad_hi * step


def _axis_through_zero(lo, hi, n, pad):
    """(lo, hi) of an axis of n nodes, lo < 0 < hi, with a node exactly at 0 (the touchdown
    box's centre, so the box holds a node however coarse the grid) and at least pad nodes
    beyond lo and hi: the cells are widened just enough for lo and hi to fit."""
    cells = n - 1 - 2 * pad
    if cells < 2:  # too few nodes to put one at 0 between lo and hi
        return _axis(lo, hi, n, pad, pad)
    left = min(max(round(cells * -lo / (hi - lo)), 1), cells - 1)  # cells between lo and 0
    step = max(-lo / left, hi / (cells - left))
    return -(left + pad) * step, (cells - left + pad) * step


def stretches(problem, names, reach_avoid, stretch_gamma=False):
    """(scale, centre) of the stretch (testbed.stretch) of each named axis on reach-avoid
    grids: h from altitude_stretch_ft and x, y from position_stretch_ft (centre 0), and
    with stretch_gamma (the fast problem) h from fast_altitude_stretch_ft and gamma from
    gamma_stretch_deg around gamma_stretch_centre_deg; (0, 0) for every other axis and for
    the paper's grids."""
    if not reach_avoid:
        return tuple((0.0, 0.0) for _ in names)
    spec = problem.spec
    maps = dict(h=(spec["altitude_stretch_ft"], 0.0), x=(spec["position_stretch_ft"], 0.0),
                y=(spec["position_stretch_ft"], 0.0))
    if stretch_gamma:  # the fast problem
        maps["h"] = (spec["fast_altitude_stretch_ft"], 0.0)
        maps["gamma"] = (math.radians(spec["gamma_stretch_deg"]), math.radians(spec["gamma_stretch_centre_deg"]))
    return tuple(tuple(float(v) for v in maps.get(name, (0.0, 0.0))) for name in names)


def _bounds(problem, names, shape, reach_avoid, ceiling_ft=None, stretch_gamma=False):
    """Grid bounds (grid coordinates) for the named axes. The paper's grids lie exactly on
    the flight domain.
    Reach-avoid grids extend PAD_CELLS cells past every constraint (below the runway and
    above the ceiling too), so that each constraint boundary is inside the grid and the
    flight has ended (frozen values, testbed.rlv_systems) on every edge: no extrapolated
    boundary decides the value."""
    d = problem.domain
    ranges = dict(h=(0.0, ceiling_ft or d.max_altitude_ft), x=(d.min_x_ft, d.max_x_ft),
                  y=(-d.max_abs_y_ft, d.max_abs_y_ft), V=(d.min_speed_fps, d.max_speed_fps),
                  gamma=(d.min_gamma_rad, d.max_gamma_rad))
    lo, hi = [], []
    for name, n, (s, c) in zip(names, shape, stretches(problem, names, reach_avoid, stretch_gamma)):
        if name == "psi":
            lo.append(-math.pi), hi.append(math.pi)
            continue
        a, b = (float(to_grid(v, s, c)) for v in ranges[name])
        pad = PAD_CELLS if reach_avoid else 0
        a, b = _axis_through_zero(a, b, n, pad) if reach_avoid and name in ("x", "y") else _axis(a, b, n, pad, pad)
        lo.append(a), hi.append(b)
    return lo, hi


def physical_mesh(grid, scales):
    """The grid's open mesh in physical coordinates (testbed.stretch), one array per axis."""
    return tuple(to_physical(m, s, c) for m, (s, c) in zip(grid.mesh(), scales))


def _ground_spacing(grid, h_map):
    """Physical height (ft) of the cell just above the runway; h_map = (scale, 0)."""
    return float(to_physical(grid.spacing[0], *h_map))


def _live(problem, names, grid, reach_avoid, ceiling_ft=None, stretch_gamma=False):
    """Where the flight goes on (testbed.rlv_systems.live_box), in grid coordinates: the
    flight domain, with the runway as the floor; for the paper's grids, the whole grid."""
    if not reach_avoid:
        return None
    d = problem.domain
    ranges = dict(h=(0.0, ceiling_ft or d.max_altitude_ft), x=(d.min_x_ft, d.max_x_ft), y=(-d.max_abs_y_ft, d.max_abs_y_ft),
                  V=(d.min_speed_fps, d.max_speed_fps), gamma=(d.min_gamma_rad, d.max_gamma_rad),
                  psi=(-np.inf, np.inf))
    # a node on a constraint is live: the bounds are widened by a hair, as a node placed on
    # h = 0 by _axis can land at -3e-14 (30 or 45 points: the runway row was then taken
    # for ended, and the fast set all but vanished, 1.4 % of the domain against 47 % at 25)
    hair = 1e-9 * np.asarray(grid.spacing, dtype=np.float64)
    bounds = [float(to_grid(b, s, c)) + (hair[k] if j else -hair[k])
              for k, (name, (s, c)) in enumerate(zip(names, stretches(problem, names, True, stretch_gamma)))
              for j, b in enumerate(ranges[name])]
    return np.array(bounds)


def fast_grid(problem, reach_avoid):
    shape = tuple(problem.spec["fast_grid"])
    return reach.Grid(*_bounds(problem, ("h", "V", "gamma"), shape, reach_avoid, stretch_gamma=True), shape)


def slow_grid(problem, reach_avoid):
    shape = tuple(problem.spec["slow_grid"])
    return reach.Grid(*_bounds(problem, ("h", "x", "y", "psi"), shape, reach_avoid), shape, periodic=(3,))


def sixd_grid(problem):
    shape = tuple(problem.spec["sixd_grid"])
    return reach.Grid(*_bounds(problem, ("h", "x", "y", "V", "gamma", "psi"), shape, True,
                               problem.spec["sixd_max_altitude_ft"]), shape, periodic=(5,))


# Target and constraint functions for reach-avoid (positive inside) ----------------------------------

def _below_runway(problem, h, dh):
    """Positive below the runway: the touchdown row is the first node below h = 0 (half a
    cell down, so that the h = 0 node itself is flown, not decided)."""
    return -(h + 0.5 * dh) / problem.domain.scales()[0]


def tolerances(touchdown):
    """The touchdown box's own scales (x ft, y ft, psi rad): its half-sizes and the heading
    limit. The slow target's terms are divided by them, so a slow value of -0.3 means
    "touches down with at least 30 % of the box and heading tolerances to spare" in the
    worst case. (The flight-domain terms keep the domain's half-extents.)"""
    t = touchdown
    return t.x_half_ft, t.y_half_ft, t.psi_half_rad


def _touchdown_fast(problem, h, V, gamma, dh):
    """Positive inside the fast touchdown set: below the runway, sink within limits, speed
    in band. The sink and speed terms are divided by the domain's speed half-range (not
    by their tolerances, `tolerances`): a target six times steeper than the flight
    domain's terms kept the WENO5 fast solution from settling."""
    _sh, _sx, _sy, sv, _sg, _sp = problem.domain.scales()
    t = problem.touchdown
    return np.minimum.reduce(np.broadcast_arrays(
        _below_runway(problem, h, dh), (V * np.sin(gamma) + t.max_sink_fps) / sv, (V - t.min_speed_fps) / sv,
        (t.max_speed_fps - V) / sv))


def aim(problem):
    """(long_margin_ft ft, heading_margin_rad rad): how far the reach-avoid target's box ends
    short of its far end and its heading limit inside the judged one (scenario keys
    [envelope] long_margin_ft and heading_margin_deg; landings are judged on the whole box)."""
    return problem.spec["long_margin_ft"], math.radians(problem.spec["heading_margin_deg"])


def _touchdown_box(touchdown, x, y, psi, aimed):
    """Positive inside the touchdown box and heading limit, in units of their tolerances;
    aimed = (long_margin_ft, heading_margin_rad) (`aim`): the box ends long_margin_ft
    short of its far end and the heading limit is heading_margin_rad tighter (the target
    aimed for; the landing is still judged on the whole box and limit)."""
    t = touchdown
    tx, ty, tp = tolerances(t)
    long_ft, heading_rad = aimed
    x_term = np.minimum(t.x_half_ft + x, t.x_half_ft - long_ft - x) / tx
    return np.minimum.reduce(np.broadcast_arrays(x_term, (t.y_half_ft - np.abs(y)) / ty,
                                                 (t.psi_half_rad - heading_rad - np.abs(wrap_angle(psi))) / tp))


def _touchdown_slow(problem, h, x, y, psi, dh):
    """Positive inside the slow touchdown set: below the runway inside the touchdown box
    and heading limits."""
    return np.minimum(_below_runway(problem, h, dh), _touchdown_box(problem.touchdown, x, y, psi, aim(problem)))


def _domain_fast(problem, h, V, gamma, touchdown, ceiling_ft, dh):
    """Positive inside the fast flight domain; below the runway only the touchdown set."""
    d = problem.domain
    sh, _sx, _sy, sv, sg, _sp = d.scales()
    return np.minimum.reduce(np.broadcast_arrays(
        (ceiling_ft - h) / sh, (V - d.min_speed_fps) / sv, (d.max_speed_fps - V) / sv,
        (gamma - d.min_gamma_rad) / sg, (d.max_gamma_rad - gamma) / sg, np.maximum(-_below_runway(problem, h, dh), touchdown)))


def _domain_slow(problem, h, x, y, touchdown, ceiling_ft, dh):
    """Positive inside the slow flight domain; below the runway only the touchdown set."""
    d = problem.domain
    sh, sx, sy, _sv, _sg, _sp = d.scales()
    return np.minimum.reduce(np.broadcast_arrays(
        (ceiling_ft - h) / sh, (x - d.min_x_ft) / sx, (d.max_x_ft - x) / sx, (d.max_abs_y_ft - np.abs(y)) / sy,
        np.maximum(-_below_runway(problem, h, dh), touchdown)))


# The envelope ------------------------------------------------------------------------------------

def energy_read_args(env, tabled=True):
    """The arguments after `states` of testbed.energy_read.reads for an envelope whose slow
    value has a speed axis (slow_by_height_speed); tabled=False: with an empty descent
    table, so that every reading flies its descents (the exact reading, for comparisons)."""
    from testbed import descent_table as dt, energy_slow as es
    meta, slow = env.meta, env.slow
    stretch = meta["stretch"]
    scales = [tuple(stretch[k]) for k in ("h", "x", "y")] + [(0.0, 0.0), (0.0, 0.0)]
    levels = np.array(slow.metadata["levels_ft"], dtype=np.float64)
    pm, alpha_hi, max_sink = flare_limit(meta["flare"])
    lim = meta["limits"]
    gammas, mus = es.controls()
    table = meta["wind_bound_table"]
    fmaps = np.array([stretch["fast_h"][0], stretch["gamma"][0], stretch["gamma"][1]])
    values = np.ascontiguousarray(slow.values)
    axes = es_axes(slow.grid, scales)
    return (values, levels, axes, pm, queries.lookup_args(env.fast), fmaps, gammas, mus,
            # envelopes written before the key was a setting were marched with 20 ft
            np.array([lim["min_alpha_rad"], alpha_hi, lim["min_speed_fps"], lim["max_speed_fps"], max_sink,
                      meta["spec"].get("wings_level_below_ft", 20.0)]),
            np.array(table["altitude_ft"], float), np.array(table["bounds"], float),
            np.array([lim["min_x_ft"], lim["max_x_ft"], lim["max_abs_y_ft"], lim["x_tol_ft"], lim["y_tol_ft"]])
            ) + terminal_read_args(env.terminal, axes, values.dtype) + (env.descents() if tabled else dt.empty())


def build_descents(slow, meta):
    """The descent table (testbed.descent_table) of an energy-aware slow value: its bands
    between stored levels, its V axis, and the point mass and limits its readings use."""
    from testbed import descent_table as dt, energy_slow as es
    pm, alpha_hi, _sink = flare_limit(meta["flare"])
    lim = meta["limits"]
    gammas, mus = es.controls()
    n_v, fine = dt.refined_axis(float(slow.grid.spacing[4]), int(slow.grid.shape[4]))
    return dt.build(pm, np.array(slow.metadata["levels_ft"], dtype=np.float64), float(slow.grid.lo[4]),
                    float(slow.grid.spacing[4]), n_v, fine, gammas, mus, lim["min_alpha_rad"], alpha_hi,
                    lim["min_speed_fps"], lim["max_speed_fps"])


def _check_descents(descents, slow):
    """A descent table, refused (ValueError) unless it is one for this slow value: its
    shape the one its readings index (a compiled reading does not check bounds), its
    types, and its V axis the slow value's, refined (a table of another axis of the same
    shape would be read at the wrong speeds)."""
    from testbed import descent_table as dt, energy_slow as es
    good, flight, axes = descents
    n_v, step = dt.refined_axis(float(slow.grid.spacing[4]), int(slow.grid.shape[4]))
    n_levels = len(slow.metadata["levels_ft"])
    want = (n_levels - 1, dt.DROP_NODES, n_v, len(es.controls()[0]))
    if good.shape != want or flight.shape != want + (3,) or axes.shape != (4,) or good.dtype != np.int8 or \
            flight.dtype != np.float64 or axes.dtype != np.float64:
        raise ValueError(f"descent table of shape {good.shape} {flight.shape} {axes.shape} ({good.dtype}, "
                         f"{flight.dtype}, {axes.dtype}), expected {want} {want + (3,)} (4,) (int8, float64, float64) "
                         "for this slow value")
    if not (axes[0] == float(slow.grid.lo[4]) and abs(axes[1] - step) <= 1e-9 * step and
            (int(axes[2]), int(axes[3])) == (n_v, dt.DROP_NODES)):
        raise ValueError(f"descent table axes {axes.tolist()}, expected [{float(slow.grid.lo[4])}, {step}, {n_v}, "
                         f"{dt.DROP_NODES}] (V lo ft/s, V step ft/s, V nodes, drop nodes) for this slow value")
    return descents


def terminal_read_args(terminal, axes, dtype):
    """The terminal arguments of energy_read.read (t_values, t_levels_ft, t_axes) for a
    terminal ValueFunction (testbed.energy_terminal), or None: no levels, so every reading
    is the 4-D march's (axes: energy_slow.quad's; dtype the 4-D values')."""
    if terminal is None:
        return np.zeros((1, 2, 2, 2, 2, 2), dtype=dtype), np.zeros(0), np.concatenate([axes, [0.0, 1.0, 2.0]])
    return (np.ascontiguousarray(terminal.values), np.array(terminal.metadata["levels_ft"], dtype=np.float64),
            np.concatenate([axes, terminal.metadata["gamma_axis_rad"]]))


def flare_limit(record):
    """(point-mass params, alpha_max rad, max sink ft/s) for testbed.queries.flare_margin
    from an envelope's meta["flare"]."""
    pm = record["point_mass"]
    params = PointMassParams(float(pm["S_over_m"]), *(np.array(pm[k], float) for k in ("alpha_bp_deg", "mach_bp", "CL", "CD")),
                             float(pm["runway_elevation_ft"]), int(pm["atmosphere"]))
    return params, float(record["alpha_max_rad"]), float(record["max_sink_fps"])


class Envelope:
    """Value functions of the fast and slow problems (and optionally 6D) with their
    metadata; margin and membership of states (h, x, y, V, gamma, psi) in ft, ft/s, rad."""

    def __init__(self, fast, slow, sixd, meta, terminal=None, descents=None):
        self.fast, self.slow, self.sixd, self.meta = fast, slow, sixd, dict(meta)
        self.terminal = terminal  # energy-aware: the terminal value with gamma a state (energy_terminal)
        # energy-aware: the readings' descent table (descents()), checked against the slow value
        self._descents = None if descents is None else _check_descents(descents, slow)
        self._fast_sign = 1.0 if fast.metadata["set"] == "V >= 0" else -1.0
        self._slow_sign = 1.0 if slow.metadata["set"] == "V >= 0" else -1.0
        stretch = self.meta.get("stretch", {})
        self._maps = [tuple(stretch.get(k, (0.0, 0.0))) for k in ("h", "x", "y")]
        self._gamma_map = tuple(stretch.get("gamma", (0.0, 0.0)))
        self._fast_h_map = tuple(stretch.get("fast_h", self._maps[0]))
        self._fast_point, self._slow_point = np.empty(3), np.empty(4)
        self._grad3, self._grad4, self._work = np.empty(3), np.empty(4), np.empty(24)
        # reach-avoid: the fast margin is capped by the flare limit (testbed.queries)
        self._flare = flare_limit(self.meta["flare"]) if "flare" in self.meta else None
        # reach-avoid: the slow value is read on its height levels along the flight path
        # (testbed.queries); the paper's slow value is interpolated in h
        self._by_height = "marched_in" in slow.metadata
        self._speed_axis = bool(slow.metadata.get("speed_axis", False))
        if self._speed_axis:
            self._energy_args, self._plan = energy_read_args(self), np.empty(4)
        if self._by_height:
            table = self.meta["wind_bound_table"]
            self._slow_args = (queries.lookup_args(slow), to_physical(slow.grid.coordinate_vectors[0], *self._maps[0]),
                               np.array([m[0] for m in self._maps]), np.array(table["altitude_ft"], float),
                               np.array(table["bounds"], float))

    @property
    def formulation(self):
        return self.meta["formulation"]

    def descents(self):
        """(good, flight, axes): the energy-aware readings' descent table (testbed.descent_table),
        stored with the envelope; built here for one made in memory or written before the
        table was stored (about 1.5 s on the quickstart grids)."""
        if self._descents is None:
            self._descents = build_descents(self.slow, self.meta)
        return self._descents

    def grid_state(self, state, gamma=False):
        """States (..., 6) in the value functions' grid coordinates: h, x, y stretched, and
        with gamma=True gamma too and h on the fast problem's stretch (the fast grid)."""
        g = np.array(state, dtype=np.float64)
        for k in range(3):
            g[..., k] = to_grid(g[..., k], *(self._fast_h_map if gamma and k == 0 else self._maps[k]))
        if gamma:
            g[..., 4] = to_grid(g[..., 4], *self._gamma_map)
        return g

    def margin(self, state, source="decomposition"):
        """How far inside (dimensionless, positive inside, NaN off the grids) for one state
        (6,) or states (n, 6); source "decomposition" or "6d"."""
        s = np.asarray(state, dtype=np.float64)
        if source == "6d":
            if self.sixd is None:
                raise ValueError("this envelope has no 6D value function")
            return -self.sixd.value(self.grid_state(s))  # the 6D check is reach-avoid: inside is V <= 0
        if self._speed_axis:
            from testbed import energy_read
            if s.ndim == 1:  # one compiled call: the controller's present margin
                return energy_read.margin_one(s, self._fast_sign, self._energy_args, self._work, self._plan, -math.inf)
            states = np.ascontiguousarray(np.atleast_2d(s), dtype=np.float64)
            fast = self._fast_sign * self.fast.value(self.grid_state(states, gamma=True)[:, [0, 3, 4]])
            fast = np.minimum(fast, queries.flare_margins(states, *self._flare))
            return np.minimum(fast, energy_read.reads(states, *self._energy_args))
        if s.ndim == 1:
            (sh, _), (sx, _), (sy, _), (sg, cg) = self._maps[0], self._maps[1], self._maps[2], self._gamma_map
            fh = self._fast_h_map[0]
            h = sh * math.asinh(s[0] / sh) if sh > 0 else s[0]
            self._fast_point[0], self._fast_point[1] = fh * math.asinh(s[0] / fh) if fh > 0 else s[0], s[3]
            self._fast_point[2] = sg * math.asinh((s[4] - cg) / sg) if sg > 0 else s[4]
            self._slow_point[0], self._slow_point[3] = h, s[5]
            self._slow_point[1] = sx * math.asinh(s[1] / sx) if sx > 0 else s[1]
            self._slow_point[2] = sy * math.asinh(s[2] / sy) if sy > 0 else s[2]
            vf = self.fast.value_and_gradient(self._fast_point, self._grad3)
            if self._by_height:
                vs, on = queries.slow_value(s, self._slow_args[0], *self._slow_args[1:], self._slow_point, self._grad4,
                                            self._work)
                vs = vs if on else math.nan
            else:
                vs = self.slow.value_and_gradient(self._slow_point, self._grad4)
            if math.isnan(vf) or math.isnan(vs):  # off a grid: unknown (min() would drop a NaN)
                return math.nan
            margin = min(self._fast_sign * vf, self._slow_sign * vs)
            return min(margin, queries.flare_margin(s, *self._flare)) if self._flare else margin
        fast = self._fast_sign * self.fast.value(self.grid_state(s, gamma=True)[:, [0, 3, 4]])
        if self._flare:
            fast = np.minimum(fast, queries.flare_margins(np.ascontiguousarray(s, dtype=np.float64), *self._flare))
        if self._by_height:
            slow = queries.slow_values(np.ascontiguousarray(s, dtype=np.float64), *self._slow_args, self._slow_sign)
        else:
            slow = self._slow_sign * self.slow.value(self.grid_state(s)[:, [0, 1, 2, 5]])
        return np.minimum(fast, slow)

    def margin_exceeds(self, state, threshold, source="decomposition"):
        """Whether the margin is above `threshold` (False off the grids), for one state (6,)
        or states (n, 6): the same answer as margin(state) > threshold, with less work for
        one state of an energy-aware envelope, whose slow reading stops at the first
        pseudo-control that proves it (the safety controller's look-ahead needs no more)."""
        s = np.asarray(state, dtype=np.float64)
        if s.ndim != 1:
            return np.asarray(self.margin(s, source) > threshold)
        if self._speed_axis and source != "6d":
            from testbed import energy_read
            threshold = float(threshold)
            return bool(energy_read.margin_one(s, self._fast_sign, self._energy_args, self._work, self._plan,
                                               threshold) > threshold)
        return bool(self.margin(s, source) > threshold)

    def inside(self, state, margin=0.0, source="decomposition"):
        """Whether the state(s) lie inside with at least `margin` to spare (False off the grids)."""
        m = self.margin(state, source)
        return bool(m >= margin) if np.ndim(m) == 0 else np.asarray(m >= margin)

    # Storage -------------------------------------------------------------------------------------
    def save(self, path):
        """Write the envelope to one .npz file, atomically (a temporary file then a rename)."""
        path = Path(path)
        arrays = {}
        for name, vf in (("fast", self.fast), ("slow", self.slow), ("sixd", self.sixd), ("terminal", self.terminal)):
            if vf is None:
                continue
            for key, array in vf._arrays().items():
                arrays[f"{name}__{key}"] = array
            arrays[f"{name}__metadata"] = np.array(vf._metadata_json())
            arrays[f"{name}__content_hash"] = np.array(vf.content_hash())
        if self._speed_axis:
            arrays["descent__good"], arrays["descent__flight"], arrays["descent__axes"] = self.descents()
        arrays["meta"] = np.array(json.dumps(self.meta, sort_keys=True))
        arrays["content_hash"] = np.array(_hash_arrays(arrays))
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "wb") as f:
            arrayfile.write(f, arrays)  # an .npz whose arrays a reader maps (testbed.arrayfile)
        tmp.replace(path)


def _is_text_array(name):
    """Whether the file's array `name` is one of the strings (JSON metadata, content hashes)."""
    return name in ("meta", "content_hash") or name.endswith(("__metadata", "__content_hash"))


def _hash_arrays(arrays):
    h = hashlib.sha256()
    for name in sorted(arrays):
        if name == "content_hash":
            continue
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape};".encode())
        h.update(memoryview(a).cast("B"))  # the bytes of tobytes(), without copying 430 MB
    return h.hexdigest()


def _value_function(data, name):
    grid = reach.Grid(data[f"{name}__grid_lo"], data[f"{name}__grid_hi"],
                      tuple(int(n) for n in data[f"{name}__grid_shape"]),
                      periodic=tuple(int(a) for a in data[f"{name}__grid_periodic"]))
    has_slices = f"{name}__slices" in data
    # its own content hash is not recomputed: the file's, checked first, covers its arrays
    # and metadata (and the stored hash), and a second pass over 430 MB would double the
    # load (each campaign worker loads the envelope)
    return reach.ValueFunction(grid, data[f"{name}__values"], json.loads(str(data[f"{name}__metadata"])),
                               times=data[f"{name}__times"] if has_slices else None,
                               slices=data[f"{name}__slices"] if has_slices else None)


def load(path, verify=True):
    """The envelope that `glideback envelope` wrote (an .npz file), its arrays mapped from
    the file where it stores them aligned (testbed.arrayfile: copy-on-write, shared with
    every process that maps the same file). Raises InputError naming the file if it is
    missing, not an envelope, or corrupted (its content hash does not match). Never
    unpickles: loading executes no code from the file. verify=False skips the content
    hash (a pass over every byte): only for a file this process knows another one has just
    verified, unchanged since (a campaign's workers, testbed.campaign)."""
    path = Path(path)
    try:
        data = arrayfile.read(path)
    except FileNotFoundError:
        raise InputError(f"{path}: envelope file not found") from None
    except Exception as exc:  # zip, header or dtype errors: a damaged or foreign file
        raise InputError(f"{path}: not a readable envelope file ({type(exc).__name__}: {exc})") from None
    try:
        if verify and str(data["content_hash"]) != _hash_arrays(data):
            raise ValueError("content hash mismatch (file corrupted or edited)")
        meta = json.loads(str(data["meta"]))
        if meta.get("format") != FORMAT_VERSION:
            raise ValueError(f"format {meta.get('format')!r}, expected {FORMAT_VERSION}")
        # every array but the JSON and hash strings holds real numbers: numpy would drop a
        # complex array's imaginary part with only a warning, and a text array would reach
        # the numba kernels as a typing error at the first query
        for name, a in sorted(data.items()):
            if not _is_text_array(name) and a.dtype.kind not in "biuf":
                kind = "complex" if a.dtype.kind == "c" else "not numbers"
                raise ValueError(f"array {name} is {kind} ({a.dtype}), expected real numbers")
        sixd = _value_function(data, "sixd") if "sixd__values" in data else None
        terminal = _value_function(data, "terminal") if "terminal__values" in data else None
        slow = _value_function(data, "slow")
        descents = tuple(data[f"descent__{k}"] for k in ("good", "flight", "axes")) if "descent__good" in data else None
        return Envelope(_value_function(data, "fast"), slow, sixd, meta, terminal, descents)
    except (KeyError, ValueError, TypeError, AttributeError) as exc:
        raise InputError(f"{path}: not a valid envelope file: {exc}") from None


# Computation -------------------------------------------------------------------------------------

def _safe_mask(vf, points):
    v = vf.value(points)
    return (v >= 0.0) if vf.metadata["set"] == "V >= 0" else (v <= 0.0)


GLIDE_BANKS = 4  # bank angles 0 .. mu_max of the reach-avoid slow problem's glides
FLARE_BANK_RAD = math.radians(15.0)  # the largest bank of a flare pseudo-control: enough to
# hold the centreline in the bound's crosswind, not so much that a wing tip nears the runway


def turn_rate(pm, h_ft, v_fps, bank_rad):
    """psi_dot (rad/s) of a coordinated turn banked bank_rad at height h_ft and V: g tan(mu) / V."""
    return lift_drag_gravity(pm, h_ft, v_fps, 0.0)[2] * math.tan(bank_rad) / v_fps


def steady_glide(pm, h, v, mu, alpha_range):
    """The quasi-steady glide at height h (ft) and airspeed V (ft/s) banked mu (rad): V' = 0
    and gamma' = 0 give tan(gamma) = -D / (L cos mu) with L cos(mu) = m g cos(gamma).
    Returns (gamma rad, psi_dot rad/s), or None when no alpha in alpha_range (rad) holds it."""
    rho, a = density_speed_of_sound(h + pm.runway_elevation_ft)
    q_s_m = 0.5 * rho * v * v * pm.S_over_m
    gamma = 0.0
    for _ in range(6):  # fixed point: gamma changes cos(gamma) by well under 1 %
        g = lift_drag_gravity(pm, h, v, 0.0)[2]
        cl = g * math.cos(gamma) / (math.cos(mu) * q_s_m)
        alpha = alpha_for_lift_coefficient(cl, v / a, pm.alpha_bp_deg, pm.mach_bp, pm.CL)
        if not alpha_range[0] <= alpha <= alpha_range[1]:
            return None
        lift, drag, g = lift_drag_gravity(pm, h, v, alpha)
        if lift * math.cos(mu) < 0.999 * g * math.cos(gamma):
            return None  # beyond the table's largest lift
        gamma = -math.atan2(drag, lift * math.cos(mu))
    return gamma, turn_rate(pm, h, v, mu)


def glides(problem, pm, fast_vf, h_ft):
    """The reach-avoid slow problem's pseudo-controls at height h_ft (ft): arrays (V ft/s,
    gamma rad, turn bound rad/s), see `pseudo_controls`. pm: the point-mass parameters."""
    d = problem.domain
    _h, v_nodes, g_nodes = fast_vf.grid.coordinate_vectors
    fast_h_map, g_map = stretches(problem, ("h", "gamma"), True, stretch_gamma=True)
    alpha_range = (d.min_alpha_rad - 1e-9, d.max_alpha_rad + 1e-9)
    v_live = v_nodes[(v_nodes >= d.min_speed_fps) & (v_nodes <= d.max_speed_fps)]
    found = [(float(v), *glide) for v in v_live for mu in np.linspace(0.0, d.max_bank_rad, GLIDE_BANKS)
             if (glide := steady_glide(pm, h_ft, float(v), float(mu), alpha_range)) is not None]
    found += [(float(v), float(gamma), turn_rate(pm, h_ft, float(v), FLARE_BANK_RAD))
              for v in v_live for gamma in to_physical(g_nodes, *g_map)
              if -v * math.sin(gamma) >= max(problem.spec["flare_min_sink_fps"], h_ft / max(problem.spec["flare_hold_s"], 1e-9))
              and gamma < 0.0]
    if not found:
        return np.empty(0), np.empty(0), np.empty(0)
    v, gamma, turn = (np.array(c) for c in zip(*found))
    hq = min(max(float(to_grid(h_ft, *fast_h_map)), fast_vf.grid.lo[0]), fast_vf.grid.hi[0])
    safe = _safe_mask(fast_vf, np.column_stack([np.full(v.size, hq), v, to_grid(gamma, *g_map)]))
    return v[safe], gamma[safe], turn[safe]


def pseudo_controls(problem, fast_vf, h_nodes, reach_avoid):
    """Per slow h node (grid coordinates, the slow grid's h stretch), the pseudo-controls
    (V ft/s, gamma rad, turn bound rad/s) drawn from the fast safe set.
    "paper": for every safe gamma node of the fast grid, its lowest and highest safe V (the
    paper's rule), with the paper's turn bound L(alpha_max) sin(mu_max) / (m V cos gamma).
    "reach-avoid": the quasi-steady glides (`steady_glide`) at every V node of the fast grid
    and banks 0 .. mu_max whose (V, gamma) lies in the fast safe set at that height. A
    glider cannot hold an arbitrary (V, gamma) for the tens of seconds of the slow time
    scale: level or climbing flight, or a shallow glide, bleeds speed it has no engine to
    regain. Offering only sustainable glides keeps the slow problem's range honest (the
    paper's rule lets it float at gamma near 0 for ever) and ends every slow trajectory,
    so the value converges. Near the ground a flare holds a shallow (V, gamma) for the few
    seconds left: every descending (V, gamma) node of the fast safe set that reaches h = 0
    within flare_hold_s (h / (V |sin gamma|)) is offered too, wings level. Zoom climbs are
    left to the fast problem.
    Where no pseudo-control is safe at an altitude the list is empty for "reach-avoid"
    (the slow problem cannot fly there), and for "paper" every (V, gamma) node is
    offered (those states are outside through the fast margin anyway)."""
    d, pm = problem.domain, problem.point_mass()
    if reach_avoid:
        slow_h_map, = stretches(problem, ("h",), True)
        return [glides(problem, pm, fast_vf, max(float(to_physical(h, *slow_h_map)), 0.0)) for h in h_nodes]
    _h, v_nodes, g_nodes = fast_vf.grid.coordinate_vectors
    h_fast_lo, h_fast_hi = fast_vf.grid.lo[0], fast_vf.grid.hi[0]
    combos = []
    alphas = candidate_alphas(pm.alpha_bp_deg, d.min_alpha_rad, d.max_alpha_rad, paper_grid=5)
    vv, gg = np.meshgrid(v_nodes, g_nodes, indexing="ij")
    for h in h_nodes:
        hq = min(max(h, h_fast_lo), h_fast_hi)
        points = np.column_stack([np.full(vv.size, hq), vv.ravel(), gg.ravel()])
        safe = _safe_mask(fast_vf, points).reshape(vv.shape)
        lift_max = np.array([max(lift_drag_gravity(pm, max(h, 0.0), float(v), float(a))[0] for a in alphas)
                             for v in v_nodes])
        turn = turn_rate_bound(lift_max[:, None], vv, gg, d.max_bank_rad)
        if not safe.any():
            safe = np.ones_like(safe)
        pick = np.zeros_like(safe)
        for k in range(len(g_nodes)):
            rows = np.flatnonzero(safe[:, k])
            if rows.size:
                pick[rows[0], k] = pick[rows[-1], k] = True
        combos.append((vv[pick], gg[pick], turn[pick]))
    return combos


def _solver_progress(label, progress, tolerance):
    """A reach.solve progress callback that reports through progress(str)."""
    started = time.perf_counter()

    def report(elapsed, end, steps, change):
        wall = time.perf_counter() - started
        if change is None:
            progress(f"  {label}: {elapsed:.1f} of {end:.1f} s simulated, {steps} steps, {wall:.0f} s wall")
        else:
            progress(f"  {label}: {elapsed:.1f} s simulated, {steps} steps, change {change:.1e} "
                     f"(converged below {tolerance:.0e}), {wall:.0f} s wall")
    return report


def _solver_options(problem, reach_avoid, scheme=None, label=None, progress=None):
    spec = problem.spec
    options = dict(scheme=scheme or spec["scheme"], cfl=spec["cfl"])
    if progress is not None:
        options["progress"] = _solver_progress(label, progress, spec["convergence_tolerance"])
    if reach_avoid:
        options["converge"] = reach.Convergence(spec["convergence_tolerance"], spec["convergence_window_s"],
                                                spec["max_horizon_s"])
    return options


def fast_reach_avoid(problem):
    """The reach-avoid fast problem of `problem`, ready for reach.solve: (system, grid,
    target values, constraint values) on the stretched, padded fast grid."""
    d = problem.domain
    grid = fast_grid(problem, True)
    names = ("h", "V", "gamma")
    scales = stretches(problem, names, True, stretch_gamma=True)
    system = FastRLV(problem.point_mass(), grid, (d.min_alpha_rad, d.max_alpha_rad), d.max_bank_rad, control_mode="min",
                     live=_live(problem, names, grid, True, stretch_gamma=True), stretch_h_ft=scales[0][0],
                     stretch_gamma_rad=scales[2])
    h, v, g = physical_mesh(grid, scales)
    dh = _ground_spacing(grid, scales[0])
    target = _touchdown_fast(problem, h, v, g, dh)
    constraint = _domain_fast(problem, h, v, g, target, d.max_altitude_ft, dh)
    return system, grid, grid.broadcast(-target), grid.broadcast(-constraint)


def compute(problem, progress=print):
    """Solve the envelope for `problem` (a Problem); progress(str) reports each stage and
    its timing. Returns an Envelope."""
    spec = problem.spec
    reach_avoid = spec["formulation"] == "reach-avoid"
    d = problem.domain
    pm = problem.point_mass()
    mode = "min" if reach_avoid else "max"
    timings = {}

    started = time.perf_counter()
    if reach_avoid:
        fast_system, grid, target, constraint = fast_reach_avoid(problem)
        progress(f"fast problem (h, V, gamma) on {grid.shape} ...")
        fast = reach.solve(fast_system, grid, target, None, formulation="reach_avoid", constraint=constraint,
                           **_solver_options(problem, True, label="fast", progress=progress))
        # H is positively homogeneous in p, so c V solves the problem with c l and c g: the
        # value is stored in units of the sink-rate limit, the slow margin's scale
        c = d.scales()[3] / problem.touchdown.max_sink_fps
        fast = reach.ValueFunction(fast.grid, fast.values * np.float32(c),
                                   dict(fast.metadata, value_unit=f"{problem.touchdown.max_sink_fps:g} ft/s"))
    else:
        grid = fast_grid(problem, False)
        fast_system = FastRLV(pm, grid, (d.min_alpha_rad, d.max_alpha_rad), d.max_bank_rad, control_mode=mode,
                              paper_grid=5)
        h, v, g = physical_mesh(grid, stretches(problem, ("h", "V", "gamma"), False))
        progress(f"fast problem (h, V, gamma) on {grid.shape} ...")
        fast = reach.solve(fast_system, grid, grid.broadcast(l_fast(h, v, g, d, problem.touchdown, problem.cones)),
                           spec["fast_horizon_s"], formulation="viability",
                           **_solver_options(problem, False, label="fast", progress=progress))
    timings["fast_s"] = time.perf_counter() - started
    progress(f"  {fast.metadata['steps']} steps, {fast.metadata['horizon']:.1f} s simulated, "
             f"{timings['fast_s']:.2f} s wall")

    started = time.perf_counter()
    terminal = None
    if reach_avoid and spec.get("slow_speed_axis", False):
        slow, terminal = slow_by_height_speed(problem, fast, progress)
    elif reach_avoid:
        slow = slow_by_height(problem, fast, progress)
    else:
        grid = slow_grid(problem, False)
        h_nodes = grid.coordinate_vectors[0]
        combos = pseudo_controls(problem, fast, h_nodes, False)
        slow_system = SlowRLV(grid, combos, problem.wind_box(h_nodes), control_mode=mode,
                              description="paper: safe V_lo/V_hi per safe gamma")
        h, x, y, p = physical_mesh(grid, stretches(problem, ("h", "x", "y", "psi"), False))
        progress(f"slow problem (h, x, y, psi) on {grid.shape}, up to {max(len(c[0]) for c in combos)} "
                 "pseudo-controls per altitude ...")
        slow = reach.solve(slow_system, grid, grid.broadcast(l_slow(h, x, y, p, d, problem.touchdown, problem.cones)),
                           spec["slow_horizon_s"], formulation="viability",
                           **_solver_options(problem, False, label="slow", progress=progress))
    timings["slow_s"] = time.perf_counter() - started
    span = "ft marched" if "marched_in" in slow.metadata else "s simulated"
    progress(f"  {slow.metadata['steps']} steps, {slow.metadata['horizon']:.1f} {span}, "
             f"{timings['slow_s']:.2f} s wall")

    sixd = None
    if spec["sixd_grid"]:
        sixd, timings["sixd_s"] = compute_sixd(problem, progress)
    meta = dict(format=FORMAT_VERSION, key=problem.key(), formulation=spec["formulation"],
                stretch=dict(zip(("h", "x", "y"), (list(m) for m in stretches(problem, ("h", "x", "y"), reach_avoid))),
                             **dict(zip(("fast_h", "gamma"), (list(m) for m in stretches(
                                 problem, ("h", "gamma"), reach_avoid, stretch_gamma=True))))),
                code_version=code_version(), vehicle_sha256=problem.vehicle.sha256, spec=spec,
                wind_bound_sigmas=problem.wind_bound_sigmas, timings=timings,
                wind_bound_table=dict(zip(("altitude_ft", "bounds"), (a.tolist() for a in problem.wind.bound_table(
                    problem.wind_bound_sigmas)))))
    if reach_avoid:
        tx, ty, _tp = tolerances(problem.touchdown)
        meta["limits"] = dict(min_alpha_rad=d.min_alpha_rad, min_speed_fps=d.min_speed_fps, max_speed_fps=d.max_speed_fps,
                              min_x_ft=d.min_x_ft, max_x_ft=d.max_x_ft, max_abs_y_ft=d.max_abs_y_ft, x_tol_ft=tx, y_tol_ft=ty)
        meta["flare"] = dict(point_mass={k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in pm._asdict().items()},
                             alpha_max_rad=d.max_alpha_rad, max_sink_fps=problem.touchdown.max_sink_fps)
    return Envelope(fast, slow, sixd, meta, terminal)


def _band_tops(h_levels_ft, fraction):
    """Heights (ft) at which the slow march updates its pseudo-controls and wind: every
    stored level, with bands of at most max(20 ft, fraction h) in between (the flare
    pseudo-controls change quickly near the ground). Each band holds its control, and
    each costs one interpolation of the value: fewer bands smear less, more bands
    steer more finely."""
    tops, h = [], 0.0
    for level in h_levels_ft[h_levels_ft > 1e-6]:
        while h + max(20.0, fraction * h) < level - 1e-6:
            h += max(20.0, fraction * h)
            tops.append(h)
        h = float(level)
        tops.append(h)
    return tops


def _band_vertices(cot, omega, inv_sink):
    """Indices of the band's pseudo-controls worth trying: those whose motion per foot of
    descent, (cot, +-omega, inv_sink) (the displacement is linear in it to first order in
    the band's height), is a vertex of the set's convex hull; all of them if the set is
    degenerate. Exact for a value linear across a band's arcs, close for thin bands."""
    n = cot.size
    points = np.column_stack([np.concatenate([cot, cot]), np.concatenate([omega, -omega]), np.concatenate([inv_sink, inv_sink])])
    return np.unique(hull_indices(points) % n)


def slow_by_height(problem, fast_vf, progress=print):
    """The reach-avoid slow value function on the slow grid (h, x, y, psi), marched in
    height. Every slow pseudo-control descends (`pseudo_controls`), so the height is a
    clock: from the touchdown box at h = 0, the value of (x, y, psi) at height h is the
    worst-wind, best-control value at h - ds of where the descent takes it, one band of
    height ds at a time (testbed.rlv_systems.glide_band, semi-Lagrangian, exact arcs), with
    the flight-domain constraint applied. No h axis is discretised, so nothing smears the
    thin touchdown set across heights; the slow grid's h levels store the result. Below
    the runway the value is the terminal one, above the ceiling the constraint."""
    d = problem.domain
    grid = slow_grid(problem, True)
    scales = stretches(problem, ("h", "x", "y", "psi"), True)
    grid3 = reach.Grid(grid.lo[1:], grid.hi[1:], grid.shape[1:], periodic=(2,))
    _h, x, y, psi = (m[0] for m in physical_mesh(grid, scales))
    tx, ty, _tp = tolerances(problem.touchdown)  # the slow value's unit, constraint included
    box = _touchdown_box(problem.touchdown, x, y, psi, aim(problem))
    constraint = -np.minimum.reduce(np.broadcast_arrays((x - d.min_x_ft) / tx, (d.max_x_ft - x) / tx,
                                                        (d.max_abs_y_ft - np.abs(y)) / ty))
    constraint = np.ascontiguousarray(np.broadcast_to(constraint, grid3.shape), dtype=np.float64)
    value = np.maximum(np.broadcast_to(-box, grid3.shape), constraint)
    axes = np.array([scales[1][0], grid3.lo[0], grid3.spacing[0], grid3.shape[0],
                     scales[2][0], grid3.lo[1], grid3.spacing[1], grid3.shape[1],
                     grid3.lo[2], grid3.spacing[2], grid3.shape[2]])
    xs, ys, psis = (np.ascontiguousarray(a.ravel()) for a in (x, y, psi))
    levels = to_physical(grid.coordinate_vectors[0], *scales[0])
    stored = {float(h): value.copy() for h in levels[levels <= 1e-6]}
    pm = problem.point_mass()
    tops = [h for h in _band_tops(levels, problem.spec["band_fraction"]) if h <= d.max_altitude_ft + 1e-6]
    progress(f"slow problem (h, x, y, psi) on {grid.shape}, marched in height over {len(tops)} bands ...")
    lo, started, most, evaluations = 0.0, time.perf_counter(), 0, 0
    out = np.empty_like(value)
    for k, hi in enumerate(tops):
        mid = 0.5 * (lo + hi)
        v, gamma, turn = glides(problem, pm, fast_vf, mid)
        if v.size:
            sink = -v * np.sin(gamma)
            cot, omega, inv_sink = v * np.cos(gamma) / sink, turn / sink, 1.0 / sink
            keep = _band_vertices(cot, omega, inv_sink)
            cot, omega, inv_sink = cot[keep], omega[keep], inv_sink[keep]
            glide_band(value, xs, ys, psis, axes, cot, omega, inv_sink,
                       problem.wind_box(np.array([mid]))[0], hi - lo, constraint, out)
            value, out = out, value
        else:  # nothing can fly this band: every state above it is outside
            value = np.maximum(value, np.maximum(constraint, 1.0))
        most = max(most, v.size)
        evaluations += v.size
        if np.isclose(levels, hi).any():
            stored[float(levels[np.argmin(np.abs(levels - hi))])] = value.copy()
        if k % max(1, len(tops) // 10) == 0 or k == len(tops) - 1:
            progress(f"  slow: {hi:.0f} of {d.max_altitude_ft:.0f} ft, {time.perf_counter() - started:.0f} s wall")
        lo = hi
    top = stored[max(stored)]
    values = np.stack([stored[float(h)] if float(h) in stored else np.maximum(top, (h - d.max_altitude_ft) / tx)
                       for h in levels]).astype(np.float32)
    metadata = dict(formulation="reach_avoid", set="V <= 0", scheme="semi-lagrangian", dtype="float32",
                    horizon=float(d.max_altitude_ft), requested_horizon=None, converged=True, steps=len(tops),
                    marched_in="height (ft)", most_pseudo_controls=most, pseudo_control_bands=evaluations,
                    system=dict(name="rlv-glide-bands", control_mode="min"),
                    code_version=f"{reach.__version__}+{PACKAGE_DIGEST[:12]}")
    return reach.ValueFunction(grid, values, metadata)


def fast_maps(problem):
    """[s_h, s_gamma, c_gamma] of the fast grid's stretch (testbed.energy_slow lookups)."""
    (s_h, _c), (s_g, c_g) = stretches(problem, ("h", "gamma"), True, stretch_gamma=True)
    return np.array([s_h, s_g, c_g])


def slow_by_height_speed(problem, fast_vf, progress=print, prune=True):
    """The energy-aware reach-avoid slow value function (testbed.energy_slow) on the grid
    (h, x, y, psi, V): the slow grid's (h, x, y, psi) and a V axis (energy_slow.speed_axis),
    marched upward from the touchdown box and speed band at h = 0 with the slow grid's h
    levels as the band tops (so that a reading between levels is the march's step).
    Positive outside, in the touchdown box's tolerances (speed terms in max_sink_fps).
    prune False: the exhaustive search (the same values, slower), for the benchmark."""
    from testbed import energy_slow as es
    d, t = problem.domain, problem.touchdown
    grid4 = slow_grid(problem, True)
    scales = stretches(problem, ("h", "x", "y", "psi"), True)
    v_lo, v_step, n_v = es.speed_axis(d, t)
    v_nodes = v_lo + v_step * np.arange(n_v)
    grid = reach.Grid(list(grid4.lo) + [v_lo], list(grid4.hi) + [v_lo + v_step * (n_v - 1)], grid4.shape + (n_v,),
                      periodic=(3,))
    _h, x, y, psi = (m[0] for m in physical_mesh(grid4, scales))
    tx, ty, _tp = tolerances(t)
    box = _touchdown_box(t, x, y, psi, aim(problem))[..., None]
    speed = np.minimum(v_nodes - t.min_speed_fps, t.max_speed_fps - v_nodes) / t.max_sink_fps
    constraint3 = -np.minimum.reduce(np.broadcast_arrays((x - d.min_x_ft) / tx, (d.max_x_ft - x) / tx,
                                                         (d.max_abs_y_ft - np.abs(y)) / ty))
    shape3 = grid4.shape[1:]
    constraint3 = np.ascontiguousarray(np.broadcast_to(constraint3, shape3), dtype=np.float64)
    value = np.maximum(-np.minimum(np.broadcast_to(box, shape3 + (1,)), speed), constraint3[..., None])
    value = np.ascontiguousarray(value, dtype=np.float64)
    axes = es_axes(grid, scales)
    xs, ys, psis = (np.ascontiguousarray(a.ravel()) for a in (x, y, psi))
    slow_levels = to_physical(grid4.coordinate_vectors[0], *scales[0])
    pm = problem.point_mass()
    fast_args, fmaps = queries.lookup_args(fast_vf), fast_maps(problem)
    gammas, mus = es.controls()
    stored = {float(h): value.copy() for h in slow_levels[slow_levels <= 1e-6]}
    tops = [float(h) for h in _band_tops(slow_levels, problem.spec["band_fraction"]) if h <= d.max_altitude_ft + 1e-6]
    levels = np.array(sorted(stored) + tops)
    n_pad = len(stored) - 1
    # the h axis of the stored value is the level index (levels_ft in the metadata)
    grid = reach.Grid([-float(n_pad)] + list(grid.lo[1:]), [float(len(tops))] + list(grid.hi[1:]),
                      (len(levels),) + grid.shape[1:], periodic=(3,))
    progress(f"slow problem (h, x, y, psi, V) on {grid.shape}, marched in height over {len(tops)} bands ...")
    lo, started, evaluations = 0.0, time.perf_counter(), 0
    terminal = None
    top_ft = float(problem.spec.get("gamma_state_below_ft", 0.0))
    low = [h for h in tops if h <= top_ft + 1e-6] if top_ft > 0.0 else []
    if top_ft > 0.0:
        value, terminal, evaluations = _terminal_march(problem, grid, value, xs, ys, psis, axes, constraint3, v_nodes,
                                                       low, progress, started)
        for k, h in enumerate(low, start=1):  # terminal level k is the band top low[k - 1]
            stored[h] = np.min(terminal.values[k], axis=-1)
    if low:
        lo = low[-1]
    out = np.empty_like(value)
    for k, hi in enumerate(tops[len(low):]):
        ok, v_end, dpsi, t_band = es.band_tables(pm, fast_args, fmaps, hi, hi - lo, v_nodes, gammas, mus,
                                                 d.min_alpha_rad, d.max_alpha_rad, d.min_speed_fps, d.max_speed_fps,
                                                 lo <= 1e-6, t.max_sink_fps, problem.spec["wings_level_below_ft"])
        cot = -1.0 / np.tan(gammas)
        wind = problem.wind_box(np.array([0.5 * (lo + hi)]))[0]
        if k == 0 and low:  # the band above the terminal top
            out = _junction_band(terminal, xs, ys, psis, axes, ok, v_end, dpsi, t_band, cot, hi - lo, wind,
                                 constraint3, gammas, prune)
        else:
            es.glide_band_speed(value, xs, ys, psis, axes, ok, v_end, dpsi, t_band, cot, hi - lo, wind, constraint3,
                                out, prune)
        value, out = out, value
        evaluations += int(ok.sum())
        stored[hi] = value.astype(np.float32)
        progress(f"  slow: {hi:.0f} of {d.max_altitude_ft:.0f} ft, {int(ok.sum())} (V, control) pairs, "
                 f"{time.perf_counter() - started:.0f} s wall")
        lo = hi
    values = np.stack([stored[float(h)] for h in levels]).astype(np.float32)
    metadata = dict(formulation="reach_avoid", set="V <= 0", scheme="semi-lagrangian", dtype="float32",
                    horizon=float(d.max_altitude_ft), requested_horizon=None, converged=True, steps=len(tops),
                    marched_in="height (ft)", speed_axis=True, gamma_state_below_ft=top_ft, levels_ft=[float(h) for h in levels], pseudo_control_bands=evaluations,
                    system=dict(name="rlv-energy-glide-bands", control_mode="min"),
                    code_version=f"{reach.__version__}+{PACKAGE_DIGEST[:12]}")
    return reach.ValueFunction(grid, values, metadata), terminal


def _junction_band(terminal, xs, ys, psis, axes, ok, v_end, dpsi, t_band, cot, ds, wind, constraint3, gammas, prune):
    """The 4-D band that ends on the terminal top: each pseudo-control holds its gamma down
    the band, so it arrives with it and is valued on the terminal value at that gamma
    (linear on the gamma axis, as testbed.energy_terminal.quad5 reads it), not at the best
    one. One energy_slow.glide_band_speed per gamma over its own controls, then the
    minimum over the gammas that have an admissible control at each V node (exact: the
    admissibility does not depend on the position)."""
    from testbed import energy_slow as es
    top = terminal.values[-1]
    g_lo, g_step, n_g = terminal.metadata["gamma_axis_rad"]
    best, out = None, np.empty(top.shape[:-1])
    for gamma in np.unique(gammas):
        f = min(max((gamma - g_lo) / g_step, 0.0), n_g - 1.0)
        m = min(int(f), int(n_g) - 2)
        w = f - m
        v_gamma = np.ascontiguousarray(top[..., m] * (1.0 - w) + top[..., m + 1] * w, dtype=np.float64)
        ok_gamma = ok & (gammas == gamma)[None, :]
        es.glide_band_speed(v_gamma, xs, ys, psis, axes, ok_gamma, v_end, dpsi, t_band, cot, ds, wind, constraint3, out,
                            prune)
        candidate = np.where(ok_gamma.any(axis=1), out, np.inf)
        best = candidate if best is None else np.minimum(best, candidate)
    nothing = np.maximum(es.OUTSIDE, constraint3)[..., None]
    return np.ascontiguousarray(np.where(np.isinf(best), nothing, best))


def _terminal_march(problem, grid5, value4, xs, ys, psis, axes, constraint3, v_nodes, tops, progress, started):
    """The march's bands up to tops[-1] with gamma a state (testbed.energy_terminal), from
    the 4-D terminal value value4 (x, y, psi, V) at h = 0 (grid5: the slow grid (h, x, y,
    psi, V), whose (x, y, psi, V) axes the terminal value shares). Returns (the 4-D value at the
    last of these tops, min over gamma; the terminal ValueFunction (level index, x, y, psi, V,
    gamma) with its levels_ft, level k at tops[k - 1]; the (V, gamma, control) triples
    evaluated)."""
    from testbed import energy_slow as es
    from testbed import energy_terminal as et
    d, t = problem.domain, problem.touchdown
    pm = problem.point_mass()
    g_lo, g_step, n_g = et.gamma_axis(problem.spec["gamma_state_min_deg"])
    g_nodes = g_lo + g_step * np.arange(n_g)
    axes5 = np.concatenate([axes, [g_lo, g_step, n_g]])
    gammas, mus = es.controls()
    # the touchdown sink -V sin(gamma) joins the target, in units of its limit (a value of
    # -0.3: 30 % of the sink limit to spare, like the box's terms): the sink is the one the
    # march's gamma reaches, so the plan keeps a margin on it as on the box
    sink = -v_nodes[:, None] * np.sin(g_nodes[None, :])
    value = np.maximum(value4[..., None], (sink - t.max_sink_fps) / t.max_sink_fps)
    value = np.ascontiguousarray(value)
    levels, stored = [0.0], [value.astype(np.float32)]
    out = np.empty_like(value)
    lo, evaluations = 0.0, 0
    progress(f"  terminal bands below {tops[-1] if tops else 0:.0f} ft with gamma a state ({n_g} nodes) ...")
    for hi in tops:
        air = et.band_air(pm, hi, hi - lo)
        tables = et.band_tables(pm, air, hi, hi - lo, v_nodes, g_nodes, gammas, mus, d.min_alpha_rad, d.max_alpha_rad,
                                d.min_speed_fps, d.max_speed_fps, lo <= 1e-6, t.max_sink_fps,
                                problem.spec["wings_level_below_ft"])
        wind = problem.wind_box(np.array([0.5 * (lo + hi)]))[0]
        et.glide_band(value, xs, ys, psis, axes5, *tables, wind, constraint3, out)
        value, out = out, value
        evaluations += int(tables[0].sum())
        levels.append(hi)
        stored.append(value.astype(np.float32))
        progress(f"  slow (gamma a state): {hi:.0f} ft, {int(tables[0].sum())} (V, gamma, control) triples, "
                 f"{time.perf_counter() - started:.0f} s wall")
        lo = hi
    grid = reach.Grid([0.0] + list(grid5.lo[1:]) + [g_lo], [float(len(levels) - 1)] + list(grid5.hi[1:]) +
                      [g_lo + g_step * (n_g - 1)], (len(levels),) + value.shape, periodic=(3,))
    metadata = dict(formulation="reach_avoid", set="V <= 0", scheme="semi-lagrangian", dtype="float32",
                    horizon=float(levels[-1]), requested_horizon=None, converged=True, steps=len(tops),
                    marched_in="height (ft)", levels_ft=levels, gamma_axis_rad=[g_lo, g_step, n_g],
                    pseudo_control_bands=evaluations, system=dict(name="rlv-terminal-glide-bands", control_mode="min"),
                    code_version=f"{reach.__version__}+{PACKAGE_DIGEST[:12]}")
    terminal = reach.ValueFunction(grid, np.stack(stored), metadata)
    return np.ascontiguousarray(np.min(value, axis=-1)), terminal, evaluations


def es_axes(grid, scales):
    """The axes array of testbed.energy_slow.quad for a (h, x, y, psi, V) grid."""
    return np.array([scales[1][0], grid.lo[1], grid.spacing[1], grid.shape[1],
                     scales[2][0], grid.lo[2], grid.spacing[2], grid.shape[2],
                     grid.lo[3], grid.spacing[3], grid.shape[3],
                     grid.lo[4], grid.spacing[4], grid.shape[4]], dtype=np.float64)


def compute_sixd(problem, progress=print):
    """The direct 6D reach-avoid value function and its wall time (s)."""
    d = problem.domain
    grid = sixd_grid(problem)
    scales = stretches(problem, ("h", "x", "y", "V", "gamma", "psi"), True)
    system = SixDRLV(problem.point_mass(), grid, (d.min_alpha_rad, d.max_alpha_rad), d.max_bank_rad,
                     problem.wind_box(to_physical(grid.coordinate_vectors[0], *scales[0])), control_mode="min",
                     stretch_ft=tuple(sc for sc, _c in scales[:3]),
                     live=_live(problem, ("h", "x", "y", "V", "gamma", "psi"), grid, True,
                                problem.spec["sixd_max_altitude_ft"]))
    h, x, y, v, g, p = physical_mesh(grid, scales)
    progress(f"6D problem on {grid.shape} ({grid.size:,} points, {problem.spec['sixd_scheme']}) ...")
    started = time.perf_counter()
    dh = _ground_spacing(grid, scales[0])
    target = np.minimum(_touchdown_fast(problem, h, v, g, dh), _touchdown_slow(problem, h, x, y, p, dh))
    ceiling = problem.spec["sixd_max_altitude_ft"]
    constraint = np.minimum(_domain_fast(problem, h, v, g, target, ceiling, dh),
                            _domain_slow(problem, h, x, y, target, ceiling, dh))
    del h, x, y, v, g, p
    target = grid.broadcast(-target)
    constraint = grid.broadcast(-constraint)
    vf = reach.solve(system, grid, target, None, formulation="reach_avoid", constraint=constraint,
                     integrator="tvd_rk1" if problem.spec["sixd_scheme"] == "first_order" else "tvd_rk3",
                     **_solver_options(problem, True, scheme=problem.spec["sixd_scheme"], label="6D", progress=progress))
    seconds = time.perf_counter() - started
    progress(f"  {vf.metadata['steps']} steps, {vf.metadata['horizon']:.1f} s simulated, {seconds:.1f} s wall")
    return vf, seconds


def cache_dir():
    """Where envelopes are cached: $GLIDEBACK_CACHE, else ~/.cache/glideback."""
    return Path(os.environ.get("GLIDEBACK_CACHE") or Path.home() / ".cache" / "glideback")


MIN_BOX_NODES = 3  # slow-grid nodes across the touchdown box (x, y) and within its heading limit (psi), at the least


def unresolved_box(problem):
    """A warning (str) when a reach-avoid slow grid places fewer than MIN_BOX_NODES nodes
    across the touchdown box along x or y, or within the heading limit it aims for along
    psi, else None. Its target is the box at h = 0, and a grid that does not resolve the
    box has a (nearly) empty capture basin: the schema's default slow grid, 30 points over
    +-10,000 ft with a 500 ft stretch, has 1 and 1 (and 1 heading node, 12 deg apart), and
    22 of its 10 million nodes are inside; quickstart.toml's has 4 and 3 (x from -100 to 75
    ft, its long_margin_ft 25) and 3 headings (5 deg apart, within +-7.5 deg), the coarse
    test grid 3, 3 and 3."""
    if problem.spec["formulation"] != "reach-avoid":
        return None
    names = ("h", "x", "y", "psi")
    grid, maps = slow_grid(problem, True), stretches(problem, names, True)
    td, (long_ft, heading_rad) = problem.touchdown, aim(problem)  # the aimed box and heading limit
    x, y = (to_physical(grid.coordinate_vectors[k], *maps[k]) for k in (1, 2))
    psi_limit = td.psi_half_rad - heading_rad
    counts = [int(np.count_nonzero((x >= -td.x_half_ft) & (x <= td.x_half_ft - long_ft))),
              int(np.count_nonzero(np.abs(y) <= td.y_half_ft)),
              int(np.count_nonzero(np.abs(wrap_angle(grid.coordinate_vectors[3])) <= psi_limit + 1e-9))]
    if min(counts) >= MIN_BOX_NODES:
        return None
    return (f"warning: the slow grid {tuple(problem.spec['slow_grid'])} has {counts[0]} node(s) along x, "
            f"{counts[1]} along y and {counts[2]} along psi inside the touchdown box and heading limit it aims "
            f"for (x from {-td.x_half_ft:g} to {td.x_half_ft - long_ft:g} ft, |y| <= {td.y_half_ft:g} ft, |psi| "
            f"<= {math.degrees(psi_limit):g} deg), fewer than {MIN_BOX_NODES} along one of them: the target is not "
            "resolved and the envelope will be (nearly) empty. Refine [envelope] slow_grid, or concentrate its "
            "position nodes at the box with a smaller position_stretch_ft (quickstart.toml: slow_grid = "
            "[31, 51, 37, 72], 200 ft, 4, 3 and 3 nodes in the box and heading limit it aims for)")


def unconverged(envelope):
    """One warning (str) per value function of the envelope whose run-to-convergence solve
    gave up at its horizon limit (metadata converged False: [envelope] max_horizon_s):
    such a value is that horizon's, not the steady reach-avoid set the envelope stands for,
    and its margins are not to be trusted. [] where every value converged (or was solved
    to a fixed horizon, the paper's viability problems)."""
    warnings = []
    for name in ("fast", "slow", "terminal", "sixd"):
        vf = getattr(envelope, name)
        if vf is None or vf.metadata.get("converged") is not False:
            continue
        limit = (vf.metadata.get("convergence") or {})
        warnings.append(f"warning: the {name} value did not converge: it still changed by more than "
                        f"{limit.get('tolerance', math.nan):g} per {limit.get('window', math.nan):g} s window after "
                        f"{vf.metadata['horizon']:g} s simulated ([envelope] max_horizon_s); its envelope is not the "
                        "steady reach-avoid set: raise max_horizon_s (or coarsen convergence_tolerance)")
    return warnings


def compute_or_load(problem, cache_dir, progress=print):
    """The envelope for `problem` from `cache_dir/envelope-<key>.npz` when that file exists,
    is intact and matches; otherwise computed and saved there. A corrupted cache file is
    reported and replaced. A grid that does not resolve the touchdown box, and a value that
    did not converge (unresolved_box, unconverged), are reported either way. Returns (envelope, path, loaded_from_cache)."""
    warning = unresolved_box(problem)
    if warning is not None:
        progress(warning)
    cache_dir = Path(cache_dir)
    cache_dir.mkdir(parents=True, exist_ok=True)
    key = problem.key()
    path = cache_dir / f"envelope-{key[:16]}.npz"
    if path.exists():
        try:
            envelope = load(path)
            if envelope.meta.get("key") == key:
                progress(f"envelope loaded from {path}")
                for warning in unconverged(envelope):
                    progress(warning)
                return envelope, path, True
            progress(f"{path}: cache key differs; recomputing")
        except InputError as exc:
            progress(f"{exc}; recomputing")
    envelope = compute(problem, progress)
    envelope.save(path)
    progress(f"envelope written to {path}")
    for warning in unconverged(envelope):
        progress(warning)
    return envelope, path, False
