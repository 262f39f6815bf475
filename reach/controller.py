"""Least-restrictive safety filter from a value function (Mitchell et al. 2005; Fisac et al. 2019).

The safety value is ``s(x) = V(x)`` when the system's control maximises V and ``-V(x)`` when it
minimises, so safety means s > 0 in both cases (the complement of a capture tube, a viability
kernel, a reach-avoid set). The filter passes the nominal control while ``s(x) > margin`` and
otherwise applies the optimal control of the system at the gradient of the interpolated V.
"""

import numpy as np


class SafetyFilter:
    """``u, intervened = SafetyFilter(value_function, system, margin=0.0)(x, u_nominal)``.

    margin is in value units. A state off the grid is clamped onto it (non-periodic axes) and
    always filtered, since the value there is unknown.
    """

    def __init__(self, value_function, system, margin=0.0):
        if value_function.metadata["system"]["name"] != system.name:
            raise ValueError("the value function was computed for another system")
        if system.n_controls == 0:
            raise ValueError("the system has no control to filter")
        self.value_function = value_function
        self.system = system
        self.margin = float(margin)
        self._sign = system.mode_sign
        grid = value_function.grid
        self._lo = np.where(grid.periodic, -np.inf, grid.lo)
        self._hi = np.where(grid.periodic, np.inf, grid.hi)
        self._grad = np.empty(grid.ndim)

    def safety_value(self, x):
        """s(x) = sign * V(x) (value units); NaN off the grid."""
        return self._sign * self.value_function.value(np.asarray(x, dtype=np.float64))

    def __call__(self, x, u_nominal):
        x = np.asarray(x, dtype=np.float64)
        inside = bool(np.all((x >= self._lo) & (x <= self._hi)))
        xc = x if inside else np.clip(x, self._lo, self._hi)
        value = self.value_function.value_and_gradient(xc, self._grad)
        if inside and self._sign * value > self.margin:
            return np.asarray(u_nominal, dtype=np.float64), False
        u = np.empty(self.system.n_controls)
        self.system.optimal_control(xc, self._grad, self.system.params, u)
        return u, True
