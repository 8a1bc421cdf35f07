"""Rate functions of the two-state Huxley-type cross-bridge model (2019 set).

Sources
-------
* Lemaire, van Soest, Wisse, Bobbert (2016) *J Exp Biol* 219:977 -- the Huxley MTC model
  (attachment source scaled by active state and force-length, quadratic detachment).
* van Soest, Casius, Lemaire (2019) *J Biomech*, Appendix A, eqs. (A2)-(A3) and Fig. A1:
  f1 = 943, g1 = 0, g2 = 3023, g3 = 1382 s^-1, smoothed "using a sine function in an
  interval of 0.1 h around the transition points".
* docs/model.md §11.4 (A.1) (units, sf = 130) and A.3
  (rate functions and the C1 cosine smoothing, ``rateFunc_v5`` form, eps = 0.05 h).

Units and conventions
---------------------
* Bond length ``x`` is in units of h (attachment range, h = 10 nm); attachment region 0 <= x <= 1.
* Rates f, g and the parameters f1, g1, g2, g3 are in s^-1.
* ``eps`` is the smoothing *half*-width in h (total blend width 2*eps around x = 0 and x = 1).
  ``eps = 0`` gives the unsmoothed step form of A.3, with the closed-interval convention
  f = f1, g = g1 on 0 <= x <= 1 (the paper's eq. A2); no division by eps happens then.

Unsmoothed (eps = 0)::

    f(x) = f1                    for 0 <= x <= 1,  0 otherwise
    g(x) = g2 (1 + x^2)          for x < 0
         = g1                    for 0 <= x <= 1
         = g3 (1 + (x - 1)^2)    for x > 1

Smoothed (eps > 0), each transition replaced by a half-cosine blend on [t - eps, t + eps]
(value and first derivative continuous), and the quadratic tails shifted by eps so that they
start with zero slope at the blend end (A.3)::

    f: 0 -> f1 on [-eps, eps]:  f1 * (1 + cos(pi (x - eps) / (2 eps))) / 2
       f1 -> 0 on [1-eps, 1+eps]: f1 * (1 + cos(pi (x - 1 + eps) / (2 eps))) / 2
    g: x < -eps:             g2 (1 + (x + eps)^2)
       [-eps, eps]:          ((g2 + g1) + (g2 - g1) cos(pi (x + eps) / (2 eps))) / 2
       [eps, 1-eps]:         g1
       [1-eps, 1+eps]:       ((g3 + g1) - (g3 - g1) cos(pi (x - 1 + eps) / (2 eps))) / 2
       x > 1+eps:            g3 (1 + (x - 1 - eps)^2)

The kernels are scalar ``numba.njit(cache=True)`` functions so simulation kernels can call them;
``rates_vec`` / ``n_iso_vec`` are numpy-array conveniences for offline use and plots.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from . import numba_cache  # noqa: F401  (before any cached @njit; docs/model.md §8)
from .jit import NO_REFCOUNT

__all__ = [
    "HuxleyRates",
    "rate_f",
    "rate_g",
    "rates",
    "rates_fused",
    "n_iso",
    "rates_vec",
    "n_iso_vec",
]


class HuxleyRates(NamedTuple):
    """Parameters of the 2019 Huxley rate functions (docs/model.md §11.4 (A.1, A.3)).

    Attributes
    ----------
    f1 : float
        Attachment rate on the attachment region 0 <= x <= 1 [s^-1]. 2019: 943.
    g1 : float
        Detachment rate inside the attachment region [s^-1]. 2019: 0.
    g2 : float
        Detachment rate scale for x < 0 (g = g2 (1 + x^2)) [s^-1]. 2019: 3023.
    g3 : float
        Detachment rate scale for x > 1 (g = g3 (1 + (x-1)^2)) [s^-1]. 2019: 1382.
    eps : float
        Half-width of the C1 cosine smoothing around x = 0 and x = 1 [h]. 0.05 (``rateFunc_v5``,
        the paper's "0.1 h interval"); 0 = unsmoothed; 0.1 = ``rateFunc_v2``.
    sf : float
        Scale factor s/(2h) [h per lceopt]: u [h/s] = sf * v [lceopt/s]. 130 (s = 2.6 um,
        h = 10 nm). The steady F-v curve depends on the rates only through rate/sf (A.1).

    Values from van Soest, Casius & Lemaire (2019) J Biomech, Appendix A / Fig. 1.
    """

    f1: float = 943.0
    g1: float = 0.0
    g2: float = 3023.0
    g3: float = 1382.0
    eps: float = 0.05
    sf: float = 130.0


@numba.njit(cache=True)
def rate_f(x, f1, eps):
    """Attachment rate f(x) [s^-1] at bond length x [h] (docs/model.md §11.4 (A.3)).

    ``eps`` [h] is the cosine-blend half-width; ``eps <= 0`` gives the step f1 on [0, 1].
    Source: van Soest, Casius & Lemaire 2019, eq. (A2); Lemaire et al. 2016.
    """
    if eps <= 0.0:
        if 0.0 <= x <= 1.0:
            return f1
        return 0.0
    if x <= -eps or x >= 1.0 + eps:
        return 0.0
    if x < eps:
        return 0.5 * f1 * (1.0 + math.cos(math.pi * (x - eps) / (2.0 * eps)))
    if x <= 1.0 - eps:
        return f1
    return 0.5 * f1 * (1.0 + math.cos(math.pi * (x - 1.0 + eps) / (2.0 * eps)))


@numba.njit(cache=True)
def rate_g(x, g1, g2, g3, eps):
    """Detachment rate g(x) [s^-1] at bond length x [h] (docs/model.md §11.4 (A.3)).

    Quadratic tails g2 (1 + x^2) (x < 0) and g3 (1 + (x-1)^2) (x > 1), g1 inside; with
    ``eps > 0`` the steps are C1 cosine blends and the tails start at -eps and 1 + eps.
    Source: van Soest, Casius & Lemaire 2019, eq. (A3); Lemaire et al. 2016.
    """
    if eps <= 0.0:
        if x < 0.0:
            return g2 * (1.0 + x * x)
        if x <= 1.0:
            return g1
        d = x - 1.0
        return g3 * (1.0 + d * d)
    if x < -eps:
        d = x + eps
        return g2 * (1.0 + d * d)
    if x < eps:
        return 0.5 * ((g2 + g1) + (g2 - g1) * math.cos(math.pi * (x + eps) / (2.0 * eps)))
    if x <= 1.0 - eps:
        return g1
    if x <= 1.0 + eps:
        return 0.5 * ((g3 + g1) - (g3 - g1) * math.cos(math.pi * (x - 1.0 + eps) / (2.0 * eps)))
    d = x - 1.0 - eps
    return g3 * (1.0 + d * d)


@numba.njit(cache=True)
def rates(x, f1, g1, g2, g3, eps):
    """(f(x), g(x)) [s^-1] at bond length x [h]; see :func:`rate_f`, :func:`rate_g` (A.3)."""
    return rate_f(x, f1, eps), rate_g(x, g1, g2, g3, eps)


@numba.njit(cache=True, forceinline=True, **NO_REFCOUNT)
def rates_fused(x, f1, g1, g2, g3, eps):
    """(f(x), g(x)) [s^-1] as :func:`rates` with one cosine per blend (A.3): on [-eps, eps] the g blend's cosine
    is minus the f blend's, on [1 - eps, 1 + eps] they are the same; equal to :func:`rates` to rounding."""
    if eps <= 0.0:
        return rate_f(x, f1, eps), rate_g(x, g1, g2, g3, eps)
    if x < -eps:
        d = x + eps
        return 0.0, g2 * (1.0 + d * d)
    if x < eps:
        c = math.cos(math.pi * (x - eps) / (2.0 * eps))
        return 0.5 * f1 * (1.0 + c), 0.5 * ((g2 + g1) - (g2 - g1) * c)
    if x <= 1.0 - eps:
        return f1, g1
    if x < 1.0 + eps:
        c = math.cos(math.pi * (x - 1.0 + eps) / (2.0 * eps))
        return 0.5 * f1 * (1.0 + c), 0.5 * ((g3 + g1) - (g3 - g1) * c)
    d = x - 1.0 - eps
    return 0.0, g3 * (1.0 + d * d)


@numba.njit(cache=True)
def n_iso(x, f1, g1, g2, g3, eps):
    """Isometric steady attached fraction f/(f+g) at x (a = 1), 0 where f = 0 (A.5, A.8)."""
    f = rate_f(x, f1, eps)
    if f <= 0.0:
        return 0.0
    return f / (f + rate_g(x, g1, g2, g3, eps))


@numba.njit(cache=True)
def _rates_arr(x, f1, g1, g2, g3, eps):
    f = np.empty(x.size)
    g = np.empty(x.size)
    for i in range(x.size):
        f[i] = rate_f(x[i], f1, eps)
        g[i] = rate_g(x[i], g1, g2, g3, eps)
    return f, g


@numba.njit(cache=True)
def _n_iso_arr(x, f1, g1, g2, g3, eps):
    out = np.empty(x.size)
    for i in range(x.size):
        out[i] = n_iso(x[i], f1, g1, g2, g3, eps)
    return out


def rates_vec(x, p: HuxleyRates = HuxleyRates()):
    """Vectorised (f, g) [s^-1] for an array of bond lengths x [h]; returns arrays of x's shape."""
    xa = np.asarray(x, dtype=np.float64)
    f, g = _rates_arr(xa.ravel(), float(p.f1), float(p.g1), float(p.g2), float(p.g3), float(p.eps))
    return f.reshape(xa.shape), g.reshape(xa.shape)


def n_iso_vec(x, p: HuxleyRates = HuxleyRates()):
    """Vectorised isometric distribution f/(f+g) (0 where f = 0) for an array x [h]."""
    xa = np.asarray(x, dtype=np.float64)
    out = _n_iso_arr(xa.ravel(), float(p.f1), float(p.g1), float(p.g2), float(p.g3), float(p.eps))
    return out.reshape(xa.shape)


# --------------------------------------------------------------------------------------------
# bins, force and velocity of the distribution (docs/model.md §11 (A.2, A.5, A.6))


@numba.njit(cache=True)
def bin_rate(n, x, a, f1, g1, g2, g3, eps):
    """dn/dt = a f(x) - (f(x) + g(x)) n of one bin moving with the filaments, and g(x) (A.2)."""
    f = rate_f(x, f1, eps)
    g = rate_g(x, g1, g2, g3, eps)
    return a * f - (f + g) * n, g


def bin_grid(lcerel0, lcerel_min, lcerel_max, sf, dx, eps, margin=1.0):
    """Offsets x0 (h) of bins covering every x that the attachment region can reach for lcerel in (min, max) (A.9).

    A bin at offset x0 sits at x = x0 + sf (lcerel - lcerel0); the grid is aligned to multiples of dx
    and extended by `margin` h on both sides.
    """
    lo = -eps - sf * (lcerel_max - lcerel0) - margin
    hi = 1.0 + eps + sf * (lcerel0 - lcerel_min) + margin
    i0 = int(np.floor(lo / dx))
    i1 = int(np.ceil(hi / dx))
    return np.arange(i0, i1 + 1) * dx


def force_normaliser(x0, f1, g1, g2, g3, eps):
    """sum_i x0_i n_iso(x0_i): with k_f = Fmax / this, F_CE = q f_L Fmax exactly at isometric rest (A.5)."""
    return float(np.sum(x0 * n_iso_vec(x0, HuxleyRates(f1, g1, g2, g3, eps))))
