"""Activation dynamics: STIM -> gamma (Ca2+) -> active state q (docs/model.md §5).

Two forms: Lemaire et al. (2016, JEB 219:977; Curtin-inspired, used by van Soest et al. 2019),
docs/model.md §5, with normalised gamma in [0, 1]; and Hatze (1977) as in van Soest & Bobbert (1993),
docs/model.md §5, with gamma in mol/l and a length-dependent Ca sensitivity.
"""
import math

from numba import njit

from . import numba_cache  # noqa: F401  (before any cached @njit; docs/model.md §8)


@njit(cache=True)
def lemaire_dgamma(stim, gamma, tau_act, tau_deact):
    """dgamma/dt = (STIM - gamma)/tau (1/s), tau_act when rising, tau_deact when falling, docs/model.md §5."""
    tau = tau_act if stim >= gamma else tau_deact
    return (stim - gamma) / tau


@njit(cache=True)
def lemaire_q(gamma, k, n, q_min):
    """q = max(q_min, (1 + k^n) gamma^n / (gamma^n + k^n)), docs/model.md §5."""
    g = max(gamma, 0.0)
    gn = g * g if n == 2.0 else g ** n
    kn = k * k if n == 2.0 else k ** n
    return max(q_min, (1.0 + kn) * gn / (gn + kn))


def lemaire_gamma_from_q(q, k, n):
    """Steady-state inverse: gamma = k (q / (1 + k^n - q))^(1/n), docs/model.md §5."""
    return k * (q / (1.0 + k ** n - q)) ** (1.0 / n)


@njit(cache=True)
def hatze_dgamma(stim, gamma, rm, c):
    """dgamma/dt = rm (c STIM - gamma) (mol/l/s), docs/model.md §5."""
    return rm * (c * stim - gamma)


@njit(cache=True)
def hatze_rho(lcerel, getal, rldak, ints):
    """Ca sensitivity rho = getal (rldak^ints - 1)/((rldak/lcerel)^ints - 1) (l/mol), docs/model.md §5."""
    return getal * (rldak ** ints - 1.0) / ((rldak / lcerel) ** ints - 1.0)


@njit(cache=True)
def hatze_q(gamma, rho, q0, exphat):
    """q = (q0 + (rho gamma)^nu)/(1 + (rho gamma)^nu), docs/model.md §5."""
    rg = max(rho * gamma, 0.0) ** exphat
    return (q0 + rg) / (1.0 + rg)


def hatze_gamma_from_q(q, rho, q0, exphat):
    """Steady-state inverse: gamma = ((q - q0)/(1 - q))^(1/nu) / rho (mol/l), docs/model.md §5."""
    return math.pow((q - q0) / (1.0 - q), 1.0 / exphat) / rho


@njit(cache=True)
def stim_at(t, switch_time, stim0):
    """Bang-bang STIM: stim0 for t <= T, 1 for t > T (docs/model.md §6)."""
    return 1.0 if t > switch_time else stim0
