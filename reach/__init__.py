"""reach: Hamilton-Jacobi-Isaacs reachability on Cartesian grids, compiled with numba.

Entry points:

* ``Grid(lo, hi, shape, periodic=(axis, ...))``: the grid (``reach.grid``).
* ``solve(system, grid, values, horizon, formulation="brt", scheme="weno5", integrator="tvd_rk3",
  cfl=0.75, dissipation="llf", dtype="float32", converge=None, constraint=None, times=None)``:
  returns a ``ValueFunction`` (``reach.solver``, ``reach.formulations``).
* ``ValueFunction``: ``value(x)``, ``gradient(x)``, ``contains(x, margin=0)``, ``save(path)``,
  ``ValueFunction.load(path)``, ``content_hash()`` (``reach.value_function``).
* ``SafetyFilter(value_function, system, margin=0)``: ``u, intervened = filter(x, u_nominal)``.
* ``Convergence(tolerance, window, max_horizon)``, ``SolverSettings``, ``sets.Box``,
  ``sets.FiniteSet``, ``System`` (the interface, ``reach.dynamics``), ``reach.systems``.

Conventions: values evolve backward from the terminal condition at t = 0 to t = -horizon; a
brs/brt/reach_avoid set is {V <= 0}, a viability kernel {V >= 0}. Time, state and value units
are the system's.
"""

__version__ = "0.1.0"

import os as _os

# numba's OpenMP threads (GNU libgomp) spin up to 300000 times while waiting. When another process
# occupies a core, a spinning thread keeps the working one off it and each short parallel region
# costs a scheduler slice (Air3D solves measured 20-40x slower); sleeping at once (PASSIVE) costs
# ~0.35 ms per region to wake a thread on this VM (+40% on Air3D). A short spin keeps both close
# to their best (Air3D, 2 cores: 0.94 s idle, 2.5 s next to a busy process, against 0.90 s and
# 1.8 s at the two extremes). Applies if set before numba starts its threads; the environment wins.
if "OMP_WAIT_POLICY" not in _os.environ:
    _os.environ.setdefault("GOMP_SPINCOUNT", "1000")

from reach.controller import SafetyFilter  # noqa: E402
from reach.convergence import Convergence  # noqa: E402
from reach.dynamics import System  # noqa: E402
from reach.grid import Grid  # noqa: E402
from reach.sets import Box, FiniteSet  # noqa: E402
from reach.solver import SolverSettings, solve  # noqa: E402
from reach.value_function import ValueFunction  # noqa: E402
from reach import systems  # noqa: E402

__all__ = ["Grid", "solve", "SolverSettings", "Convergence", "ValueFunction", "SafetyFilter", "System", "Box",
           "FiniteSet", "systems"]
