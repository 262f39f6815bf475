"""The safe glide-back envelope: its computation, its cache and its queries.

Two formulations (scenario key [envelope] formulation):
- "paper": the paper's SUPMIN viability problems, fast (h, V, gamma) over 6 s then slow
  (h, x, y, psi) over 20 s, with the cone-extended constraints l1 and l2
  (testbed.constraints), a 5 x 5 control grid, and grids exactly on the flight domain.
  Safe set {V >= 0}. As ERRATA.md says, a glider cannot stay aloft, so this kernel only
  means "no constraint is violated for the horizon"; it reproduces the paper's setup.
- "reach-avoid" (default): the capture basin of the touchdown set. Fast: from (h, V,
  gamma), reach h = 0 with sink <= max_sink and V in the touchdown speed band while
  staying in the flight domain. Slow: from (h, x, y, psi), with pseudo-controls (V, gamma)
  from the fast basin at each altitude, reach h = 0 inside the touchdown box with
  |psi| <= psi_half while staying in the domain, for every wind in the bound. Computed
  to convergence (no horizon), control minimising; the basin is {V <= 0}.
  Boundary at h = 0: the grid extends two cells below the runway, where the dynamics
  stop (touchdown ends the flight: f = 0 for h < 0, so the value there is its terminal
  one). There the target is the touchdown set and the constraint excludes everything
  else (g > 0 below h = 0 outside the target), so a trajectory that reaches the ground
  outside the touchdown limits fails and one that reaches it inside succeeds; no
  boundary condition of the PDE decides it. The reach-avoid basin therefore means what it claims: the states from which, for
  every admissible wind, some control lands within the limits without leaving the domain
  (up to the grid's resolution and the time-scale decomposition).
- The direct 6D check is always reach-avoid, on a lower ceiling (scenario key
  sixd_max_altitude_ft), with the same target, constraint and winds.

The margin of a state is the envelope value made positive inside, in the dimensionless
measure of testbed.constraints (1 = the domain's half-extent along the nearest axis).
For the decomposition it is min(fast margin at (h, V, gamma), slow margin at (h, x, y,
psi)); for 6D the 6D value.

Files: one .npz holding every value function's arrays, their metadata and the cache key
as JSON, loaded with allow_pickle=False (never executing code), with a content hash
checked on load.
"""

import hashlib
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import reach
from reach.specialize import PACKAGE_DIGEST
from testbed.constraints import l_fast, l_slow, wrap_angle
from testbed.errors import InputError
from testbed.pointmass import lift_drag_gravity, make_params
from testbed.rlv_systems import FastRLV, SixDRLV, SlowRLV, candidate_alphas, turn_rate_bound
from testbed.stretch import to_grid, to_physical
from testbed.vehicle import load_vehicle
from testbed.winds import load_profile

FORMAT_VERSION = 1
_TESTBED_FILES = ("envelope.py", "rlv_systems.py", "constraints.py", "pointmass.py", "aero.py", "atmosphere.py", "winds.py")


def code_version():
    """A digest of the code the envelope depends on (reach and the testbed's physics)."""
    h = hashlib.sha256(PACKAGE_DIGEST.encode())
    here = Path(__file__).resolve().parent
    for name in _TESTBED_FILES:
        h.update((here / name).read_bytes())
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
                   scenario.touchdown, scenario.cones,
                   load_profile(None if scenario.wind_profile == "default" else scenario.wind_profile),
                   scenario.wind_bound_sigmas, dict(scenario.envelope))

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


def stretches(problem, names, reach_avoid, stretch_gamma=False):
    """(scale, centre) of the stretch (testbed.stretch) of each named axis on reach-avoid
    grids: h from altitude_stretch_ft and x, y from position_stretch_ft (centre 0), and
    with stretch_gamma (the fast problem) gamma from gamma_stretch_deg around
    gamma_stretch_centre_deg; (0, 0) for every other axis and for the paper's grids."""
    if not reach_avoid:
        return tuple((0.0, 0.0) for _ in names)
    spec = problem.spec
    maps = dict(h=(spec["altitude_stretch_ft"], 0.0), x=(spec["position_stretch_ft"], 0.0),
                y=(spec["position_stretch_ft"], 0.0))
    if stretch_gamma:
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
        a, b = _axis(a, b, n, pad, pad)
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
    return np.array([float(to_grid(b, s, c)) for name, (s, c) in zip(names, stretches(problem, names, True, stretch_gamma))
                     for b in ranges[name]])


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


