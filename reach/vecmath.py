"""Branch-free sine and cosine for system Hamiltonians (radians in, float64 out).

numba lowers ``math.sin``/``math.cos`` to scalar libm calls (no SVML here), and a libm call in a
loop stops LLVM from vectorising it; these polynomial versions compile to plain SIMD arithmetic.
Cody-Waite reduction by pi/2 in two parts, then the minimax polynomials of fdlibm's
``__kernel_sin``/``__kernel_cos`` on [-pi/4, pi/4]. Absolute error below 1e-15 for
|x| < 1e5 (checked against numpy in the tests); for larger arguments use ``math``.
"""

import numpy as np

import numba as nb

_TWO_OVER_PI = 0.63661977236758134308
_PIO2_1 = 1.57079632673412561417e+00  # pi/2 = _PIO2_1 (33 bits, so k * _PIO2_1 is exact) + _PIO2_1T
_PIO2_1T = 6.07710050650619224932e-11
_S = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
      2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_C = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
      -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)


@nb.njit(cache=True, error_model="numpy", fastmath={"contract"}, inline="always")
def sincos(x):
    """``(sin(x), cos(x))`` without branches or library calls."""
    k = np.floor(x * _TWO_OVER_PI + 0.5)
    r = (x - k * _PIO2_1) - k * _PIO2_1T
    z = r * r
    s = r + r * z * (_S[0] + z * (_S[1] + z * (_S[2] + z * (_S[3] + z * (_S[4] + z * _S[5])))))
    c = 1.0 - 0.5 * z + z * z * (_C[0] + z * (_C[1] + z * (_C[2] + z * (_C[3] + z * (_C[4] + z * _C[5])))))
    q = k - 4.0 * np.floor(0.25 * k)  # quadrant 0..3, kept in floating point: an int() stops vectorisation
    swap = q == 1.0 or q == 3.0
    sin_x = c if swap else s
    cos_x = s if swap else c
    sin_x = -sin_x if q >= 2.0 else sin_x
    cos_x = -cos_x if (q == 1.0 or q == 2.0) else cos_x
    return sin_x, cos_x
