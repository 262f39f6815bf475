"""Grid convergence of the envelope (the paper's stated future work): the safe-set volume
of the fast and slow problems at increasing grid sizes, and its change between grids.

The volume is the share of the flight domain, in physical coordinates, where the node's
value says safe. The grids are uniform in stretched coordinates (testbed.stretch), so a
node stands for a physical cell that grows away from the runway: each node is weighted by
the physical length of its dual cell [xi - d/2, xi + d/2] along every axis, cut to the
flight domain (so the padding cells below the runway and past the domain's edges weigh
nothing). Psi is periodic and unstretched: every node weighs the same.
"""

import dataclasses

import numpy as np

from testbed import envelope
from testbed.stretch import to_physical

FAST_SIZES = (30, 45, 60, 90)
SLOW_SIZES = (20, 30, 40)
FAST_AXES = ("h", "V", "gamma")
SLOW_AXES = ("h", "x", "y", "psi")
_PLACEHOLDER_SLOW = [8, 8, 8, 8]  # the coarsest slow grid, solved only because compute() solves both


def axis_weights(nodes, spacing, scale, centre, lo, hi):
    """Physical length of each node's dual cell cut to [lo, hi] (the axis's units), for
    grid-coordinate nodes of a grid uniform in to_grid(q, scale, centre)."""
    a = to_physical(np.asarray(nodes) - 0.5 * spacing, scale, centre)
    b = to_physical(np.asarray(nodes) + 0.5 * spacing, scale, centre)
    return np.clip(np.minimum(b, hi) - np.maximum(a, lo), 0.0, None)


def volume_fraction(inside, grid, scales, ranges):
    """Share in [0, 1] of the physical box `ranges` ((lo, hi) per axis, None for a
    periodic axis) where the boolean node array `inside` (grid.shape) holds; scales are
    the (scale, centre) stretch of each axis."""
    weights = []
    for k, (nodes, (s, c), r) in enumerate(zip(grid.coordinate_vectors, scales, ranges)):
        if grid.periodic[k]:
            weights.append(np.full(nodes.shape, grid.spacing[k]))
        else:
            weights.append(axis_weights(nodes, grid.spacing[k], s, c, *r))
    covered = np.asarray(inside, dtype=np.float64)
    for w in weights:
        covered = np.tensordot(w, covered, axes=(0, 0))
    return float(covered / np.prod([w.sum() for w in weights]))


def domain_ranges(problem, axes):
    """(lo, hi) of the flight domain along the named axes (ft, ft/s, rad); None for psi."""
    d = problem.domain
    table = dict(h=(0.0, d.max_altitude_ft), x=(d.min_x_ft, d.max_x_ft), y=(-d.max_abs_y_ft, d.max_abs_y_ft),
                 V=(d.min_speed_fps, d.max_speed_fps), gamma=(d.min_gamma_rad, d.max_gamma_rad), psi=None)
    return tuple(table[a] for a in axes)


def safe_nodes(vf):
    """Boolean node array: where the value function says safe (its metadata's set)."""
    return vf.values >= 0 if vf.metadata["set"] == "V >= 0" else vf.values <= 0


def safe_volume(problem, vf, axes):
    """Physical volume share of the flight domain in vf's safe set; axes FAST_AXES or SLOW_AXES."""
    reach_avoid = problem.spec["formulation"] == "reach-avoid"
    scales = envelope.stretches(problem, axes, reach_avoid, stretch_gamma=axes == FAST_AXES)
    return volume_fraction(safe_nodes(vf), vf.grid, scales, domain_ranges(problem, axes))


def study(problem, cache_dir, fast_sizes=FAST_SIZES, slow_sizes=SLOW_SIZES, progress=print):
    """Rows (problem, points per axis (empty for a size given as a shape), grid, volume
    share, change from the previous size, solve wall seconds (from when it was computed),
    loaded from cache); a size is points per axis or a shape (one count per axis). The fast problem is solved at each size with the
    coarsest slow grid; the slow one at each size on the scenario's fast grid. Envelopes
    go through the cache like any other, without the 6D check. The slow volume is
    slow_slices.safe_share's, the one `glideback envelope` prints: the energy-aware value
    (V an axis, h its stored levels) counts a position safe at some node of its V axis."""
    from testbed import slow_slices  # it builds on this module's volume_fraction
    rows = []
    for name, sizes, axes in (("fast", fast_sizes, FAST_AXES), ("slow", slow_sizes, SLOW_AXES)):
        previous = None
        for n in sizes:
            spec = dict(problem.spec, sixd_grid=[])
            shape = [n] * len(axes) if isinstance(n, int) else list(n)
            spec["fast_grid" if name == "fast" else "slow_grid"] = shape
            if name == "fast":
                spec["slow_grid"] = _PLACEHOLDER_SLOW
            variant = dataclasses.replace(problem, spec=spec)
            progress(f"convergence: {name} problem on {' x '.join(map(str, shape))}")
            env, _path, loaded = envelope.compute_or_load(variant, cache_dir, progress)
            seconds = env.meta["timings"][f"{name}_s"]
            volume = (safe_volume(variant, env.fast, axes) if name == "fast"
                      else slow_slices.safe_share(env, variant))  # the energy-aware value's too
            rows.append(dict(problem=name, points_per_axis=n if isinstance(n, int) else "", grid=list(getattr(env, name).grid.shape),
                             volume=volume, change=None if previous is None else volume - previous,
                             seconds=seconds, loaded=loaded))
            previous = volume
    return rows


def table(rows):
    """The rows as a markdown table."""
    lines = [("| problem | points per axis | grid | safe volume (share of the domain) | change from previous | "
              "solve time (s) |"), "|---|---|---|---|---|---|"]
    for r in rows:
        change = "" if r["change"] is None else f"{r['change']:+.4f}"
        seconds = f"{r['seconds']:.1f}" + (" (cached)" if r["loaded"] else "")
        lines.append(f"| {r['problem']} | {r['points_per_axis']} | {' x '.join(map(str, r['grid']))} | "
                     f"{r['volume']:.4f} | {change} | {seconds} |")
    return "\n".join(lines) + "\n"
