"""model.trig.sincos: within 1 ulp of libm's sin and cos over the skeleton's angles and beyond (docs/model.md §2)."""
import math

import numpy as np
from numba import njit

from jumpopt.model.trig import X_MAX, sincos


@njit(cache=False)
def _both(x, s, c):
    for i in range(x.size):
        s[i], c[i] = sincos(x[i])


def _ulps(a, b):
    """Distance in units in the last place between float arrays of one sign."""
    return np.abs(a.view(np.int64) - b.view(np.int64))


def test_sincos_within_one_ulp_of_libm():
    """2e5 angles in [-4, 4] rad and 1e5 in [-1e4, 1e4]: at most 1 ulp from math.sin/math.cos, most equal."""
    rng = np.random.default_rng(3)
    for lo, hi in ((-4.0, 4.0), (-1e4, 1e4)):
        x = rng.uniform(lo, hi, 200_000)
        s, c = np.empty_like(x), np.empty_like(x)
        _both(x, s, c)
        ref_s, ref_c = np.sin(x), np.cos(x)
        same_sign = (np.sign(s) == np.sign(ref_s)) & (np.sign(c) == np.sign(ref_c))
        assert same_sign.all()
        assert _ulps(s, ref_s).max() <= 1 and _ulps(c, ref_c).max() <= 1
        assert np.mean(s == ref_s) > 0.95 and np.mean(c == ref_c) > 0.95


def test_sincos_quadrants_and_edges():
    """Every quadrant boundary, signed zero, tiny angles, and libm beyond X_MAX (non-finite included)."""
    for k in range(-8, 9):
        x = k * math.pi / 2
        s, c = sincos.py_func(x)
        assert abs(s - math.sin(x)) <= 2e-16 * max(1.0, abs(x)) and abs(c - math.cos(x)) <= 2e-16 * max(1.0, abs(x))
    assert sincos.py_func(0.0) == (0.0, 1.0) and math.copysign(1.0, sincos.py_func(-0.0)[0]) == -1.0
    assert sincos.py_func(1e-300) == (1e-300, 1.0)
    x = np.array([2.5 * X_MAX, -3.7e12, np.nan])
    s, c = np.empty_like(x), np.empty_like(x)
    _both(x, s, c)
    assert np.array_equal(s[:2], np.sin(x[:2])) and np.array_equal(c[:2], np.cos(x[:2]))
    assert np.isnan(s[2]) and np.isnan(c[2])
