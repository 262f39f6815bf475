"""Shipped systems (classic test cases) and how to write a new one.

* ``Air3D``: two identical Dubins vehicles (Mitchell, Bayen and Tomlin 2005), toolbox defaults.
* ``DoubleIntegrator``: bounded acceleration and disturbance; analytic viability kernel of a box.
* ``RigidMotion2D``: constant translation and/or rotation; analytic transport of a disk.

Writing a system
----------------
A system is a few ``numba.njit`` functions plus a tuple of numpy parameter arrays, wrapped in a
``reach.System``. The solver compiles one kernel per pair (hamiltonian, dissipation) and inlines
them into its loop over grid lines, so: use ``inline="always"``, keep them free of Python objects,
allocation and library calls (use ``reach.vecmath.sincos``, not ``math.sin``) and of loops if you
want the kernel vectorised (a finite control list needs a loop; that works, only scalar). State
dependent data (tables, altitude-dependent bounds, per-altitude input sets) go in the parameter
arrays and are indexed from ``x``; ``params`` is the same tuple in every call::

    import numba as nb, numpy as np
    from reach import System
    from reach.vecmath import sincos

    JIT = dict(cache=True, error_model="numpy", fastmath={"contract"}, inline="always")

    @nb.njit(**JIT)
    def dynamics(x, u, d, params, out):          # dx/dt = v cos(th), v sin(th), u + d
        v = params[0][0]
        s, c = sincos(x[2])
        out[0] = v * c; out[1] = v * s; out[2] = u[0] + d[0]

    @nb.njit(**JIT)
    def hamiltonian(x, p, params):               # max_u min_d p.f (params[0][3] = +1) or min max (-1)
        v, w, b, sign = params[0][0], params[0][1], params[0][2], params[0][3]
        s, c = sincos(x[2])
        return p[0] * v * c + p[1] * v * s + sign * (w - b) * abs(p[2])

    @nb.njit(**JIT)
    def optimal_control(x, p, params, out):
        out[0] = params[0][3] * params[0][1] * np.sign(p[2])

    @nb.njit(**JIT)
    def optimal_disturbance(x, p, params, out):
        out[0] = -params[0][3] * params[0][2] * np.sign(p[2])

    @nb.njit(**JIT)
    def dissipation(x, params, k):               # max over u, d of |f_k(x, u, d)|
        s, c = sincos(x[2])
        if k == 0:
            return params[0][0] * abs(c)
        if k == 1:
            return params[0][0] * abs(s)
        return params[0][1] + params[0][2]

    class Dubins(System):
        def __init__(self, speed=1.0, turn_rate=1.0, wind_turn=0.2, control_mode="max"):
            sign = 1.0 if control_mode == "max" else -1.0
            super().__init__(name="dubins", ndim=3, n_controls=1, n_disturbances=1,
                             control_mode=control_mode,
                             params=(np.array([speed, turn_rate, wind_turn, sign]),),
                             parameters=dict(speed=speed, turn_rate=turn_rate, wind_turn=wind_turn),
                             dynamics=dynamics, hamiltonian=hamiltonian,
                             optimal_control=optimal_control,
                             optimal_disturbance=optimal_disturbance, dissipation=dissipation)

``dissipation`` must bound ``|dH/dp_k|`` for every costate (for H = opt p.f that is
``max_{u,d} |f_k|``); too small a bound makes the scheme unstable, a loose one only diffuses more
and shortens the time step. Put the functions at module level in a file of their own: the
compiled kernel is cached under a hash of that file (``reach.specialize``).

A system built for one grid, with its data tabulated per node (``testbed.rlv_systems``), may
also pass ``block_hamiltonian=`` and ``block_dissipation=`` (``reach.dynamics``): the solver then
hands it a block of grid lines at a time, so it reads its tables once per block and loops over
its controls outside a loop over the nodes, which vectorises. They must equal the pointwise
functions at every node.
"""

from reach.systems.air3d import Air3D
from reach.systems.double_integrator import DoubleIntegrator
from reach.systems.rigid_motion import RigidMotion2D

__all__ = ["Air3D", "DoubleIntegrator", "RigidMotion2D"]
