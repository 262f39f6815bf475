"""Upwind one-sided first derivatives: first order, ENO2, ENO3 and WENO5.

Each kernel reads stencil rows ``rows[m, i]`` = value at node ``i + m - h`` along the axis being
differentiated (``h`` = the scheme's half-width; see ``boundary_conditions.gather_rows``) and writes
the left (backward, ``D-``) and right (forward, ``D+``) derivative estimates for the ``n`` points of
a line. Units: value units per state unit (``inv_dx`` is 1 / spacing). The loops are branch-free
(selects only) so LLVM vectorises them across the line.

Formulas: Osher & Fedkiw, "Level Set Methods and Dynamic Implicit Surfaces" (2003), sections 3.3
(ENO, Newton divided differences) and 3.4 (WENO5 of Jiang & Peng 2000), with the fixed
``epsilon = 1e-6`` of hj_reachability. WENO5 normalises its three weights with one division.
"""

from typing import NamedTuple

import numba as nb

_JIT = dict(cache=True, error_model="numpy", fastmath={"contract"}, inline="always")
WENO_EPS = 1e-6


@nb.njit(**_JIT)
def first_order(rows, n, inv_dx, dl, dr):
    for i in range(n):
        dl[i] = (rows[1, i] - rows[0, i]) * inv_dx
        dr[i] = (rows[2, i] - rows[1, i]) * inv_dx


@nb.njit(**_JIT)
def _smaller(a, b):
    """The argument of smaller magnitude (``a`` on ties)."""
    return a if abs(a) <= abs(b) else b


@nb.njit(**_JIT)
def eno2(rows, n, inv_dx, dl, dr):
    for i in range(n):
        vm2, vm1, v0, vp1, vp2 = rows[0, i], rows[1, i], rows[2, i], rows[3, i], rows[4, i]
        bm1 = v0 - 2.0 * vm1 + vm2  # undivided second differences at nodes -1, 0, +1
        b0 = vp1 - 2.0 * v0 + vm1
        bp1 = vp2 - 2.0 * vp1 + v0
        dl[i] = ((v0 - vm1) + 0.5 * _smaller(bm1, b0)) * inv_dx
        dr[i] = ((vp1 - v0) - 0.5 * _smaller(b0, bp1)) * inv_dx


@nb.njit(**_JIT)
def eno3(rows, n, inv_dx, dl, dr):
    for i in range(n):
        vm3, vm2, vm1, v0 = rows[0, i], rows[1, i], rows[2, i], rows[3, i]
        vp1, vp2, vp3 = rows[4, i], rows[5, i], rows[6, i]
        # undivided second differences b_k at nodes k = -2..2 and their differences c
        bm2 = vm1 - 2.0 * vm2 + vm3
        bm1 = v0 - 2.0 * vm1 + vm2
        b0 = vp1 - 2.0 * v0 + vm1
        bp1 = vp2 - 2.0 * vp1 + v0
        bp2 = vp3 - 2.0 * vp2 + vp1
        # left: start at the half node -1/2, widen towards the smoother side twice
        left_lo = abs(bm1) <= abs(b0)
        q2 = bm1 if left_lo else b0
        q3 = (_smaller(bm1 - bm2, b0 - bm1) / 3.0) if left_lo else (-_smaller(b0 - bm1, bp1 - b0) / 6.0)
        dl[i] = ((v0 - vm1) + 0.5 * q2 + q3) * inv_dx
        # right: start at the half node +1/2
        right_lo = abs(b0) <= abs(bp1)
        q2 = b0 if right_lo else bp1
        q3 = (-_smaller(b0 - bm1, bp1 - b0) / 6.0) if right_lo else (_smaller(bp1 - b0, bp2 - bp1) / 3.0)
        dr[i] = ((vp1 - v0) - 0.5 * q2 + q3) * inv_dx


@nb.njit(**_JIT)
def _weno5(a, b, c, d, e):
    """WENO5 derivative from the five first differences ``a..e`` ordered along the upwind direction."""
    s1 = 13.0 / 12.0 * (a - 2.0 * b + c) ** 2 + 0.25 * (a - 4.0 * b + 3.0 * c) ** 2
    s2 = 13.0 / 12.0 * (b - 2.0 * c + d) ** 2 + 0.25 * (b - d) ** 2
    s3 = 13.0 / 12.0 * (c - 2.0 * d + e) ** 2 + 0.25 * (3.0 * c - 4.0 * d + e) ** 2
    q1 = (s1 + WENO_EPS) ** 2
    q2 = (s2 + WENO_EPS) ** 2
    q3 = (s3 + WENO_EPS) ** 2
    # weights 0.1/q1, 0.6/q2, 0.3/q3 over their sum, multiplied through by q1*q2*q3
    w1 = 0.1 * q2 * q3
    w2 = 0.6 * q1 * q3
    w3 = 0.3 * q1 * q2
    p1 = a / 3.0 - 7.0 / 6.0 * b + 11.0 / 6.0 * c
    p2 = -b / 6.0 + 5.0 / 6.0 * c + d / 3.0
    p3 = c / 3.0 + 5.0 / 6.0 * d - e / 6.0
    return (w1 * p1 + w2 * p2 + w3 * p3) / (w1 + w2 + w3)


@nb.njit(**_JIT)
def weno5(rows, n, inv_dx, dl, dr):
    for i in range(n):
        d0 = (rows[1, i] - rows[0, i]) * inv_dx
        d1 = (rows[2, i] - rows[1, i]) * inv_dx
        d2 = (rows[3, i] - rows[2, i]) * inv_dx
        d3 = (rows[4, i] - rows[3, i]) * inv_dx
        d4 = (rows[5, i] - rows[4, i]) * inv_dx
        d5 = (rows[6, i] - rows[5, i]) * inv_dx
        dl[i] = _weno5(d0, d1, d2, d3, d4)
        dr[i] = _weno5(d5, d4, d3, d2, d1)


class Scheme(NamedTuple):
    """A derivative kernel, its stencil half-width (nodes) and its formal order of accuracy."""
    kernel: object
    half_width: int
    order: int


SCHEMES = {
    "first_order": Scheme(first_order, 1, 1),
    "eno2": Scheme(eno2, 2, 2),
    "eno3": Scheme(eno3, 3, 3),
    "weno5": Scheme(weno5, 3, 5),
}