def _touchdown_fast(problem, h, V, gamma, dh):
    """Positive inside the fast touchdown set: below the runway, sink within limits, speed
    in band."""
    _sh, _sx, _sy, sv, _sg, _sp = problem.domain.scales()
    t = problem.touchdown
    return np.minimum.reduce(np.broadcast_arrays(
        _below_runway(problem, h, dh), (V * np.sin(gamma) + t.max_sink_fps) / sv, (V - t.min_speed_fps) / sv, (t.max_speed_fps - V) / sv))


def _touchdown_slow(problem, h, x, y, psi, dh):
    """Positive inside the slow touchdown set: below the runway inside the touchdown box
    and heading limits."""
    _sh, sx, sy, _sv, _sg, sp = problem.domain.scales()
    t = problem.touchdown
    return np.minimum.reduce(np.broadcast_arrays(
        _below_runway(problem, h, dh), (t.x_half_ft - np.abs(x)) / sx, (t.y_half_ft - np.abs(y)) / sy,
        (t.psi_half_rad - np.abs(wrap_angle(psi))) / sp))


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

class Envelope:
    """Value functions of the fast and slow problems (and optionally 6D) with their
    metadata; margin and membership of states (h, x, y, V, gamma, psi) in ft, ft/s, rad."""

    def __init__(self, fast, slow, sixd, meta):
        self.fast, self.slow, self.sixd, self.meta = fast, slow, sixd, dict(meta)
        self._fast_sign = 1.0 if fast.metadata["set"] == "V >= 0" else -1.0
        self._slow_sign = 1.0 if slow.metadata["set"] == "V >= 0" else -1.0
        stretch = self.meta.get("stretch", {})
        self._maps = [tuple(stretch.get(k, (0.0, 0.0))) for k in ("h", "x", "y")]
        self._gamma_map = tuple(stretch.get("gamma", (0.0, 0.0)))
        self._fast_point, self._slow_point = np.empty(3), np.empty(4)
        self._grad3, self._grad4 = np.empty(3), np.empty(4)

    @property
    def formulation(self):
        return self.meta["formulation"]

    def grid_state(self, state, gamma=False):
        """States (..., 6) in the value functions' grid coordinates: h, x, y stretched, and
        with gamma=True gamma too (the fast problem's grid)."""
        g = np.array(state, dtype=np.float64)
        for k in range(3):
            g[..., k] = to_grid(g[..., k], *self._maps[k])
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
        if s.ndim == 1:
            (sh, _), (sx, _), (sy, _), (sg, cg) = self._maps[0], self._maps[1], self._maps[2], self._gamma_map
            h = sh * math.asinh(s[0] / sh) if sh > 0 else s[0]
            self._fast_point[0], self._fast_point[1] = h, s[3]
            self._fast_point[2] = sg * math.asinh((s[4] - cg) / sg) if sg > 0 else s[4]
            self._slow_point[0], self._slow_point[3] = h, s[5]
            self._slow_point[1] = sx * math.asinh(s[1] / sx) if sx > 0 else s[1]
            self._slow_point[2] = sy * math.asinh(s[2] / sy) if sy > 0 else s[2]
            vf = self.fast.value_and_gradient(self._fast_point, self._grad3)
            vs = self.slow.value_and_gradient(self._slow_point, self._grad4)
            return min(self._fast_sign * vf, self._slow_sign * vs)
        fast = self._fast_sign * self.fast.value(self.grid_state(s, gamma=True)[:, [0, 3, 4]])
        slow = self._slow_sign * self.slow.value(self.grid_state(s)[:, [0, 1, 2, 5]])
        return np.minimum(fast, slow)

    def inside(self, state, margin=0.0, source="decomposition"):
        """Whether the state(s) lie inside with at least `margin` to spare (False off the grids)."""
        m = self.margin(state, source)
        return bool(m >= margin) if np.ndim(m) == 0 else np.asarray(m >= margin)

    # Storage -------------------------------------------------------------------------------------
    def save(self, path):
        """Write the envelope to one .npz file, atomically (a temporary file then a rename)."""
        path = Path(path)
        arrays = {}
        for name, vf in (("fast", self.fast), ("slow", self.slow), ("sixd", self.sixd)):
            if vf is None:
                continue
            for key, array in vf._arrays().items():
                arrays[f"{name}__{key}"] = array
            arrays[f"{name}__metadata"] = np.array(vf._metadata_json())
            arrays[f"{name}__content_hash"] = np.array(vf.content_hash())
        arrays["meta"] = np.array(json.dumps(self.meta, sort_keys=True))
        arrays["content_hash"] = np.array(_hash_arrays(arrays))
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
        tmp.replace(path)


