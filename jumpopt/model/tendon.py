"""Series and parallel elastic elements: quadratic springs above slack (docs/model.md §4).

Source: van Soest & Bobbert (1993); k_SE = Fmax/(0.04 L_SE0)^2, k_PE = 0.5 Fmax/((1 + w - 1.4) lce_opt)^2.
Lengths in m, forces in N, stiffness coefficients in N/m^2.
"""
from numba import njit

from . import numba_cache  # noqa: F401  (before any cached @njit; docs/model.md §8)


@njit(cache=True)
def spring_force(length, slack, k):
    """F = k (length - slack)^2 above slack, else 0 (N)."""
    ext = length - slack
    return k * ext * ext if ext > 0.0 else 0.0


@njit(cache=True)
def spring_stiffness(length, slack, k):
    """dF/dlength = 2 k (length - slack) above slack, else 0 (N/m)."""
    ext = length - slack
    return 2.0 * k * ext if ext > 0.0 else 0.0


def see_coefficient(fmax, slack, strain_at_fmax):
    """k_SE (N/m^2) such that F_SE = Fmax at strain_at_fmax."""
    return fmax / (strain_at_fmax * slack) ** 2


def pee_coefficient(fmax, lce_opt, width, slack_rel, force_at_width):
    """k_PE (N/m^2) such that F_PE = force_at_width Fmax at lcerel = 1 + width."""
    return force_at_width * fmax / ((1.0 + width - slack_rel) * lce_opt) ** 2
