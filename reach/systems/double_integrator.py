"""Double integrator with a bounded acceleration and an additive bounded disturbance.

State (position, velocity) in (m, m/s), time in s: dx/dt = v, dv/dt = u + d. With the control
maximising and the constraint ``l = 1 - |x|`` (stay in the box |x| <= 1), ``formulation="viability"``
gives the discriminating kernel; for u in [-a, a] and d in [-b, b], b < a, its value is known in
closed form (``analytic_viability_value``): the largest position reached when braking at the net
rate a - b, measured from the wall.

Control and disturbance sets are ``reach.sets.Box`` (closed-form optimum) or ``FiniteSet``
(exhaustive search; a box given alongside a finite set is searched over its two vertices, which
is exact because f is affine in u and d).
"""

import numba as nb
import numpy as np

from reach.dynamics import System
from reach.sets import Box

_JIT = dict(cache=True, error_model="numpy", fastmath={"contract"}, inline="always")


@nb.njit(**_JIT)
def _dynamics(x, u, d, params, out):
    out[0] = x[1]
    out[1] = u[0] + d[0]


@nb.njit(**_JIT)
def _dissipation(x, params, k):
    if k == 0:
        return abs(x[1])
    return params[0][4]  # max |u| + max |d|


# Box sets: params[0] = [u_lo, u_hi, d_lo, d_hi, max|u| + max|d|, sign]
@nb.njit(**_JIT)
def _hamiltonian_box(x, p, params):
    u_lo, u_hi, d_lo, d_hi, sign = params[0][0], params[0][1], params[0][2], params[0][3], params[0][5]
    c = sign * p[1]  # the control maximises c*u, the disturbance minimises c*d
    return p[0] * x[1] + sign * (max(c * u_lo, c * u_hi) + min(c * d_lo, c * d_hi))


@nb.njit(**_JIT)
def _box_pick(c, lo, hi):
    """The box end maximising c*u (the midpoint when c == 0)."""
    return hi if c > 0 else (lo if c < 0 else 0.5 * (lo + hi))


@nb.njit(**_JIT)
def _optimal_control_box(x, p, params, out):
    out[0] = _box_pick(params[0][5] * p[1], params[0][0], params[0][1])


@nb.njit(**_JIT)
def _optimal_disturbance_box(x, p, params, out):
    out[0] = _box_pick(-params[0][5] * p[1], params[0][2], params[0][3])


# Finite sets: params = ([.., .., .., .., max|u| + max|d|, sign], controls (k, 1), disturbances (j, 1))
@nb.njit(cache=True, error_model="numpy")
def _game(x, p, params):
    """(max_u min_d sign * p.f, index of the maximising u) by exhaustive search."""
    sign, controls, disturbances = params[0][5], params[1], params[2]
    best, best_i = -np.inf, 0
    for i in range(controls.shape[0]):
        worst = np.inf
        for j in range(disturbances.shape[0]):
            worst = min(worst, sign * (p[0] * x[1] + p[1] * (controls[i, 0] + disturbances[j, 0])))
        if worst > best:
            best, best_i = worst, i
    return best, best_i


@nb.njit(cache=True, error_model="numpy")
def _hamiltonian_finite(x, p, params):
    return params[0][5] * _game(x, p, params)[0]


@nb.njit(cache=True, error_model="numpy")
def _optimal_control_finite(x, p, params, out):
    out[0] = params[1][_game(x, p, params)[1], 0]


@nb.njit(cache=True, error_model="numpy")
def _optimal_disturbance_finite(x, p, params, out):
    sign, u, disturbances = params[0][5], params[1][_game(x, p, params)[1], 0], params[2]
    worst, worst_j = np.inf, 0
    for j in range(disturbances.shape[0]):
        val = sign * p[1] * (u + disturbances[j, 0])
        if val < worst:
            worst, worst_j = val, j
    out[0] = disturbances[worst_j, 0]


class DoubleIntegrator(System):
    """``DoubleIntegrator(control_set=Box(-1, 1), disturbance_set=Box(0, 0), control_mode="max")``."""

    def __init__(self, control_set=None, disturbance_set=None, control_mode="max"):
        control_set = Box(-1.0, 1.0) if control_set is None else control_set
        disturbance_set = Box(0.0, 0.0) if disturbance_set is None else disturbance_set
        if control_set.ndim != 1 or disturbance_set.ndim != 1:
            raise ValueError("the double integrator has one control and one disturbance")
        sign = 1.0 if control_mode == "max" else -1.0
        bound = float(control_set.max_magnitudes[0] + disturbance_set.max_magnitudes[0])
        both_boxes = isinstance(control_set, Box) and isinstance(disturbance_set, Box)
        if both_boxes:
            head = [control_set.lo[0], control_set.hi[0], disturbance_set.lo[0], disturbance_set.hi[0], bound, sign]
            params = (np.array(head),)
            fns = dict(hamiltonian=_hamiltonian_box, optimal_control=_optimal_control_box,
                       optimal_disturbance=_optimal_disturbance_box)
        else:
            params = (np.array([0.0, 0.0, 0.0, 0.0, bound, sign]), control_set.vertices(), disturbance_set.vertices())
            fns = dict(hamiltonian=_hamiltonian_finite, optimal_control=_optimal_control_finite,
                       optimal_disturbance=_optimal_disturbance_finite)
        super().__init__(
            name="double_integrator", ndim=2, n_controls=1, n_disturbances=1, control_mode=control_mode,
            params=params,
            parameters=dict(control_set=control_set.to_dict(), disturbance_set=disturbance_set.to_dict()),
            dynamics=_dynamics, dissipation=_dissipation, **fns)


def analytic_viability_value(x, v, max_acceleration=1.0, max_disturbance=0.0, wall=1.0):
    """Infinite-horizon value ``sup_u inf_d inf_t (wall - |x(t)|)`` for symmetric sets |u| <= a, |d| <= b.

    Braking at the net rate a - b, the farthest position reached is x + v|v| / (2(a - b)), so the value
    is ``wall - max(|x|, |x + v|v| / (2(a - b))|)`` (m); the kernel is where it is >= 0.
    """
    net = max_acceleration - max_disturbance
    if net <= 0:
        raise ValueError("the control must out-brake the disturbance")
    stop = x + v * np.abs(v) / (2.0 * net)
    return wall - np.maximum(np.abs(x), np.abs(stop))
