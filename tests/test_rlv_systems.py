"""The RLV Hamiltonians' closed forms against brute-force searches over the controls and
winds, at grid nodes, using each system's own dynamics; their block versions (what the solver
calls) against the pointwise ones; the pseudo-control reduction against the full set."""

import copy
import math

import numpy as np
import pytest

from reach import solve
from reach.grid import Grid
from testbed.pointmass import make_params
from testbed.pointmass import derivatives
from testbed.rlv_systems import FastRLV, SixDRLV, SlowRLV, hull_vertices, turn_side_vertices
from testbed.stretch import jacobian, to_grid, to_physical
from testbed.units import FPS_PER_KT
from testbed.vehicle import load_vehicle

PM = make_params(load_vehicle(), runway_elevation_ft=10.0)
ALPHA = (0.0, math.radians(20.0))
MU = math.radians(60.0)
RNG = np.random.default_rng(3)


def _nodes(grid, count):
    idx = [RNG.integers(0, n, count) for n in grid.shape]
    return np.stack([grid.coordinate_vectors[k][idx[k]] for k in range(grid.ndim)], axis=1)


def _brute(system, x, p, controls, disturbances):
    sign = system.mode_sign
    best = -np.inf
    for u in controls:
        worst = np.inf
        for d in disturbances:
            worst = min(worst, sign * float(p @ system(x, u, d)))
        best = max(best, worst)
    return sign * best


@pytest.mark.parametrize("mode, stretch, gamma_stretch", [("max", 0.0, (0.0, 0.0)), ("min", 0.0, (0.0, 0.0)),
                                                          ("min", 800.0, (0.05, -0.035))])
def test_fast_hamiltonian_is_the_optimum_over_the_control_box(mode, stretch, gamma_stretch):
    top = to_grid(35000.0, stretch)
    g_lo, g_hi = (float(to_grid(g, *gamma_stretch)) for g in (-1.0, 1.0))
    grid = Grid([0.0, 150 * FPS_PER_KT, g_lo], [top, 300 * FPS_PER_KT, g_hi], (12, 10, 11))
    system = FastRLV(PM, grid, ALPHA, MU, control_mode=mode, stretch_h_ft=stretch, stretch_gamma_rad=gamma_stretch)
    alphas = system.params[4]
    controls = [(a, m) for a in alphas for m in np.linspace(-MU, MU, 41)]
    for x in _nodes(grid, 25):
        p = RNG.normal(size=3) * [1e-3, 1e-2, 1.0]
        h = system.hamiltonian(x, p, system.params)
        assert h == pytest.approx(_brute(system, x, p, controls, [()]), rel=1e-9, abs=1e-12)
        u = np.empty(2)
        system.optimal_control(x, p, system.params, u)
        assert sign_value(system, x, p, u) == pytest.approx(h, rel=1e-9, abs=1e-12)


def sign_value(system, x, p, u, d=()):
    return float(p @ system(x, u, d))


@pytest.mark.parametrize("mode, stretch", [("max", (0.0, 0.0, 0.0)), ("min", (0.0, 0.0, 0.0)), ("min", (800.0, 300.0, 500.0))])
def test_sixd_hamiltonian_closed_form_bank_and_worst_wind(mode, stretch):
    grid = Grid([0.0, to_grid(-1e4, stretch[1]), to_grid(-1e4, stretch[2]), 150 * FPS_PER_KT, -1.0, -math.pi],
                [to_grid(35000.0, stretch[0]), to_grid(1e4, stretch[1]), to_grid(1e4, stretch[2]), 300 * FPS_PER_KT, 1.0, math.pi],
                (6, 5, 5, 6, 7, 8), periodic=(5,))
    wind = np.tile([-20.0, 4.0, -3.0, 15.0], (6, 1))
    system = SixDRLV(PM, grid, ALPHA, MU, wind, control_mode=mode, stretch_ft=stretch)
    alphas = system.params[4]
    mus = np.linspace(-MU, MU, 401)
    winds = [(wx, wy) for wx in (-20.0, 4.0) for wy in (-3.0, 15.0)]
    for x in _nodes(grid, 20):
        p = RNG.normal(size=6) * [1e-3, 1e-3, 1e-3, 1e-2, 1.0, 1.0]
        h = system.hamiltonian(x, p, system.params)
        controls = [(a, m) for a in alphas for m in mus]
        brute = _brute(system, x, p, controls, winds)
        # The bank is continuous: a 0.3 deg search step can only fall short of the optimum,
        # by about (0.15 deg)^2 / 2 = 3.4e-6 of the size of p.f (bounded through the
        # dissipation bounds, max |f_k|).
        scale = sum(abs(p[k]) * system.dissipation(x, system.params, k) for k in range(6))
        assert system.mode_sign * (h - brute) >= -1e-12
        assert abs(h - brute) <= 1e-5 * scale


