"""Solver behaviour: periodic wrap, time integrators, slices, convergence mode, reach-avoid,
dissipation variants, memory bound and input checks."""

import tracemalloc

import numba as nb
import numpy as np
import pytest

import reach
from reach import numerical_hamiltonian
from reach.systems import DoubleIntegrator, RigidMotion2D
from reach.systems.rigid_motion import rotate_disk, translate_disk


def test_periodic_axes_wrap_in_the_solver():
    # a smooth periodic profile carried half a period along a periodic axis is the profile rolled
    g = reach.Grid([0.0, -1.0], [4.0, 1.0], (64, 9), periodic=(0,))
    x, y = g.mesh()
    v0 = g.broadcast(np.sin(np.pi * x / 2) + 0.1 * y)
    vf = reach.solve(RigidMotion2D(velocity=(1.0, 0.0)), g, v0, 2.0, formulation="brs", dtype="float64")
    assert np.abs(vf.values - np.roll(v0, -32, axis=0)).max() < 1e-4
    # and a full lap returns it, wrapping both ends of the axis
    vf = reach.solve(RigidMotion2D(velocity=(-1.0, 0.0)), g, v0, 4.0, formulation="brs", dtype="float64")
    assert np.abs(vf.values - v0).max() < 2e-4


def _translation_setup(n=161):
    g = reach.Grid([-2, -2], [2, 2], (n, n))
    x, y = g.mesh()
    centre, radius, velocity = (0.5, 0.25), 0.75, (1.0, 0.5)
    v0 = g.broadcast(np.hypot(x - centre[0], y - centre[1]) - radius)
    exact = lambda T: g.broadcast(translate_disk(x, y, centre, radius, velocity, T))  # noqa: E731
    return g, v0, exact, RigidMotion2D(velocity=velocity)


def test_tvd_runge_kutta_orders_in_time():
    g, v0, exact, system = _translation_setup()
    ref = exact(0.5)
    band = np.abs(ref) <= 0.25
    errs = {}
    for integrator in ("tvd_rk1", "tvd_rk2", "tvd_rk3"):
        errs[integrator] = [np.abs(reach.solve(system, g, v0, 0.5, formulation="brs", integrator=integrator, cfl=cfl,
                                               dtype="float64").values - ref)[band].max() for cfl in (0.8, 0.4, 0.2)]
    orders = {k: np.log2(np.array(e[:-1]) / np.array(e[1:])) for k, e in errs.items()}
    assert np.all((orders["tvd_rk1"] > 0.9) & (orders["tvd_rk1"] < 1.1)), errs
    assert np.all((orders["tvd_rk2"] > 1.85) & (orders["tvd_rk2"] < 2.15)), errs
    # RK3 reaches the WENO5 spatial error floor (~3e-7 on this grid) by cfl 0.4; it is still the best
    assert errs["tvd_rk3"][0] < errs["tvd_rk2"][0] / 20 and errs["tvd_rk3"][1] < errs["tvd_rk3"][0] / 4, errs


def test_time_slices_equal_shorter_solves_bit_for_bit():
    g, v0, _, system = _translation_setup(41)
    vf = reach.solve(system, g, v0, 0.6, formulation="brs", times=[0.25, 0.6], dtype="float64")
    short = reach.solve(system, g, v0, 0.25, formulation="brs", dtype="float64")
    assert np.array_equal(vf.times, [-0.25, -0.6])
    assert np.array_equal(vf.slices[0], short.values) and np.array_equal(vf.slices[1], vf.values)
    assert vf.metadata["horizon"] == 0.6


def _dint(n=61):
    g = reach.Grid([-1.5, -2.5], [1.5, 2.5], (n, n))
    x, v = g.mesh()
    return g, g.broadcast(1 - np.abs(x))


def test_the_solve_on_several_threads_is_the_solve_on_one_bit_for_bit():
    """The stage's block ranges run in numba's thread count of threads; each block is computed
    the same whichever thread takes it."""
    threads = nb.config.NUMBA_NUM_THREADS
    if threads < 2:
        pytest.skip("one thread on this machine: nothing to compare")
    g, v0, _exact, system = _translation_setup(81)
    assert len(numerical_hamiltonian.block_ranges(g.shape, numerical_hamiltonian.BLOCK_NODES, threads)[0]) == threads
    before = nb.get_num_threads()
    try:
        nb.set_num_threads(1)
        alone = reach.solve(system, g, v0, 0.5, formulation="brs")
        nb.set_num_threads(threads)
        shared = reach.solve(system, g, v0, 0.5, formulation="brs")
    finally:
        nb.set_num_threads(before)
    assert alone.metadata["steps"] == shared.metadata["steps"] > 5
    assert np.array_equal(alone.values, shared.values)


