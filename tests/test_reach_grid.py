"""Grid layout and multilinear interpolation (value and gradient), single point and batch."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import reach


def test_spacing_and_nodes_follow_the_toolbox_convention():
    g = reach.Grid([-6, -10, 0], [20, 10, 2 * np.pi], (51, 40, 50), periodic=(2,))
    x, y, psi = g.coordinate_vectors
    assert g.spacing == pytest.approx([26 / 50, 20 / 39, 2 * np.pi / 50])
    assert (x[0], x[-1], y[0], y[-1]) == pytest.approx((-6, 20, -10, 10))  # both bounds are nodes
    assert psi[0] == 0 and psi[-1] == pytest.approx(2 * np.pi - 2 * np.pi / 50)  # no node at hi
    assert g.periodic == (False, False, True) and g.size == 51 * 40 * 50
    assert [m.shape for m in g.mesh()] == [(51, 1, 1), (1, 40, 1), (1, 1, 50)]


def test_bad_grids_are_rejected():
    with pytest.raises(ValueError):
        reach.Grid([0, 0], [1, 1], (10,))
    with pytest.raises(ValueError):
        reach.Grid([0], [1], (3,))
    with pytest.raises(ValueError):
        reach.Grid([0], [1], (10,), periodic=(1,))


def _grid_3d():
    return reach.Grid([-1.0, 0.0, 0.0], [2.0, 1.0, 2 * np.pi], (7, 5, 9), periodic=(2,))


def test_interpolation_is_exact_at_nodes():
    g = _grid_3d()
    rng = np.random.default_rng(0)
    values = rng.normal(size=g.shape)
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in g.shape], indexing="ij"), -1).reshape(-1, 3)
    nodes = g.lo + idx * g.spacing
    assert np.array_equal(g.interpolate(values, nodes), values.reshape(-1))
    assert g.interpolate(values, nodes[17]) == values.reshape(-1)[17]


def _multilinear(coeffs, x, y, z):
    a, b, c, d, e, f, h, k = coeffs
    return a + b * x + c * y + d * z + e * x * y + f * x * z + h * y * z + k * x * y * z


def _multilinear_gradient(coeffs, x, y, z):
    a, b, c, d, e, f, h, k = coeffs
    return np.stack([b + e * y + f * z + k * y * z, c + e * x + h * z + k * x * z, d + f * x + h * y + k * x * y], -1)


@settings(max_examples=40, deadline=None)
@given(coeffs=st.lists(st.floats(-3, 3), min_size=8, max_size=8),
       point=st.tuples(st.floats(-1, 2), st.floats(0, 1), st.floats(0, 1)))
def test_interpolation_reproduces_multilinear_functions(coeffs, point):
    g = reach.Grid([-1.0, 0.0, 0.0], [2.0, 1.0, 1.0], (7, 5, 6))
    values = g.broadcast(_multilinear(coeffs, *g.mesh()))
    x = np.array(point)
    assert g.interpolate(values, x) == pytest.approx(_multilinear(coeffs, *x), abs=1e-11)
    grad = g.interpolate_gradient(values, x)
    assert grad == pytest.approx(_multilinear_gradient(coeffs, *x), abs=1e-10)


def test_batch_matches_single_point_and_nan_outside():
    g = _grid_3d()
    values = np.random.default_rng(1).normal(size=g.shape)
    pts = np.random.default_rng(2).uniform([-1, 0, -10], [2, 1, 10], size=(300, 3))
    batch, grads = g.interpolate(values, pts), g.interpolate_gradient(values, pts)
    for i in range(0, 300, 37):
        assert batch[i] == g.interpolate(values, pts[i])
        assert np.array_equal(grads[i], g.interpolate_gradient(values, pts[i]))
    outside = np.array([[2.1, 0.5, 1.0], [0.0, -0.01, 1.0]])
    assert np.all(np.isnan(g.interpolate(values, outside)))
    assert np.all(np.isnan(g.interpolate_gradient(values, outside)))


def test_periodic_axis_wraps_between_last_node_and_lo():
    g = _grid_3d()
    x, y, psi = g.mesh()
    values = g.broadcast(np.sin(psi))
    dpsi = g.spacing[2]
    last = 2 * np.pi - dpsi
    # halfway between the last node and 2*pi (== node 0) is the mean of the two node values
    mid = g.interpolate(values, np.array([0.5, 0.5, last + 0.5 * dpsi]))
    assert mid == pytest.approx(0.5 * (np.sin(last) + np.sin(0.0)), abs=1e-14)
    # a shift by a whole period, either way, changes nothing
    for shift in (-4 * np.pi, 2 * np.pi, 6 * np.pi):
        p = np.array([0.3, 0.7, 1.234])
        assert g.interpolate(values, p + [0, 0, shift]) == pytest.approx(g.interpolate(values, p), abs=1e-12)
