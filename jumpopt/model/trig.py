"""sin and cos of one angle together, for the skeleton's rhs (docs/model.md §2).

libm's sin and cos are about a third of a Hill rhs (30 ns for the pair, eight calls per rhs). `sincos`
reduces x to r = x - k pi/2 (|r| <= pi/4, Cody & Waite's two-part pi/2 with a tail term) and evaluates
the minimax polynomials of fdlibm's kernels (k_sin.c, k_cos.c; Sun Microsystems 1993: their coefficients
and error-compensated forms), then picks the quadrant: within 1 ulp of the exact values, equal to glibc's
for most arguments, at about a quarter of the cost. |x| >= 1e5 and non-finite x go to libm.
"""
from __future__ import annotations

import math

import numba

from . import numba_cache  # noqa: F401  (before any cached @njit; docs/model.md §8)
from .jit import NO_REFCOUNT

TWO_OVER_PI = 6.36619772367581382433e-01
PIO2_HI = 1.57079632673412561417e+00        # the first 33 bits of pi/2: k * PIO2_HI is exact for |k| < 2^20
PIO2_LO = 6.07710050650619224932e-11        # pi/2 - PIO2_HI
S1, S2, S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
S4, S5, S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
C1, C2, C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
C4, C5, C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11
X_MAX = 1e5                                 # beyond: libm (the two-part reduction loses bits)


@numba.njit(cache=True, forceinline=True, **NO_REFCOUNT)
def kernel_sin(r, t):
    """sin(r + t) for |r| <= pi/4, t the tail of r (fdlibm's k_sin form)."""
    z = r * r
    v = z * r
    p = S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))
    return r - ((z * (0.5 * t - v * p) - t) - v * S1)


@numba.njit(cache=True, forceinline=True, **NO_REFCOUNT)
def kernel_cos(r, t):
    """cos(r + t) for |r| <= pi/4, t the tail of r (fdlibm's k_cos form)."""
    z = r * r
    p = z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))))
    hz = 0.5 * z
    w = 1.0 - hz
    return w + (((1.0 - w) - hz) + (z * p - r * t))


@numba.njit(cache=True, forceinline=True, **NO_REFCOUNT)
def sincos(x):
    """(sin x, cos x) for x in rad, within 1 ulp (module docstring; docs/model.md §2)."""
    if not abs(x) < X_MAX:
        return math.sin(x), math.cos(x)
    k = math.floor(x * TWO_OVER_PI + 0.5)
    hi = x - k * PIO2_HI
    lo = k * PIO2_LO
    r = hi - lo
    t = (hi - r) - lo
    s, c = kernel_sin(r, t), kernel_cos(r, t)
    q = int(k) & 3
    if q == 0:
        return s, c
    if q == 1:
        return c, -s
    if q == 2:
        return -s, -c
    return -c, s
