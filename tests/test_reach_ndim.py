"""The kernel is dimension-generic: a 4-D system written as in ``reach.systems``' docstring
translates a ball across a periodic axis, exactly up to the scheme's error; and the blocks of
grid lines it works on do not change the result."""

import numba as nb
import numpy as np

import reach
from reach import numerical_hamiltonian
from reach.systems import Air3D, DoubleIntegrator

_JIT = dict(cache=True, error_model="numpy", fastmath={"contract"}, inline="always")
VELOCITY = np.array([0.6, -0.3, 0.45, 1.0])


@nb.njit(**_JIT)
def _dynamics(x, u, d, params, out):
    for k in range(4):
        out[k] = params[0][k]


@nb.njit(**_JIT)
def _hamiltonian(x, p, params):
    v = params[0]
    return p[0] * v[0] + p[1] * v[1] + p[2] * v[2] + p[3] * v[3]


@nb.njit(**_JIT)
def _none(x, p, params, out):
    pass


@nb.njit(**_JIT)
def _dissipation(x, params, k):
    return abs(params[0][k])


class Translation4D(reach.System):
    def __init__(self):
        super().__init__(name="translation_4d", ndim=4, n_controls=0, n_disturbances=0, control_mode="max",
                         params=(VELOCITY.copy(),), parameters=dict(velocity=VELOCITY.tolist()),
                         dynamics=_dynamics, hamiltonian=_hamiltonian, optimal_control=_none,
                         optimal_disturbance=_none, dissipation=_dissipation)


def test_four_dimensional_translation_with_a_periodic_axis():
    n, horizon = 19, 1.5
    g = reach.Grid([-2, -2, -2, 0], [2, 2, 2, 4], (n, n, n, 24), periodic=(3,))
    x = g.mesh()
    centre = np.array([0.3, -0.2, 0.1, 0.5])

    def ball(shift):
        # the periodic axis wraps: distance along it is the shortest way round (period 4)
        d3 = (x[3] + shift[3] - centre[3] + 2) % 4 - 2
        return g.broadcast(np.sqrt(sum((x[k] + shift[k] - centre[k]) ** 2 for k in range(3)) + d3 ** 2) - 1.0)

    vf = reach.solve(Translation4D(), g, ball(np.zeros(4)), horizon, formulation="brs", dtype="float64")
    exact = ball(VELOCITY * horizon)  # the last axis travels 1.5 of its 4: the ball wraps round
    band = np.abs(exact) <= 0.3
    err = np.abs(vf.values - exact)[band].max()
    assert err < 0.02, err  # WENO5 on a cone of slope 1 with dx ~ 0.22
    assert np.all((vf.values <= 0)[exact <= -0.3]) and np.all((vf.values > 0)[exact >= 0.3])


def _stage(system, grid, values, block_nodes, scheme):
    """The stage's rates with blocks of about `block_nodes` nodes, in the two ranges of two threads."""
    kernel = numerical_hamiltonian.stage_kernel(system, scheme, np.float64)
    out = np.empty_like(values)
    ranges, per_plane, lines = numerical_hamiltonian.block_ranges(grid.shape, block_nodes, 2)
    bound = max(kernel(first, stop, values, values, out, 0.0, 0.0, 1.0, grid.shape_array, grid.strides_array,
                       grid.periodic_array, grid.lo, grid.spacing, True, np.zeros(grid.ndim), False, system.params,
                       per_plane, lines) for first, stop in ranges)
    return out, bound


def test_the_stage_does_not_depend_on_the_block_size():
    # blocks of one line, of a few lines with a short last block, and of whole planes cover the
    # edges and ghost rows of every axis differently: the rates must agree bit for bit
    rng = np.random.default_rng(5)
    four = reach.Grid([-2, -2, -2, 0], [2, 2, 2, 4], (5, 7, 9, 6), periodic=(3,))
    cases = [(Translation4D(), four, "weno5"), (Translation4D(), four, "eno2"),
             (Translation4D(), reach.Grid([-2, -2, -2, 0], [2, 2, 2, 4], (5, 4, 9, 6), periodic=(2,)), "weno5"),
             (Air3D(), reach.Grid([-6, -10, 0], [20, 10, 2 * np.pi], (6, 11, 7), periodic=(2,)), "weno5"),
             (DoubleIntegrator(), reach.Grid([-1, -2], [1, 2], (13, 10)), "weno5")]
    for system, grid, scheme in cases:
        values = rng.normal(size=grid.size)
        reference, bound = _stage(system, grid, values, 1, scheme)
        for block_nodes in (2 * grid.shape[-1], 3 * grid.shape[-1] + 1, 10 ** 6):
            out, b = _stage(system, grid, values, block_nodes, scheme)
            assert np.array_equal(out, reference) and b == bound, (system.name, grid.shape, block_nodes)
