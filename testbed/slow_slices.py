"""The slow safe set's margin at positions (h, x, y, psi), for its pictures, its rerun
boundary and its volume, whatever the slow value's axes.

The 4-D slow value (h, x, y, psi) is interpolated at the position. The energy-aware one
(testbed.energy_slow: a V axis, its h axis the index of its stored levels) is first
projected on (h, x, y, psi) by its best V node (a position is inside when one of the
axis's airspeeds is safe from it), then interpolated the same way, linearly in height
between stored levels. The controller reads neither: it reads the state's own V by the
march's own step from the level below (testbed.energy_read, 30 to 50 us a reading, too slow
for the 10^5 positions of a figure at each of the V nodes); tests/test_energy_slow.py
measures how often the two agree on the projection."""

import numpy as np

import reach
from testbed import convergence
from testbed.envelope import stretches


def has_speed_axis(env):
    """Whether env's slow value is the energy-aware one (a V axis, testbed.energy_slow)."""
    return bool(env.slow.metadata.get("speed_axis", False))


def slow_margins(env, states):
    """Slow margins (n,), dimensionless, positive inside, NaN off the slow grid, of states
    (n, 6) (h, x, y, V, gamma, psi in ft, ft/s, rad; V and gamma are not read)."""
    states = np.ascontiguousarray(np.atleast_2d(states), dtype=np.float64)
    sign = 1.0 if env.slow.metadata["set"] == "V >= 0" else -1.0
    points = env.grid_state(states)[:, [0, 1, 2, 5]]
    if not has_speed_axis(env):
        return sign * np.asarray(env.slow.value(points), dtype=np.float64)
    grid = env.slow.grid
    levels_ft = np.asarray(env.slow.metadata["levels_ft"], dtype=np.float64)
    points[:, 0] = np.interp(states[:, 0], levels_ft, grid.coordinate_vectors[0])
    block, sub = _covering_block(reach.Grid(grid.lo[:4], grid.hi[:4], grid.shape[:4], periodic=(3,)), points)
    values = env.slow.values[block]
    best = values.max(axis=4) if sign > 0 else values.min(axis=4)
    projected = reach.ValueFunction(sub, best, dict(env.slow.metadata, speed_axis=False))
    return sign * np.asarray(projected.value(points), dtype=np.float64)


MIN_BLOCK_NODES = 4  # nodes per axis that reach.Grid asks of a grid


def _covering_block(grid, points):
    """(index slices, sub-grid): the block of grid's nodes around every finite point (n,
    ndim), one node of room on each side, as a grid of its own, so that the projection
    over V is made on the nodes the interpolation reads, not on all of them: a slice of
    the figures or the rerun recording reads 2 y and 2 psi nodes of the quickstart
    envelope's 37 and 72, and the whole projection was 0.8 s of a campaign's start.
    Interpolated on the block, the points read the same values (the block's nodes are the
    grid's, its bounds the grid's where it reaches them). A periodic axis whose points
    come within a cell of its seam is kept whole and periodic."""
    slices, lo, hi, shape, periodic = [], [], [], [], []
    for k, n in enumerate(grid.shape):
        at = points[:, k][np.isfinite(points[:, k])]
        cells = np.clip((at - grid.lo[k]) / grid.spacing[k], -1.0, float(n))  # off the axis: past its end
        whole = not at.size or (grid.periodic[k] and not (cells.min() >= 1.0 and cells.max() <= n - 2.0))
        if whole:
            i0, i1 = 0, n - 1
        else:
            i0 = min(max(int(np.floor(cells.min())) - 1, 0), n - 1)
            i1 = max(min(int(np.ceil(cells.max())) + 1, n - 1), 0)
            i1 = min(max(i1, i0 + MIN_BLOCK_NODES - 1), n - 1)  # reach.Grid's least nodes an axis
            i0 = max(min(i0, i1 - MIN_BLOCK_NODES + 1), 0)
        slices.append(slice(i0, i1 + 1))
        shape.append(i1 - i0 + 1)
        periodic.append(grid.periodic[k] and whole)
        lo.append(grid.lo[k] + i0 * grid.spacing[k])
        hi.append(grid.hi[k] if whole or (i1 == n - 1 and not grid.periodic[k]) else grid.lo[k] + i1 * grid.spacing[k])
    sub = reach.Grid(lo, hi, tuple(shape), periodic=tuple(k for k, p in enumerate(periodic) if p))
    return tuple(slices), sub


def safe_share(env, problem):
    """Share in [0, 1] of the flight domain's (h, x, y, psi) volume where the slow value
    says safe at its nodes (for the energy-aware value: at some node of its V axis), each
    node weighted by its physical dual cell (testbed.convergence.volume_fraction)."""
    if not has_speed_axis(env):
        return convergence.safe_volume(problem, env.slow, convergence.SLOW_AXES)
    safe = convergence.safe_nodes(env.slow).any(axis=4)
    levels_ft = np.asarray(env.slow.metadata["levels_ft"], dtype=np.float64)
    edges = np.concatenate([[levels_ft[0]], 0.5 * (levels_ft[1:] + levels_ft[:-1]), [levels_ft[-1]]])
    h_weights = np.clip(np.minimum(edges[1:], problem.domain.max_altitude_ft) - np.maximum(edges[:-1], 0.0), 0.0, None)
    grid = env.slow.grid
    plane = reach.Grid(grid.lo[1:4], grid.hi[1:4], grid.shape[1:4], periodic=(2,))  # (x, y, psi)
    axes = ("x", "y", "psi")
    scales, ranges = stretches(problem, axes, True), convergence.domain_ranges(problem, axes)
    per_level = np.array([convergence.volume_fraction(level, plane, scales, ranges) for level in safe])
    return float(np.dot(h_weights, per_level) / h_weights.sum())
