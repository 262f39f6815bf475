"""A planar rigid motion without inputs: constant translation plus rotation about a centre.

f(x) = velocity + omega * J (x - centre), J the 90-degree rotation; lengths in m, time in s,
omega in rad/s. Transporting a disk ``|x - c| - r`` gives analytic reachable sets: the backward
reachable set at t = -T is the disk carried by the flow over +T (``translate_disk``,
``rotate_disk``). With no inputs the Hamiltonian is p.f whichever player maximises.
"""

import numba as nb
import numpy as np

from reach.dynamics import System

_JIT = dict(cache=True, error_model="numpy", fastmath={"contract"}, inline="always")


@nb.njit(**_JIT)
def _velocity(x, params, k):
    vx, vy, omega, cx, cy = params[0][0], params[0][1], params[0][2], params[0][3], params[0][4]
    if k == 0:
        return vx - omega * (x[1] - cy)
    return vy + omega * (x[0] - cx)


@nb.njit(**_JIT)
def _dynamics(x, u, d, params, out):
    out[0] = _velocity(x, params, 0)
    out[1] = _velocity(x, params, 1)


@nb.njit(**_JIT)
def _hamiltonian(x, p, params):
    return p[0] * _velocity(x, params, 0) + p[1] * _velocity(x, params, 1)


@nb.njit(**_JIT)
def _no_input(x, p, params, out):
    pass


@nb.njit(**_JIT)
def _dissipation(x, params, k):
    return abs(_velocity(x, params, k))


class RigidMotion2D(System):
    """``RigidMotion2D(velocity=(0, 0), omega=0, centre=(0, 0))``: translation and/or rotation."""

    def __init__(self, velocity=(0.0, 0.0), omega=0.0, centre=(0.0, 0.0)):
        vx, vy = (float(c) for c in velocity)
        cx, cy = (float(c) for c in centre)
        super().__init__(
            name="rigid_motion_2d", ndim=2, n_controls=0, n_disturbances=0, control_mode="max",
            params=(np.array([vx, vy, float(omega), cx, cy]),),
            parameters=dict(velocity=[vx, vy], omega=float(omega), centre=[cx, cy]),
            dynamics=_dynamics, hamiltonian=_hamiltonian, optimal_control=_no_input,
            optimal_disturbance=_no_input, dissipation=_dissipation)


def translate_disk(x, y, centre, radius, velocity, horizon):
    """Value of the backward reachable set at t = -horizon of the disk under a pure translation."""
    return np.hypot(x + velocity[0] * horizon - centre[0], y + velocity[1] * horizon - centre[1]) - radius


def rotate_disk(x, y, centre, radius, omega, horizon):
    """Same for a pure rotation about the origin: the state rotated by +omega*horizon, then the disk."""
    c, s = np.cos(omega * horizon), np.sin(omega * horizon)
    return np.hypot(c * x - s * y - centre[0], s * x + c * y - centre[1]) - radius
