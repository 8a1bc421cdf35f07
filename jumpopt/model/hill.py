"""Hill-type contractile element: force-length and force-velocity (docs/model.md §4).

Sources: van Soest & Bobbert (1993) appendix (parabolic f_L, F-v with vfact, eccentric hyperbola
and linear tail); Lemaire et al. (2016) quartic f_L; van Soest, Casius & Lemaire (2019, §2.3) for
the 2019 form (no length or active-state dependence of v_max). lcerel = lce/lce_opt; vcerel in
lce_opt/s (negative = shortening); forces relative to Fmax.
"""
import math

from numba import njit

from . import numba_cache  # noqa: F401  (before any cached @njit; docs/model.md §8)

FL_QUARTIC = 0
FL_PARABOLIC = 1
FV_2019 = 0
FV_1993 = 1


@njit(cache=True)
def force_length(lcerel, width, form, floor):
    """f_L = max(1 - ((l - 1)/w)^p, floor), p = 4 (quartic, Lemaire 2016) or 2 (parabolic, 1993); docs/model.md §4."""
    z = (lcerel - 1.0) / width
    fl = 1.0 - z ** 4 if form == FL_QUARTIC else 1.0 - z * z
    return max(fl, floor)


@njit(cache=True)
def hill_velocity(fcerel, q, fl, lcerel, arel, brel, slopfac, fasympt, sloplin, form):
    """CE velocity vcerel (lce_opt/s) from relative CE force, q and f_L, docs/model.md §4 (forms 1993 and 2019).

    x = fcerel/q is compared with f_L. 1993: vfact = min(1, q/0.3), a' = arel (l <= 1) or arel f_L;
    2019: vfact = 1, a' = arel f_L everywhere, so the curve depends on x/f_L only.
    Concentric (x <= f_L): v = vfact brel (x - f_L)/(x + a'). Eccentric: hyperbola
    v = p1/(x + p2) + p3 up to x*, then the linear tail of slope vfact sloplin tangent at x*.
    """
    x = max(fcerel, 0.0) / q
    if form == FV_1993:
        vfact = min(1.0, q / 0.3)
        ap = arel if lcerel <= 1.0 else arel * fl
    else:
        vfact = 1.0
        ap = arel * fl
    if x <= fl:
        return vfact * brel * (x - fl) / (x + ap)
    p2 = -fasympt * fl
    p1 = -vfact * brel * (fl + p2) ** 2 / (slopfac * (fl + ap))
    p3 = -p1 / (fl + p2)
    xstar = -math.sqrt(-p1 / (vfact * sloplin)) - p2
    if x <= xstar:
        return p1 / (x + p2) + p3
    return vfact * sloplin * (x + p2) + p3 + 2.0 * math.sqrt(-p1 * vfact * sloplin)
