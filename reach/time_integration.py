"""TVD Runge-Kutta time stepping of orders 1, 2 and 3 (Shu & Osher, J. Comput. Phys. 77, 1988).

In Shu-Osher form every stage is ``v_k = a_k u + b_k v_{k-1} + c_k dt L(v_{k-1})`` with
``v_0 = u``, which is exactly what the fused stage kernel computes, so a step needs the value
array plus one buffer per stage beyond the first (stage 1 writes L(u) into a buffer and an axpy
turns it into ``u + dt L(u)``, because dt comes from the CFL bound of that same pass). Buffers:
order 1 uses ``u`` and one scratch array, orders 2 and 3 two and three arrays in all.
"""

import numba as nb

TVD_RK = {
    "tvd_rk1": ((0.0, 1.0, 1.0),),
    "tvd_rk2": ((0.0, 1.0, 1.0), (0.5, 0.5, 0.5)),
    "tvd_rk3": ((0.0, 1.0, 1.0), (0.75, 0.25, 0.25), (1.0 / 3.0, 2.0 / 3.0, 2.0 / 3.0)),
}


@nb.njit(cache=True, error_model="numpy")
def _axpy(x, a, y, out):
    """out = x + a * y (flat arrays); sequential: memory-bound, and a parallel region costs more."""
    for i in range(x.size):
        out[i] = x[i] + a * y[i]


def step(stage, u, scratch, stages, cfl, max_dt):
    """Advance the flat value array ``u`` in place by one TVD-RK step; returns dt (time units).

    ``stage(v, u0, out, a, b, c)`` is the bound stage kernel (returns the CFL bound),
    ``scratch`` holds ``max(1, len(stages) - 1)`` flat buffers, ``max_dt`` caps the step.
    """
    first = scratch[0]
    bound = stage(u, u, first, 0.0, 0.0, 1.0)
    dt = min(cfl / bound, max_dt) if bound > 0 else max_dt
    if len(stages) == 1:
        _axpy(u, dt, first, u)
        return dt
    _axpy(u, dt, first, first)
    previous = first
    for k, (a, b, c) in enumerate(stages[1:], start=1):
        out = u if k == len(stages) - 1 else scratch[k]
        stage(previous, u, out, a, b, c * dt)
        previous = out
    return dt