def test_convergence_mode_stops_and_reports_the_time():
    g, l = _dint()
    conv = reach.Convergence(tolerance=1e-4, window=0.25, max_horizon=20.0)
    vf = reach.solve(DoubleIntegrator(), g, l, None, formulation="viability", converge=conv, dtype="float64")
    m = vf.metadata
    # the value is stationary once every braking manoeuvre on the grid is over: |v| <= 2.5 at a = 1
    assert m["converged"] is True and 2.5 <= m["horizon"] < 20.0 and m["horizon"] % 0.25 == pytest.approx(0, abs=1e-9)
    longer = reach.solve(DoubleIntegrator(), g, l, m["horizon"] + 2.0, formulation="viability", dtype="float64")
    assert np.abs(longer.values - vf.values).max() < 10 * conv.tolerance
    # a horizon shorter than the convergence time wins, and says it did not converge
    early = reach.solve(DoubleIntegrator(), g, l, 1.0, formulation="viability", converge=conv, dtype="float64")
    assert early.metadata["converged"] is False and early.metadata["horizon"] == 1.0


def test_reach_avoid_matches_straight_line_trajectories():
    # pure translation: x reaches the target disk within T without entering the obstacle disk first
    g = reach.Grid([-2, -1.5], [2, 1.5], (81, 61))
    x, y = g.mesh()
    velocity, T = np.array([1.0, 0.0]), 2.0
    target = lambda px, py: np.hypot(px - 1.0, py) - 0.4  # noqa: E731
    obstacle = lambda px, py: 0.3 - np.hypot(px + 0.2, py - 0.25)  # noqa: E731  g > 0 inside the obstacle
    vf = reach.solve(RigidMotion2D(velocity=tuple(velocity)), g, g.broadcast(target(x, y)), T,
                     formulation="reach_avoid", constraint=g.broadcast(obstacle(x, y)), dtype="float64")
    s = np.linspace(0, T, 4001)[:, None, None]
    px, py = x + velocity[0] * s, y + velocity[1] * s
    exact = np.min(np.maximum(target(px, py), np.maximum.accumulate(obstacle(px, py), axis=0)), axis=0)
    h = 2 * g.spacing.max()
    assert np.all(vf.values[exact <= -h] <= 0) and np.all(vf.values[exact >= h] > 0)
    assert np.abs(vf.values - exact)[np.abs(exact) < 0.3].max() < 0.05
    assert vf.contains(np.array([-1.0, -0.2])) and not vf.contains(np.array([-1.0, 0.3]))  # behind the obstacle


def test_lax_friedrichs_variants_agree_where_the_bound_is_uniform_and_differ_where_not():
    g, v0, exact, system = _translation_setup(81)
    lf = reach.solve(system, g, v0, 0.5, formulation="brs", dissipation="lf", dtype="float64")
    llf = reach.solve(system, g, v0, 0.5, formulation="brs", dissipation="llf", dtype="float64")
    assert np.array_equal(lf.values, llf.values)  # constant velocity: local bound == global bound
    rot = RigidMotion2D(omega=1.0)
    lf = reach.solve(rot, g, v0, 0.5, formulation="brs", dissipation="lf", dtype="float64")
    llf = reach.solve(rot, g, v0, 0.5, formulation="brs", dissipation="llf", dtype="float64")
    assert lf.metadata["steps"] == llf.metadata["steps"]  # the CFL bound is the maximum either way
    x, y = g.mesh()
    ref = g.broadcast(rotate_disk(x, y, (0.5, 0.25), 0.75, 1.0, 0.5))
    band = np.abs(ref) <= 0.25
    err_lf, err_llf = (np.abs(vf.values - ref)[band].max() for vf in (lf, llf))
    assert err_llf < err_lf < 1e-3, (err_llf, err_lf)  # the grid-wide bound diffuses more


def test_at_most_six_value_arrays_during_a_solve():
    # the heaviest case: reach-avoid (target + constraint), RK3 (two buffers), convergence snapshot
    g = reach.Grid([-2, -2], [2, 2], (201, 201))
    x, y = g.mesh()
    target = g.broadcast(np.hypot(x - 1, y) - 0.4)
    constraint = g.broadcast(0.3 - np.hypot(x, y - 0.5))
    system = RigidMotion2D(velocity=(1.0, 0.0))
    args = dict(formulation="reach_avoid", constraint=constraint, dtype="float64",
                converge=reach.Convergence(tolerance=1e-6, window=0.1, max_horizon=0.3))
    reach.solve(system, reach.Grid([-2, -2], [2, 2], (21, 21)), target[::10, ::10], None,
                **dict(args, constraint=constraint[::10, ::10]))  # compile outside the trace
    tracemalloc.start()
    vf = reach.solve(system, g, target, None, **args)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    value_bytes = g.size * 8
    assert vf.metadata["steps"] > 3
    assert peak <= 6 * value_bytes + 256 * 1024, peak / value_bytes


def test_input_checks():
    g, v0, _, system = _translation_setup(41)
    with pytest.raises(ValueError):
        reach.solve(system, g, v0, 1.0, formulation="nope")
    with pytest.raises(ValueError):
        reach.solve(system, g, v0, 1.0, scheme="weno7")
    with pytest.raises(ValueError):
        reach.solve(system, g, v0[:-1], 1.0)
    with pytest.raises(ValueError):
        reach.solve(system, g, v0, 1.0, formulation="reach_avoid")
    with pytest.raises(ValueError):
        reach.solve(system, g, v0, -1.0)
    with pytest.raises(ValueError):
        reach.solve(DoubleIntegrator(), reach.Grid([0, 0, 0], [1, 1, 1], (5, 5, 5)), np.zeros((5, 5, 5)), 1.0)