@pytest.mark.parametrize("stretch", [(0.0, 0.0, 0.0), (800.0, 300.0, 500.0)])
def test_slow_hamiltonian_searches_the_pseudo_controls_and_the_wind(stretch):
    grid = Grid([0.0, to_grid(-1e4, stretch[1]), to_grid(-1e4, stretch[2]), -math.pi],
                [to_grid(35000.0, stretch[0]), to_grid(1e4, stretch[1]), to_grid(1e4, stretch[2]), math.pi],
                (5, 6, 6, 8), periodic=(3,))
    combos = []
    for i in range(5):
        n = 3 + i
        combos.append((RNG.uniform(260, 500, n), RNG.uniform(-0.6, 0.1, n), RNG.uniform(0.0, 0.3, n)))
    wind = np.tile([-20.0, 4.0, -3.0, 15.0], (5, 1))
    for mode in ("max", "min"):
        system = SlowRLV(grid, combos, wind, control_mode=mode, stretch_ft=stretch)
        for x in _nodes(grid, 20):
            i = int(round(x[0] / grid.spacing[0]))
            v, gam, turn = combos[i]
            controls = [(v[c], gam[c], t) for c in range(len(v)) for t in (-turn[c], 0.0, turn[c])]
            winds = [(wx, wy) for wx in (-20.0, 4.0) for wy in (-3.0, 15.0)]
            p = RNG.normal(size=4) * [1e-3, 1e-3, 1e-3, 1.0]
            h = system.hamiltonian(x, p, system.params)
            assert h == pytest.approx(_brute(system, x, p, controls, winds), rel=1e-9, abs=1e-12)
            u, d = np.empty(3), np.empty(2)
            system.optimal_control(x, p, system.params, u)
            system.optimal_disturbance(x, p, system.params, d)
            assert float(p @ system(x, u, d)) == pytest.approx(h, rel=1e-9, abs=1e-12)


def test_dissipation_bounds_the_dynamics():
    grid = Grid([0.0, 150 * FPS_PER_KT, -1.0], [35000.0, 300 * FPS_PER_KT, 1.0], (8, 8, 8))
    system = FastRLV(PM, grid, ALPHA, MU)
    for x in _nodes(grid, 30):
        bounds = [system.dissipation(x, system.params, k) for k in range(3)]
        for a in system.params[4]:
            for m in np.linspace(-MU, MU, 9):
                f = system(x, (a, m), ())
                assert np.all(np.abs(f) <= np.array(bounds) * (1 + 1e-12) + 1e-12)


def test_stretched_dynamics_are_the_physical_rates_over_the_jacobian():
    stretch = (800.0, 300.0, 500.0)
    grid = Grid([0.0, to_grid(-1e4, 300.0), to_grid(-1e4, 500.0), 150 * FPS_PER_KT, -1.0, -math.pi],
                [to_grid(35000.0, 800.0), to_grid(1e4, 300.0), to_grid(1e4, 500.0), 300 * FPS_PER_KT, 1.0, math.pi],
                (6, 5, 5, 6, 7, 8), periodic=(5,))
    system = SixDRLV(PM, grid, ALPHA, MU, np.zeros((6, 4)), stretch_ft=stretch)
    for xi in _nodes(grid, 10):
        u, d = (0.2, 0.3), (-7.0, 4.0)
        q = xi.copy()
        for k in range(3):
            q[k] = to_physical(xi[k], stretch[k])
        physical = np.array(derivatives(PM, q[0], q[3], q[4], q[5], u[0], u[1], d[0], d[1]))
        grid_rates = system(xi, u, d)
        for k in range(3):
            grid_rates[k] *= jacobian(xi[k], stretch[k])
        assert np.allclose(grid_rates, physical, rtol=1e-12, atol=1e-9)