def _hash_arrays(arrays):
    h = hashlib.sha256()
    for name in sorted(arrays):
        if name == "content_hash":
            continue
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape};".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _value_function(data, name):
    grid = reach.Grid(data[f"{name}__grid_lo"], data[f"{name}__grid_hi"],
                      tuple(int(n) for n in data[f"{name}__grid_shape"]),
                      periodic=tuple(int(a) for a in data[f"{name}__grid_periodic"]))
    has_slices = f"{name}__slices" in data
    vf = reach.ValueFunction(grid, data[f"{name}__values"], json.loads(str(data[f"{name}__metadata"])),
                             times=data[f"{name}__times"] if has_slices else None,
                             slices=data[f"{name}__slices"] if has_slices else None)
    if vf.content_hash() != str(data[f"{name}__content_hash"]):
        raise ValueError(f"{name} value function: content hash mismatch")
    return vf


def load(path):
    """The envelope that `glideback envelope` wrote (an .npz file). Raises InputError naming
    the file if it is missing, not an envelope, or corrupted (its content hash does not
    match). Never unpickles: loading executes no code from the file."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as npz:
            data = {k: npz[k] for k in npz.files}
    except FileNotFoundError:
        raise InputError(f"{path}: envelope file not found") from None
    except Exception as exc:  # zip, header or dtype errors: a damaged or foreign file
        raise InputError(f"{path}: not a readable envelope file ({type(exc).__name__}: {exc})") from None
    try:
        if str(data["content_hash"]) != _hash_arrays(data):
            raise ValueError("content hash mismatch (file corrupted or edited)")
        meta = json.loads(str(data["meta"]))
        if meta.get("format") != FORMAT_VERSION:
            raise ValueError(f"format {meta.get('format')!r}, expected {FORMAT_VERSION}")
        sixd = _value_function(data, "sixd") if "sixd__values" in data else None
        return Envelope(_value_function(data, "fast"), _value_function(data, "slow"), sixd, meta)
    except (KeyError, ValueError, TypeError) as exc:
        raise InputError(f"{path}: not a valid envelope file: {exc}") from None


# Computation -------------------------------------------------------------------------------------

def _safe_mask(vf, points):
    v = vf.value(points)
    return (v >= 0.0) if vf.metadata["set"] == "V >= 0" else (v <= 0.0)


def pseudo_controls(problem, fast_vf, h_nodes, reach_avoid):
    """Per slow h node (grid coordinates, the fast grid's h stretch), the (V ft/s, gamma rad, turn bound rad/s) pseudo-controls drawn
    from the fast safe set: for every safe gamma of the fast grid, its lowest and highest
    safe V (the paper's rule); for reach-avoid also the safe V with the largest turn bound.
    The turn bound is the paper's L(alpha_max) sin(mu_max) / (m V cos gamma) for "paper"
    and a coordinated turn that holds gamma (g tan(mu) / V, lift-limited) for
    reach-avoid. Where the fast safe set is empty at an altitude, every (V, gamma) node is
    offered: those states are outside the envelope anyway, through the fast margin."""
    d, pm = problem.domain, problem.point_mass()
    _h, v_nodes, g_nodes = fast_vf.grid.coordinate_vectors
    h_fast_lo, h_fast_hi = fast_vf.grid.lo[0], fast_vf.grid.hi[0]
    alphas = candidate_alphas(pm.alpha_bp_deg, d.min_alpha_rad, d.max_alpha_rad, paper_grid=0 if reach_avoid else 5)
    h_map, g_map = stretches(problem, ("h", "gamma"), reach_avoid, stretch_gamma=True)
    vv, gg_grid = np.meshgrid(v_nodes, g_nodes, indexing="ij")
    gg = to_physical(gg_grid, *g_map)  # physical gamma (rad) of each fast grid node
    combos = []
    for h in h_nodes:
        hq = min(max(h, h_fast_lo), h_fast_hi)
        h_aero = max(float(to_physical(h, *h_map)), 0.0)
        points = np.column_stack([np.full(vv.size, hq), vv.ravel(), gg_grid.ravel()])
        safe = _safe_mask(fast_vf, points).reshape(vv.shape)
        lift_max = np.array([max(lift_drag_gravity(pm, h_aero, float(v), float(a))[0] for a in alphas) for v in v_nodes])
        gravity = lift_drag_gravity(pm, h_aero, float(v_nodes[0]), 0.0)[2]
        turn = turn_rate_bound(lift_max[:, None], vv, gg, gravity, d.max_bank_rad, reach_avoid)
        if not safe.any():
            safe = np.ones_like(safe)
        pick = np.zeros_like(safe)
        for k in range(len(g_nodes)):
            rows = np.flatnonzero(safe[:, k])
            if rows.size:
                pick[rows[0], k] = pick[rows[-1], k] = True
                if reach_avoid:
                    pick[rows[np.argmax(turn[rows, k])], k] = True
        combos.append((vv[pick], gg[pick], turn[pick]))
    return combos


def _solver_options(problem, reach_avoid, scheme=None):
    spec = problem.spec
    options = dict(scheme=scheme or spec["scheme"], cfl=spec["cfl"])
    if reach_avoid:
        options["converge"] = reach.Convergence(spec["convergence_tolerance"], spec["convergence_window_s"],
                                                spec["max_horizon_s"])
    return options


def compute(problem, progress=print):
    """Solve the envelope for `problem` (a Problem); progress(str) reports each stage and
    its timing. Returns an Envelope."""
    spec = problem.spec
    reach_avoid = spec["formulation"] == "reach-avoid"
    d = problem.domain
    pm = problem.point_mass()
    mode = "min" if reach_avoid else "max"
    timings = {}

    grid = fast_grid(problem, reach_avoid)
    scales = stretches(problem, ("h", "V", "gamma"), reach_avoid, stretch_gamma=True)
    fast_system = FastRLV(pm, grid, (d.min_alpha_rad, d.max_alpha_rad), d.max_bank_rad, control_mode=mode,
                          paper_grid=0 if reach_avoid else 5,
                          live=_live(problem, ("h", "V", "gamma"), grid, reach_avoid, stretch_gamma=True),
                          stretch_h_ft=scales[0][0], stretch_gamma_rad=scales[2])
    h, v, g = physical_mesh(grid, scales)
    started = time.perf_counter()
    progress(f"fast problem (h, V, gamma) on {grid.shape} ...")
    if reach_avoid:
        dh = _ground_spacing(grid, scales[0])
        target = _touchdown_fast(problem, h, v, g, dh)
        fast = reach.solve(fast_system, grid, grid.broadcast(-target), None, formulation="reach_avoid",
                           constraint=grid.broadcast(-_domain_fast(problem, h, v, g, target, d.max_altitude_ft, dh)),
                           **_solver_options(problem, True))
    else:
        fast = reach.solve(fast_system, grid, grid.broadcast(l_fast(h, v, g, d, problem.touchdown, problem.cones)),
                           spec["fast_horizon_s"], formulation="viability", **_solver_options(problem, False))
    timings["fast_s"] = time.perf_counter() - started
    progress(f"  {fast.metadata['steps']} steps, {fast.metadata['horizon']:.1f} s simulated, "
             f"{timings['fast_s']:.2f} s wall")

    grid = slow_grid(problem, reach_avoid)
    scales = stretches(problem, ("h", "x", "y", "psi"), reach_avoid)
    h_nodes = grid.coordinate_vectors[0]
    started = time.perf_counter()
    combos = pseudo_controls(problem, fast, h_nodes, reach_avoid)
    slow_system = SlowRLV(grid, combos, problem.wind_box(to_physical(h_nodes, *scales[0])), control_mode=mode,
                          stretch_ft=tuple(sc for sc, _c in scales[:3]),
                          description="paper: safe V_lo/V_hi per safe gamma" if not reach_avoid else
                          "reach-avoid: safe V_lo/V_hi/max-turn per safe gamma",
                          live=_live(problem, ("h", "x", "y", "psi"), grid, reach_avoid))
    h, x, y, p = physical_mesh(grid, scales)
    progress(f"slow problem (h, x, y, psi) on {grid.shape}, up to {max(len(c[0]) for c in combos)} "
             "pseudo-controls per altitude ...")
    if reach_avoid:
        dh = _ground_spacing(grid, scales[0])
        target = _touchdown_slow(problem, h, x, y, p, dh)
        slow = reach.solve(slow_system, grid, grid.broadcast(-target), None, formulation="reach_avoid",
                           constraint=grid.broadcast(-_domain_slow(problem, h, x, y, target, d.max_altitude_ft, dh)),
                           **_solver_options(problem, True))
    else:
        slow = reach.solve(slow_system, grid, grid.broadcast(l_slow(h, x, y, p, d, problem.touchdown, problem.cones)),
                           spec["slow_horizon_s"], formulation="viability", **_solver_options(problem, False))
    timings["slow_s"] = time.perf_counter() - started
    progress(f"  {slow.metadata['steps']} steps, {slow.metadata['horizon']:.1f} s simulated, "
             f"{timings['slow_s']:.2f} s wall")

    sixd = None
    if spec["sixd_grid"]:
        sixd, timings["sixd_s"] = compute_sixd(problem, progress)
    meta = dict(format=FORMAT_VERSION, key=problem.key(), formulation=spec["formulation"],
                stretch=dict(zip(("h", "x", "y", "gamma"), (list(m) for m in stretches(
                    problem, ("h", "x", "y", "gamma"), reach_avoid, stretch_gamma=True)))),
                code_version=code_version(), vehicle_sha256=problem.vehicle.sha256, spec=spec,
                wind_bound_sigmas=problem.wind_bound_sigmas, timings=timings)
    return Envelope(fast, slow, sixd, meta)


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
                     **_solver_options(problem, True, scheme=problem.spec["sixd_scheme"]))
    seconds = time.perf_counter() - started
    progress(f"  {vf.metadata['steps']} steps, {vf.metadata['horizon']:.1f} s simulated, {seconds:.1f} s wall")
    return vf, seconds


def compute_or_load(problem, cache_dir, progress=print):
    """The envelope for `problem` from `cache_dir/envelope-<key>.npz` when that file exists,
    is intact and matches; otherwise computed and saved there. A corrupted cache file is
    reported and replaced. Returns (envelope, path, loaded_from_cache)."""
    cache_dir = Path(cache_dir)
    cache_dir.mkdir(parents=True, exist_ok=True)
    key = problem.key()
    path = cache_dir / f"envelope-{key[:16]}.npz"
    if path.exists():
        try:
            envelope = load(path)
            if envelope.meta.get("key") == key:
                progress(f"envelope loaded from {path}")
                return envelope, path, True
            progress(f"{path}: cache key differs; recomputing")
        except InputError as exc:
            progress(f"{exc}; recomputing")
    envelope = compute(problem, progress)
    envelope.save(path)
    progress(f"envelope written to {path}")
    return envelope, path, False
