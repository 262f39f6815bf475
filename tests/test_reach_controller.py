"""The least-restrictive safety filter on the double integrator's viability kernel."""

import time

import numpy as np
import pytest

import reach
from reach.sets import Box
from reach.systems import DoubleIntegrator
from reach.systems.double_integrator import analytic_viability_value

A, B = 1.0, 0.25  # acceleration and disturbance bounds


@pytest.fixture(scope="module")
def kernel():
    system = DoubleIntegrator(control_set=Box(-A, A), disturbance_set=Box(-B, B))
    g = reach.Grid([-1.5, -2.5], [1.5, 2.5], (101, 101))
    x, v = g.mesh()
    vf = reach.solve(system, g, g.broadcast(1 - np.abs(x)), 4.0, formulation="viability", dtype="float64")
    return system, vf


def _simulate(system, vf, x0, disturbance, margin=0.05, dt=0.01, seconds=12.0, substeps=10):
    """100 Hz sample-and-hold control, exact integration of the double integrator in between."""
    safety = reach.SafetyFilter(vf, system, margin=margin)
    x = np.array(x0, dtype=float)
    worst, interventions = abs(x[0]), 0
    for _ in range(int(seconds / dt)):
        nominal = np.array([A * np.sign(x[0]) if x[0] != 0 else A])  # push towards the nearer wall
        u, intervened = safety(x, nominal)
        interventions += intervened
        for _ in range(substeps):
            acc = u[0] + disturbance(x, vf)
            h = dt / substeps
            x = np.array([x[0] + h * x[1] + 0.5 * h * h * acc, x[1] + h * acc])
            worst = max(worst, abs(x[0]))
    return worst, interventions


def test_filtered_trajectories_never_leave_the_constraint(kernel):
    system, vf = kernel
    rng = np.random.default_rng(3)
    starts = rng.uniform([-1, -2], [1, 2], size=(400, 2))
    starts = starts[analytic_viability_value(starts[:, 0], starts[:, 1], A, B) > 0.08][:12]
    grad = np.empty(2)

    def adversarial(x, vf):  # the worst disturbance for the current gradient
        vf.value_and_gradient(x, grad)
        d = np.empty(1)
        system.optimal_disturbance(x, grad, system.params, d)
        return d[0]

    def random_push(x, vf):
        return rng.uniform(-B, B)

    for x0 in starts:
        for disturbance in (adversarial, random_push):
            worst, interventions = _simulate(system, vf, x0, disturbance)
            assert worst <= 1.0, (x0, worst)
            assert interventions > 0  # the nominal control alone would hit the wall


def test_nominal_control_passes_inside_and_the_filter_is_fast(kernel):
    system, vf = kernel
    safety = reach.SafetyFilter(vf, system, margin=0.05)
    u, intervened = safety(np.array([0.0, 0.0]), np.array([0.3]))
    assert not intervened and u[0] == 0.3
    u, intervened = safety(np.array([0.8, 1.0]), np.array([0.3]))  # heading for the wall too fast
    assert intervened and u[0] == -A
    u, intervened = safety(np.array([5.0, 0.0]), np.array([0.3]))  # off the grid: always filtered
    assert intervened
    x = np.array([0.5, 0.5])
    nominal = np.array([0.1])
    safety(x, nominal)
    start = time.perf_counter()
    for _ in range(2000):
        safety(x, nominal)
    per_call = (time.perf_counter() - start) / 2000
    print(f"\nfilter call: {per_call * 1e6:.1f} us")
    assert per_call < 1e-3  # a 100 Hz loop needs well under 10 ms; generous for a loaded CI machine