def _block_columns(grid, j0, count, idx):
    """Node coordinates (ndim, count * n) of the solver's block of `count` lines from node j0 of
    the axis before the last, at node idx[k] of the axes before that."""
    n, mid = grid.shape[-1], grid.ndim - 2
    xs = np.empty((grid.ndim, count * n))
    for k in range(mid):
        xs[k] = grid.lo[k] + idx[k] * grid.spacing[k]
    xs[mid] = np.repeat(grid.lo[mid] + (j0 + np.arange(count)) * grid.spacing[mid], n)
    xs[-1] = np.tile(grid.lo[-1] + np.arange(n) * grid.spacing[-1], count)
    return xs


def _assert_block_functions_match_pointwise(system, grid, lines, rel=0.0):
    """Every block of `lines` lines (and the short last one): the block functions equal the
    pointwise Hamiltonian and dissipation at each node, for random costates (to `rel`: the
    compiler may contract a multiply-add differently in the two)."""
    n, n_mid = grid.shape[-1], grid.shape[-2]
    ended = 0
    for outer in np.ndindex(*grid.shape[:-2]):
        for j0 in range(0, n_mid, lines):
            count = min(lines, n_mid - j0)
            idx = np.array(outer + (j0, 0), np.int64)
            xs = _block_columns(grid, j0, count, idx)
            ps = RNG.normal(size=xs.shape) * np.array([1e-3, 1e-2, 1e-2, 1.0, 1.0, 1.0][:grid.ndim])[:, None]
            h, alpha = np.full(count * n, np.nan), np.full((grid.ndim, count * n), np.nan)
            system.block_hamiltonian(idx, count, n, xs, ps, system.params, np.empty_like(xs), h)
            system.block_dissipation(idx, count, n, xs, system.params, alpha)
            for j in range(count * n):
                x, p = xs[:, j].copy(), ps[:, j].copy()
                assert h[j] == pytest.approx(system.hamiltonian(x, p, system.params), rel=rel, abs=0.0)
                for k in range(grid.ndim):
                    assert alpha[k, j] == pytest.approx(system.dissipation(x, system.params, k), rel=rel, abs=0.0)
                ended += h[j] == 0.0 and not alpha[:, j].any()
    return ended


def test_fast_block_functions_equal_the_pointwise_ones():
    grid = Grid([0.0, 150 * FPS_PER_KT, -1.0], [to_grid(35000.0, 800.0), 300 * FPS_PER_KT, 1.0], (5, 7, 9))
    live = [grid.coordinate_vectors[0][1], 1e9, 0.0, 275 * FPS_PER_KT, -0.6, 1.0]  # cuts every axis
    system = FastRLV(PM, grid, ALPHA, MU, control_mode="min", live=live, stretch_h_ft=800.0,
                     stretch_gamma_rad=(0.05, -0.035))
    assert _assert_block_functions_match_pointwise(system, grid, lines=3) > 0  # some nodes have ended
    assert _assert_block_functions_match_pointwise(FastRLV(PM, grid, ALPHA, MU, paper_grid=5), grid, lines=7) == 0


def test_slow_block_functions_equal_the_pointwise_ones():
    grid = Grid([0.0, to_grid(-1e4, 300.0), to_grid(-1e4, 500.0), -math.pi],
                [to_grid(35000.0, 800.0), to_grid(1e4, 300.0), to_grid(1e4, 500.0), math.pi], (4, 4, 7, 8),
                periodic=(3,))
    combos = [(RNG.uniform(260, 500, n), RNG.uniform(-0.6, 0.1, n), RNG.uniform(0.0, 0.3, n)) for n in (0, 4, 9, 30)]
    wind = np.tile([-20.0, 4.0, -3.0, 15.0], (4, 1))
    live = [0.0, 1e9, to_grid(-5e3, 300.0), 1e9, to_grid(-2e3, 500.0), to_grid(6e3, 500.0), -4.0, 4.0]
    for mode in ("max", "min"):
        system = SlowRLV(grid, combos, wind, control_mode=mode, live=live, stretch_ft=(800.0, 300.0, 500.0))
        assert _assert_block_functions_match_pointwise(system, grid, lines=3) > 0


