"""The system interface: a few compiled pointwise functions plus a tuple of parameter arrays.

The solver builds (and caches on disk) one stage kernel per distinct pair of ``hamiltonian`` and
``dissipation`` functions, inlining them into its loop; the parameter values are runtime data, so
two instances of a system with different parameters share one compiled kernel. See
``reach.systems`` for how to write a system.

Compiled signatures (all numba ``njit`` functions; ``x``, ``p``, ``u``, ``d``, ``out`` 1-D float64
arrays; ``params`` the system's tuple of arrays):

* ``dynamics(x, u, d, params, out)``: writes the time derivative f(x, u, d) of the state.
* ``hamiltonian(x, p, params) -> float``: ``max_u min_d p.f`` when the control maximises,
  ``min_u max_d p.f`` when it minimises (the disturbance always plays the opposite role).
* ``optimal_control(x, p, params, out)`` / ``optimal_disturbance(x, p, params, out)``: the
  inputs attaining that Hamiltonian.
* ``dissipation(x, params, k) -> float``: a bound on ``|dH/dp_k|`` at ``x`` over all costates,
  i.e. ``max_{u,d} |f_k(x, u, d)|`` (state units per time unit), the Lax-Friedrichs coefficient.

Optional block versions, for systems built for one grid whose data are tabulated per node: the
solver works on blocks of ``count`` consecutive lines of the last axis (``n`` nodes each, the
lines consecutive along axis ndim - 2), and a system may evaluate a block in one call, indexing
its tables once per block and looping over its controls outside a loop over the block's nodes
(which vectorises). ``idx`` (int64, ndim) holds the node index of the block's first node on
every axis but the last; node ``i`` of line ``b`` is column ``b * n + i`` of ``xs`` (its
coordinates), ``ps`` (its costate) and ``work`` (a scratch the function may overwrite), all
float64 (ndim, >= count * n), and of the outputs. Each must equal its pointwise function at the
nodes; grids of two or more axes.

* ``block_hamiltonian(idx, count, n, xs, ps, params, work, out)``: ``out[j] = hamiltonian(xs[:, j], ps[:, j], params)``.
* ``block_dissipation(idx, count, n, xs, params, out)``: ``out[k, j] = dissipation(xs[:, j], params, k)``.

Time-invariant systems only: none of the functions takes the time.
"""

import numpy as np


class System:
    """Base class: subclasses call ``super().__init__`` with their compiled functions and arrays.

    Attributes: ``name``, ``ndim``, ``n_controls``, ``n_disturbances``, ``control_mode``
    (``"max"`` or ``"min"``), ``params`` (tuple of C-contiguous arrays), ``parameters`` (a dict of
    plain numbers and lists recorded in a ValueFunction's metadata), the five functions and the
    optional block functions (None: the solver loops over the pointwise ones).
    """

    def __init__(self, *, name, ndim, n_controls, n_disturbances, control_mode, params, parameters,
                 dynamics, hamiltonian, optimal_control, optimal_disturbance, dissipation, block_hamiltonian=None,
                 block_dissipation=None):
        if control_mode not in ("max", "min"):
            raise ValueError(f"control_mode must be 'max' or 'min', got {control_mode!r}")
        self.name = name
        self.ndim = int(ndim)
        self.n_controls = int(n_controls)
        self.n_disturbances = int(n_disturbances)
        self.control_mode = control_mode
        self.params = tuple(np.ascontiguousarray(a) for a in params)
        self.parameters = dict(parameters, control_mode=control_mode)
        self.dynamics = dynamics
        self.hamiltonian = hamiltonian
        self.optimal_control = optimal_control
        self.optimal_disturbance = optimal_disturbance
        self.dissipation = dissipation
        if block_hamiltonian is not None or block_dissipation is not None:
            if self.ndim < 2:
                raise ValueError(f"{name}: block functions need a grid of two or more axes")
        self.block_hamiltonian = block_hamiltonian
        self.block_dissipation = block_dissipation

    @property
    def mode_sign(self):
        """+1.0 when the control maximises the value, -1.0 when it minimises."""
        return 1.0 if self.control_mode == "max" else -1.0

    def __call__(self, x, u, d):
        """f(x, u, d) as a new float64 array (convenience for simulation)."""
        out = np.empty(self.ndim)
        self.dynamics(np.asarray(x, np.float64), np.asarray(u, np.float64).reshape(self.n_controls),
                      np.asarray(d, np.float64).reshape(self.n_disturbances), self.params, out)
        return out

    def __repr__(self):
        return f"{type(self).__name__}({self.parameters})"
