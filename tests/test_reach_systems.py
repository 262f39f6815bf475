"""Each shipped system's compiled functions agree with each other: H(x, p) = p.f(x, u*, d*), the
optimal inputs beat every other admissible input, and |f_k| never exceeds the dissipation bound."""

import numpy as np
import pytest

from reach.sets import Box, FiniteSet
from reach.systems import Air3D, DoubleIntegrator, RigidMotion2D

SYSTEMS = {
    "air3d_max": (Air3D(), [(-1, 1)], [(-1, 1)]),
    "air3d_min": (Air3D(evader_speed=4.0, pursuer_turn_rate=0.5, control_mode="min"), [(-1, 1)], [(-0.5, 0.5)]),
    "dint_box": (DoubleIntegrator(Box(-1.0, 2.0), Box(-0.3, 0.1)), [(-1.0, 2.0)], [(-0.3, 0.1)]),
    "dint_list": (DoubleIntegrator(FiniteSet([-1.0, 0.5, 2.0]), FiniteSet([-0.3, 0.1])), [(-1.0, 2.0)], [(-0.3, 0.1)]),
    "dint_min": (DoubleIntegrator(Box(-0.5, 0.5), Box(-1.0, 1.0), control_mode="min"), [(-0.5, 0.5)], [(-1, 1)]),
    "rigid": (RigidMotion2D(velocity=(0.3, -1.0), omega=0.7, centre=(1.0, 2.0)), [], []),
}


def _box_samples(bounds, rng, k=25):
    if not bounds:
        return [np.empty(0)]
    lo, hi = np.array(bounds, dtype=float).T
    return [lo + (hi - lo) * rng.uniform(size=lo.size) for _ in range(k)] + [lo, hi]


@pytest.mark.parametrize("name", sorted(SYSTEMS))
def test_hamiltonian_inputs_and_dissipation_are_consistent(name):
    system, u_bounds, d_bounds = SYSTEMS[name]
    rng = np.random.default_rng(7)
    sign = system.mode_sign
    for _ in range(200):
        x = rng.uniform(-8, 8, size=system.ndim)
        p = rng.normal(size=system.ndim)
        u, d = np.empty(system.n_controls), np.empty(system.n_disturbances)
        system.optimal_control(x, p, system.params, u)
        system.optimal_disturbance(x, p, system.params, d)
        h = system.hamiltonian(x, p, system.params)
        assert h == pytest.approx(p @ system(x, u, d), abs=1e-9)
        for other in _box_samples(u_bounds, rng):  # no control does better against d* ...
            assert sign * (p @ system(x, other, d)) <= sign * h + 1e-9
        for other in _box_samples(d_bounds, rng):  # ... and no disturbance does better against u*
            assert sign * (p @ system(x, u, other)) >= sign * h - 1e-9
        for uu in _box_samples(u_bounds, rng, 5):
            for dd in _box_samples(d_bounds, rng, 5):
                f = system(x, uu, dd)
                bounds = [system.dissipation(x, system.params, k) for k in range(system.ndim)]
                assert np.all(np.abs(f) <= np.array(bounds) + 1e-12)
