"""Analytic cases: transport of a disk and the double integrator's viability kernel, under refinement.

Expected orders: first order + TVD-RK1 converges at order 1; WENO5 + TVD-RK3 is fifth order in
space and third in time, and with dt proportional to dx (fixed CFL) the time error dominates, so
order 3. The double integrator's value has kinks, which limits every scheme to order 1 in the
maximum norm; WENO5 still gains in the mean (observed ~1.7) and in constant.
"""

import numpy as np

import reach
from reach.sets import Box, FiniteSet
from reach.systems import DoubleIntegrator, RigidMotion2D
from reach.systems.double_integrator import analytic_viability_value
from reach.systems.rigid_motion import rotate_disk, translate_disk

CENTRE, RADIUS = (0.5, 0.25), 0.75


def _disk_error(n, system, exact_fn, horizon, scheme, integrator):
    g = reach.Grid([-2, -2], [2, 2], (n, n))
    x, y = g.mesh()
    vf = reach.solve(system, g, g.broadcast(np.hypot(x - CENTRE[0], y - CENTRE[1]) - RADIUS), horizon,
                     formulation="brs", scheme=scheme, integrator=integrator, dtype="float64")
    exact = g.broadcast(exact_fn(x, y))
    band = np.abs(exact) <= 0.25  # around the set boundary, away from the cone's apex
    return np.abs(vf.values - exact)[band].max()


def _orders(errors):
    return [np.log2(errors[i] / errors[i + 1]) for i in range(len(errors) - 1)]


def test_translated_disk_first_order_and_weno5_side_by_side():
    velocity, horizon = (1.0, 0.5), 0.5
    system = RigidMotion2D(velocity=velocity)
    exact = lambda x, y: translate_disk(x, y, CENTRE, RADIUS, velocity, horizon)  # noqa: E731
    ns = (41, 81, 161)
    first = [_disk_error(n, system, exact, horizon, "first_order", "tvd_rk1") for n in ns]
    weno = [_disk_error(n, system, exact, horizon, "weno5", "tvd_rk3") for n in ns]
    print("\nn      first_order  weno5\n" + "\n".join(f"{n:<6} {a:.3e}    {b:.3e}" for n, a, b in zip(ns, first, weno)))
    assert all(0.85 < o < 1.15 for o in _orders(first)), first
    assert all(o > 2.8 for o in _orders(weno)), weno
    assert first[0] < 0.5 * (4 / 40) and weno[-1] < 1e-5  # grid-dependent tolerance: within dx/2, resp. 1e-5


def test_rotated_disk_weno5_converges():
    omega, horizon = 1.0, np.pi / 2
    system = RigidMotion2D(omega=omega)
    exact = lambda x, y: rotate_disk(x, y, CENTRE, RADIUS, omega, horizon)  # noqa: E731
    errs = [_disk_error(n, system, exact, horizon, "weno5", "tvd_rk3") for n in (41, 81)]
    assert _orders(errs)[0] > 2.5 and errs[-1] < 1e-3, errs


def _kernel_study(n, scheme, integrator, system=None, a=1.0, b=0.0):
    g = reach.Grid([-1.5, -2.5], [1.5, 2.5], (n, n))
    x, v = g.mesh()
    vf = reach.solve(system or DoubleIntegrator(), g, g.broadcast(1 - np.abs(x)), 3.0,
                     formulation="viability", scheme=scheme, integrator=integrator, dtype="float64")
    exact = g.broadcast(analytic_viability_value(x, v, a, b))
    return g, vf, exact


def test_double_integrator_kernel_first_order_and_weno5_side_by_side():
    ns = (51, 101, 201)
    rows = []
    for scheme, integrator in (("first_order", "tvd_rk1"), ("weno5", "tvd_rk3")):
        sup, mean = [], []
        for n in ns:
            g, vf, exact = _kernel_study(n, scheme, integrator)
            err = np.abs(vf.values - exact)
            sup.append(err[np.abs(exact) <= 0.2].max())
            mean.append(err.mean())
            # the kernel {V >= 0} agrees with the analytic one outside a band of two cells
            h = 2 * g.spacing.max()
            assert np.all(vf.values[exact >= h] >= 0) and np.all(vf.values[exact <= -h] < 0)
        rows.append((scheme, sup, mean))
        assert all(o > 0.8 for o in _orders(sup)), (scheme, sup)
    print("\n" + "\n".join(f"{s:<12} sup {['%.2e' % e for e in a]} mean {['%.2e' % e for e in m]}" for s, a, m in rows))
    (_, sup1, mean1), (_, sup5, mean5) = rows
    assert all(0.85 < o < 1.15 for o in _orders(mean1)), mean1
    assert all(o > 1.5 for o in _orders(mean5)), mean5
    assert all(w < f / 3 for w, f in zip(sup5, sup1))


def test_disturbance_shrinks_the_kernel_to_the_net_braking_rate():
    a, b = 1.0, 0.4
    system = DoubleIntegrator(control_set=Box(-a, a), disturbance_set=Box(-b, b))
    g, vf, exact = _kernel_study(101, "weno5", "tvd_rk3", system, a, b)
    h = 2 * g.spacing.max()
    assert np.all(vf.values[exact >= h] >= 0) and np.all(vf.values[exact <= -h] < 0)
    assert np.abs(vf.values - exact)[np.abs(exact) <= 0.2].max() < 0.05
    # the same game with finite input lists searched exhaustively gives the same value, up to the
    # rounding of a differently ordered evaluation (1e-12 here, 400 steps)
    lists = DoubleIntegrator(control_set=FiniteSet([-a, 0.0, a]), disturbance_set=FiniteSet([-b, b]))
    _, vf_lists, _ = _kernel_study(101, "weno5", "tvd_rk3", lists, a, b)
    assert np.abs(vf_lists.values - vf.values).max() < 1e-9


def test_minimising_control_swaps_the_roles():
    # the control (|u| <= 0.5) now minimises and the disturbance (|d| <= 1) maximises: {V >= 0} is
    # the disturbance's kernel, braking at the net rate 1 - 0.5
    system = DoubleIntegrator(control_set=Box(-0.5, 0.5), disturbance_set=Box(-1.0, 1.0), control_mode="min")
    g, vf, exact = _kernel_study(101, "weno5", "tvd_rk3", system, 1.0, 0.5)
    h = 2 * g.spacing.max()
    assert np.all(vf.values[exact >= h] >= 0) and np.all(vf.values[exact <= -h] < 0)