def test_sixd_block_functions_equal_the_pointwise_ones():
    grid = Grid([0.0, to_grid(-1e4, 300.0), to_grid(-1e4, 500.0), 150 * FPS_PER_KT, -0.6, -math.pi],
                [to_grid(3000.0, 800.0), to_grid(1e4, 300.0), to_grid(1e4, 500.0), 300 * FPS_PER_KT, 0.3, math.pi],
                (4, 4, 4, 4, 7, 6), periodic=(5,))
    wind = np.tile([-20.0, 4.0, -3.0, 15.0], (4, 1))
    live = [grid.coordinate_vectors[0][1], 1e9, to_grid(-5e3, 300.0), 1e9, to_grid(-2e3, 500.0), 1e9,
            0.0, 275 * FPS_PER_KT, -0.5, 0.2, -4.0, 4.0]  # cuts every axis but psi
    for mode in ("max", "min"):
        system = SixDRLV(PM, grid, ALPHA, MU, wind, control_mode=mode, live=live, stretch_ft=(800.0, 300.0, 500.0))
        assert _assert_block_functions_match_pointwise(system, grid, lines=3, rel=1e-14) > 0


def test_solves_with_the_block_and_the_pointwise_functions_agree_bit_for_bit():
    grid = Grid([0.0, 150 * FPS_PER_KT, -1.0], [35000.0, 300 * FPS_PER_KT, 1.0], (9, 10, 11))
    live = [1000.0, 35000.0, 0.0, 1e9, -1.0, 0.8]
    system = FastRLV(PM, grid, ALPHA, MU, control_mode="min", live=live)
    h, v, g = grid.mesh()
    target = grid.broadcast(np.hypot((h - 4000.0) / 3000.0, (v - 400.0) / 50.0) - 1.0)
    pointwise = copy.copy(system)
    pointwise.block_hamiltonian = pointwise.block_dissipation = None
    a, b = (solve(s, grid, target, 2.0, formulation="brt") for s in (system, pointwise))
    assert a.metadata["steps"] == b.metadata["steps"] and np.array_equal(a.values, b.values)
    assert not np.array_equal(a.values, target)


def test_the_slow_search_keeps_every_optimum_with_a_nonnegative_turn_coefficient():
    # the paper's pseudo-controls: the lowest and highest safe V at each gamma node, with the
    # turn bound L(alpha_max) sin(mu_max) / (m V cos(gamma)) and L proportional to V^2
    gamma = np.repeat(np.linspace(-0.9, 0.3, 30), 2)
    v = np.where(np.arange(60) % 2 == 0, 280.0, 480.0) + RNG.uniform(-20.0, 20.0, 60)
    turn = 2e-6 * v ** 2 * math.sin(MU) / (v * np.cos(gamma))
    keep = turn_side_vertices(v, gamma, turn)
    assert 0 < len(keep) < len(hull_vertices(v, gamma, turn))
    # the system stores the hull (the controller's candidates) and searches the subset
    grid = Grid([0.0, -1e4, -1e4, -math.pi], [35000.0, 1e4, 1e4, math.pi], (4, 4, 4, 8), periodic=(3,))
    system = SlowRLV(grid, [(v, gamma, turn)] * 4, np.zeros((4, 4)))
    assert system.parameters["searched_per_altitude"] == [len(keep)] * 4
    assert system.parameters["combos_per_altitude"] == [len(hull_vertices(v, gamma, turn))] * 4
    points = np.column_stack([v * np.sin(gamma), v * np.cos(gamma), turn])
    directions = RNG.normal(size=(20000, 3))
    directions[:, 2] = np.abs(directions[:, 2]) * RNG.choice([0.0, 1.0, 1e3, 1e5, 1e6], 20000)  # turn ~ 1e-3 of V
    values = points @ directions.T
    assert np.array_equal(values.max(axis=0), values[keep].max(axis=0))
    # with a negative turn coefficient some dropped pseudo-control would be the optimum
    flipped = points @ (directions * [1.0, 1.0, -1.0]).T
    assert np.any(flipped.max(axis=0) > flipped[keep].max(axis=0))
