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

# numba's OpenMP threads spin while waiting by default; when another process occupies a core, a
# spinning thread keeps the working one off it and each short parallel region costs a scheduler
# slice (Air3D solves measured 20-40x slower). Sleeping waiters avoid that. Set before numba
# launches its thread pool; an explicit setting in the environment wins.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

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
