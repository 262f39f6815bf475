"""Air3D (Mitchell, Bayen and Tomlin 2005) with the toolbox defaults: the capture tube at t = -2.8.

Reference extents: hj_reachability 0.7.0 (float32, WENO5, TVD-RK3, CFL 0.75, its default
extrapolate-away-from-zero boundaries) on the same 51 x 40 x 50 grid gives, on the line y = 0,
the tube between x = -4.9934 and x = 17.6571 at psi = pi (head-on), x = 7.0869 at psi = pi/2 and
x = 5.0221 at psi = 0 (numbers read off its result by multilinear interpolation; that solver is
not run by the tests).
"""

import numpy as np
import pytest

import reach
from reach.systems import Air3D

HJ_EXTENT = {np.pi: (-4.9934, 17.6571), np.pi / 2: (-4.9934, 7.0869), 0.0: (-4.9934, 5.0221)}


def _solve(shape):
    g = reach.Grid([-6, -10, 0], [20, 10, 2 * np.pi], shape, periodic=(2,))
    x, y, _ = g.mesh()
    return reach.solve(Air3D(), g, g.broadcast(np.hypot(x, y) - 5), 2.8, formulation="brt")


@pytest.fixture(scope="module")
def coarse():
    return _solve((51, 40, 50))


def _extent_on_x_axis(vf, psi):
    xs = np.linspace(-6, 20, 5201)
    v = vf.value(np.stack([xs, np.zeros_like(xs), np.full_like(xs, psi)], 1))
    crossings = np.nonzero(np.diff(np.sign(v)))[0]
    return [xs[i] - v[i] * (xs[i + 1] - xs[i]) / (v[i + 1] - v[i]) for i in crossings]


def test_tube_is_symmetric_in_y(coarse):
    v = coarse.values
    mirrored = v[:, ::-1, (-np.arange(v.shape[2])) % v.shape[2]]  # (x, y, psi) -> (x, -y, -psi)
    # exact in exact arithmetic; float32 round-off is amplified by the WENO weights near kinks
    # (the same solve in float64 is symmetric to 1e-10)
    assert np.abs(v - mirrored).max() < 1e-2
    assert np.all(((v <= 0) == (mirrored <= 0)) | (np.abs(v) < 1e-2))


def test_tube_contains_the_target_and_matches_the_reference_extent(coarse):
    x, y, _ = coarse.grid.mesh()
    assert np.all(coarse.values[np.broadcast_to(np.hypot(x, y) <= 5, coarse.grid.shape)] <= 0)
    assert coarse.metadata["steps"] == pytest.approx(364, abs=2)  # the reference takes 364 steps too
    for psi, expected in HJ_EXTENT.items():
        assert _extent_on_x_axis(coarse, psi) == pytest.approx(expected, abs=0.05), psi
    # head-on, the pursuer closes at 10 m/s: nothing beyond 5 + 10 * 2.8 m can be captured
    assert _extent_on_x_axis(coarse, np.pi)[1] < 5 + 10 * 2.8


def test_tube_is_stable_under_grid_refinement(coarse):
    fine = _solve((76, 60, 75))
    for psi in HJ_EXTENT:
        ext_c, ext_f = _extent_on_x_axis(coarse, psi), _extent_on_x_axis(fine, psi)
        assert len(ext_f) == 2 and ext_f == pytest.approx(ext_c, abs=0.3), (psi, ext_c, ext_f)  # < one cell
    vol_c = (coarse.values <= 0).mean()
    vol_f = (fine.values <= 0).mean()
    assert abs(vol_f - vol_c) < 0.01 * vol_c + 0.002, (vol_c, vol_f)
