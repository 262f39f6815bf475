"""Air3D: the relative dynamics of two identical Dubins vehicles, an evader and a pursuer.

Mitchell, Bayen and Tomlin, "A time-dependent Hamilton-Jacobi formulation of reachable sets for
continuous dynamic games", IEEE TAC 50(7), 2005. The state is the pursuer's position (x, y) and
relative heading psi in the evader's frame (lengths in m, time in s, angles in rad):

    dx/dt = -v_a + v_b cos(psi) + u y
    dy/dt =        v_b sin(psi) - u x
    dpsi/dt = d - u

with the evader's turn rate |u| <= w_a (the control) and the pursuer's |d| <= w_b (the
disturbance). Defaults are those of hj_reachability and helperOC: speeds 5, turn rates 1, and a
capture radius of 5 for the target ``hypot(x, y) - 5``. The evader maximises (it wants to stay out
of the capture set), so ``formulation="brt"`` gives the capture tube {V <= 0}.
"""

import numba as nb
import numpy as np

from reach.dynamics import System
from reach.vecmath import sincos

_JIT = dict(cache=True, error_model="numpy", fastmath={"contract"}, inline="always")


@nb.njit(**_JIT)
def _dynamics(x, u, d, params, out):
    va, vb = params[0][0], params[0][1]
    s, c = sincos(x[2])
    out[0] = -va + vb * c + u[0] * x[1]
    out[1] = vb * s - u[0] * x[0]
    out[2] = d[0] - u[0]


@nb.njit(**_JIT)
def _hamiltonian(x, p, params):
    va, vb, wa, wb, sign = params[0][0], params[0][1], params[0][2], params[0][3], params[0][4]
    s, c = sincos(x[2])
    turn = p[0] * x[1] - p[1] * x[0] - p[2]  # coefficient of u in p.f
    return p[0] * (-va + vb * c) + p[1] * (vb * s) + sign * (wa * abs(turn) - wb * abs(p[2]))


@nb.njit(**_JIT)
def _optimal_control(x, p, params, out):
    wa, sign = params[0][2], params[0][4]
    turn = p[0] * x[1] - p[1] * x[0] - p[2]
    out[0] = sign * wa * np.sign(turn)


@nb.njit(**_JIT)
def _optimal_disturbance(x, p, params, out):
    wb, sign = params[0][3], params[0][4]
    out[0] = -sign * wb * np.sign(p[2])


@nb.njit(**_JIT)
def _dissipation(x, params, k):
    va, vb, wa, wb = params[0][0], params[0][1], params[0][2], params[0][3]
    s, c = sincos(x[2])
    if k == 0:
        return abs(-va + vb * c) + wa * abs(x[1])
    if k == 1:
        return abs(vb * s) + wa * abs(x[0])
    return wa + wb


class Air3D(System):
    """``Air3D(evader_speed=5, pursuer_speed=5, evader_turn_rate=1, pursuer_turn_rate=1, control_mode="max")``."""

    def __init__(self, evader_speed=5.0, pursuer_speed=5.0, evader_turn_rate=1.0, pursuer_turn_rate=1.0,
                 control_mode="max"):
        sign = 1.0 if control_mode == "max" else -1.0
        super().__init__(
            name="air3d", ndim=3, n_controls=1, n_disturbances=1, control_mode=control_mode,
            params=(np.array([evader_speed, pursuer_speed, evader_turn_rate, pursuer_turn_rate, sign]),),
            parameters=dict(evader_speed=float(evader_speed), pursuer_speed=float(pursuer_speed),
                            evader_turn_rate=float(evader_turn_rate), pursuer_turn_rate=float(pursuer_turn_rate)),
            dynamics=_dynamics, hamiltonian=_hamiltonian, optimal_control=_optimal_control,
            optimal_disturbance=_optimal_disturbance, dissipation=_dissipation)
