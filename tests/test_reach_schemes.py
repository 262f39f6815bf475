"""Derivative kernels (orders of accuracy), ghost cells and the vectorisable sine/cosine."""

import numba as nb
import numpy as np
import pytest

from reach.boundary_conditions import block_rows, last_rows, outer_rows
from reach.finite_differences import SCHEMES
from reach.finite_differences.upwind import kernel
from reach.vecmath import sincos


@nb.njit(cache=True)
def _derivatives_periodic(deriv, values, inv_dx, dl, dr):
    pad = np.empty(values.size + 6)
    deriv(last_rows(values, pad, 0, values.size, 1, True), values.size, inv_dx, dl, dr)


def _errors(name, n):
    x = 2 * np.pi * np.arange(n) / n
    f = np.sin(x) + 0.5 * np.cos(2 * x)
    exact = np.cos(x) - np.sin(2 * x)
    dl, dr = np.empty(n), np.empty(n)
    _derivatives_periodic(kernel(name, np.float64), f, n / (2 * np.pi), dl, dr)
    return max(np.abs(dl - exact).max(), np.abs(dr - exact).max())


@pytest.mark.parametrize("name", sorted(SCHEMES))
def test_one_sided_derivatives_converge_at_the_formal_order(name):
    order = SCHEMES[name].order
    ns = (40, 80, 160) if order < 5 else (20, 40, 80)
    errs = [_errors(name, n) for n in ns]
    observed = [np.log2(errs[i] / errs[i + 1]) for i in range(2)]
    assert min(observed) > order - 0.25, (errs, observed)


def test_left_and_right_derivatives_are_one_sided():
    # a kink at node 10: the left derivative sees slope -1, the right one +1, exactly
    for name in SCHEMES:
        f = np.abs(np.arange(30.0) - 10.0)
        dl, dr = np.empty(30), np.empty(30)
        _derivatives_periodic(kernel(name, np.float64), f, 1.0, dl, dr)
        if name == "weno5":  # WENO mixes in the crossing stencils with tiny weights
            assert dl[10] == pytest.approx(-1, abs=1e-6) and dr[10] == pytest.approx(1, abs=1e-6)
        else:
            assert (dl[10], dr[10]) == (-1.0, 1.0), name


@nb.njit(cache=True)
def _outer(v, ghost, base, stride, j, n, periodic, width):
    rows = outer_rows(v, ghost, base, stride, j, n, periodic, 3, width)
    out = np.empty((7, width))
    for m in range(7):
        out[m] = rows[m]
    return out


@nb.njit(cache=True)
def _last(v, base, n, periodic):
    pad = np.empty(n + 6)
    rows = last_rows(v, pad, base, n, 1, periodic)
    out = np.empty((7, n))
    for m in range(7):
        out[m] = rows[m]
    return out


def test_ghost_cells_extrapolate_away_from_zero_and_wrap():
    n = 6
    column = np.array([3.0, 2.0, 1.5, 2.5, 4.0, 7.0])  # positive, so ghosts keep |slope| and grow
    v = np.repeat(column, 2)  # a 6 x 2 grid: axis 0 has stride 2, a line has 2 points
    ghost = np.empty((7, 2))
    rows = _outer(v, ghost, 0, 2, 0, n, False, 2)  # node 0: rows are nodes -3..3
    assert np.allclose(rows[:, 0], [6.0, 5.0, 4.0, 3.0, 2.0, 1.5, 2.5])
    rows = _outer(v, ghost, 0, 2, 5, n, False, 2)  # node 5: nodes 2..8
    assert np.allclose(rows[:, 1], [1.5, 2.5, 4.0, 7.0, 10.0, 13.0, 16.0])
    rows = _outer(v, ghost, 0, 2, 1, n, True, 2)  # periodic: nodes -2..4 wrap
    assert np.allclose(rows[:, 0], column[[4, 5, 0, 1, 2, 3, 4]])
    neg = -column
    rows = _last(neg, 0, n, False)  # negative values: ghosts move further below zero
    assert np.allclose(rows[:, 0], [-6.0, -5.0, -4.0, -3.0, -2.0, -1.5, -2.5])
    rows = _last(column, 0, n, True)
    assert np.allclose(rows[:, 5], column[[2, 3, 4, 5, 0, 1, 2]])


@nb.njit(cache=True)
def _block(v, j0, count, n, periodic, width):
    ghost = np.empty((7, count * width))
    rows = block_rows(v, ghost, 0, j0, count, n, periodic, 3, width)
    out = np.empty((7, count * width))
    for m in range(7):
        out[m] = rows[m]
    return out


@nb.njit(cache=True)
def _last_lines(v, base, n, count, periodic):
    pad = np.empty(count * (n + 6))
    rows = last_rows(v, pad, base, n, count, periodic)
    out = np.empty((7, count * (n + 6) - 6))
    for m in range(7):
        out[m] = rows[m]
    return out


@pytest.mark.parametrize("periodic", [False, True])
def test_block_rows_are_the_rows_of_each_line_of_the_block(periodic):
    # a block of lines along the axis before the last has, line by line, that line's rows
    rng = np.random.default_rng(2)
    n, width = 7, 5
    v = rng.normal(size=n * width)
    for j0, count in ((0, 3), (2, 3), (3, 4), (0, 7), (5, 2)):
        rows = _block(v, j0, count, n, periodic, width)
        for b in range(count):
            line = _outer(v, np.empty((7, width)), 0, width, j0 + b, n, periodic, width)
            assert np.array_equal(rows[:, b * width:(b + 1) * width], line), (j0, count, b)
        # and the lines of the last axis, padded together, are each padded on its own
        padded = _last_lines(v, j0 * width, width, count, periodic)
        for b in range(count):
            alone = _last(v, (j0 + b) * width, width, periodic)
            assert np.array_equal(padded[:, b * (width + 6):b * (width + 6) + width], alone)


@nb.njit(cache=True)
def _sincos_many(x, s, c):
    for i in range(x.size):
        s[i], c[i] = sincos(x[i])


def test_sincos_matches_numpy():
    x = np.concatenate([np.linspace(-1e5, 1e5, 200001), np.linspace(-7, 7, 10001), np.arange(-64, 65) * np.pi / 4])
    s, c = np.empty_like(x), np.empty_like(x)
    _sincos_many(x, s, c)
    assert np.abs(s - np.sin(x)).max() < 1e-15 and np.abs(c - np.cos(x)).max() < 1e-15
