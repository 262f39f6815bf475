"""Upwind one-sided first derivatives: first order, ENO2, ENO3 and WENO5.

Each kernel reads a tuple of seven 1-D row views, ``rows[m][i]`` = value at node ``i + m - 3``
along the axis being differentiated (a scheme of half-width h < 3 ignores the outer rows; see
``boundary_conditions``), and writes the left (backward, ``D-``) and right (forward, ``D+``)
derivative estimates for the ``n`` points of a line, in value units per state unit (``inv_dx`` is
1 / spacing). The loops are branch-free (selects only) so LLVM vectorises them along the line.

The kernels are templates compiled per float type ``F`` (``kernel(name, dtype)``): float32 values
are differentiated in float32 (16 SIMD lanes), float64 values in float64. Constants are written
``F(c)`` and divisions by constants as multiplications, which LLVM would not do by itself.

Formulas: Osher & Fedkiw, "Level Set Methods and Dynamic Implicit Surfaces" (2003), sections 3.3
(ENO by Newton divided differences) and 3.4 (WENO5 of Jiang & Peng 2000), with the fixed
``epsilon = 1e-6`` of hj_reachability.
"""

from typing import NamedTuple

from reach.specialize import specialize

F = None  # the float type, bound per specialisation
WENO_EPS = 1e-6
_JIT = dict(error_model="numpy", fastmath={"contract"}, inline="always")


def first_order(rows, n, inv_dx, dl, dr):
    r2, r3, r4 = rows[2], rows[3], rows[4]
    for i in range(n):
        dl[i] = (r3[i] - r2[i]) * inv_dx
        dr[i] = (r4[i] - r3[i]) * inv_dx


def _smaller(a, b):
    """The argument of smaller magnitude (``a`` on ties)."""
    return a if abs(a) <= abs(b) else b


def eno2(rows, n, inv_dx, dl, dr):
    r1, r2, r3, r4, r5 = rows[1], rows[2], rows[3], rows[4], rows[5]
    half = F(0.5)
    for i in range(n):
        vm2, vm1, v0, vp1, vp2 = r1[i], r2[i], r3[i], r4[i], r5[i]
        bm1 = v0 - F(2.0) * vm1 + vm2  # undivided second differences at nodes -1, 0, +1
        b0 = vp1 - F(2.0) * v0 + vm1
        bp1 = vp2 - F(2.0) * vp1 + v0
        dl[i] = ((v0 - vm1) + half * _smaller(bm1, b0)) * inv_dx
        dr[i] = ((vp1 - v0) - half * _smaller(b0, bp1)) * inv_dx


def eno3(rows, n, inv_dx, dl, dr):
    r0, r1, r2, r3, r4, r5, r6 = rows
    half, sixth, two = F(0.5), F(1.0 / 6.0), F(2.0)
    for i in range(n):
        vm3, vm2, vm1, v0, vp1, vp2, vp3 = r0[i], r1[i], r2[i], r3[i], r4[i], r5[i], r6[i]
        bm2 = vm1 - two * vm2 + vm3  # undivided second differences at nodes -2..2
        bm1 = v0 - two * vm1 + vm2
        b0 = vp1 - two * v0 + vm1
        bp1 = vp2 - two * vp1 + v0
        bp2 = vp3 - two * vp2 + vp1
        # left: start from the half node -1/2 and widen twice towards the smoother side
        left_lo = abs(bm1) <= abs(b0)
        q2 = bm1 if left_lo else b0
        q3 = two * _smaller(bm1 - bm2, b0 - bm1) if left_lo else -_smaller(b0 - bm1, bp1 - b0)
        dl[i] = ((v0 - vm1) + half * q2 + sixth * q3) * inv_dx
        # right: start from the half node +1/2
        right_lo = abs(b0) <= abs(bp1)
        q2 = b0 if right_lo else bp1
        q3 = -_smaller(b0 - bm1, bp1 - b0) if right_lo else two * _smaller(bp1 - b0, bp2 - bp1)
        dr[i] = ((vp1 - v0) - half * q2 + sixth * q3) * inv_dx


def _weno5(a, b, c, d, e):
    """WENO5 derivative from the five first differences ``a..e`` ordered along the upwind direction."""
    two, three, four = F(2.0), F(3.0), F(4.0)
    e1, f1 = a - two * b + c, a - four * b + three * c
    e2, f2 = b - two * c + d, b - d
    e3, f3 = c - two * d + e, three * c - four * d + e
    s1 = F(13.0 / 12.0) * e1 * e1 + F(0.25) * f1 * f1 + F(WENO_EPS)  # smoothness indicators + epsilon
    s2 = F(13.0 / 12.0) * e2 * e2 + F(0.25) * f2 * f2 + F(WENO_EPS)
    s3 = F(13.0 / 12.0) * e3 * e3 + F(0.25) * f3 * f3 + F(WENO_EPS)
    w1 = F(0.1) / (s1 * s1)
    w2 = F(0.6) / (s2 * s2)
    w3 = F(0.3) / (s3 * s3)
    p1 = two * a - F(7.0) * b + F(11.0) * c  # six times the three third-order candidates
    p2 = -b + F(5.0) * c + two * d
    p3 = two * c + F(5.0) * d - e
    return F(1.0 / 6.0) * (w1 * p1 + w2 * p2 + w3 * p3) / (w1 + w2 + w3)


def weno5(rows, n, inv_dx, dl, dr):
    r0, r1, r2, r3, r4, r5, r6 = rows
    for i in range(n):
        d0 = (r1[i] - r0[i]) * inv_dx
        d1 = (r2[i] - r1[i]) * inv_dx
        d2 = (r3[i] - r2[i]) * inv_dx
        d3 = (r4[i] - r3[i]) * inv_dx
        d4 = (r5[i] - r4[i]) * inv_dx
        d5 = (r6[i] - r5[i]) * inv_dx
        dl[i] = _weno5(d0, d1, d2, d3, d4)
        dr[i] = _weno5(d5, d4, d3, d2, d1)


class Scheme(NamedTuple):
    """A derivative kernel template, its stencil half-width (nodes) and its formal order of accuracy."""
    template: object
    half_width: int
    order: int


SCHEMES = {
    "first_order": Scheme(first_order, 1, 1),
    "eno2": Scheme(eno2, 2, 2),
    "eno3": Scheme(eno3, 3, 3),
    "weno5": Scheme(weno5, 3, 5),
}


def kernel(name, dtype):
    """The compiled derivative kernel of scheme ``name`` for float type ``dtype``."""
    helpers = {helper.__name__: specialize(helper, dict(F=dtype), **_JIT) for helper in (_smaller, _weno5)}
    return specialize(SCHEMES[name].template, dict(F=dtype, **helpers), **_JIT)
