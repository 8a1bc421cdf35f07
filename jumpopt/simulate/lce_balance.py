"""Force balance of the CE length for the cross-bridge CEs whose lce is algebraic (docs/model.md §11.2, §14.3).

F_SE(L_MTC - lce) = A + B lce + F_PE(lce), solved in closed form or by safeguarded Newton; and the denormal flush
of the bin updates. A module of its own, without kernels, so that ce_biophysical imports them without compiling
ce_huxley_fast's rhs and advance (compiled at import for their signatures).
"""
import math

from numba import njit

from ..model import numba_cache  # noqa: F401  (before any cached @njit; docs/model.md §8)
from ..model.tendon import spring_force, spring_stiffness
from .layout import NO_REFCOUNT


@njit(cache=True, **NO_REFCOUNT)
def balance_residual(lce, lmtc, A, B, lse0, kse, lpe0, kpe):
    """F_SE(lmtc - lce) - (A + B lce) - F_PE(lce) (N) and its derivative in lce (N/m)."""
    g = spring_force(lmtc - lce, lse0, kse) - (A + B * lce) - spring_force(lce, lpe0, kpe)
    dg = -spring_stiffness(lmtc - lce, lse0, kse) - B - spring_stiffness(lce, lpe0, kpe)
    return g, dg


@njit(cache=True, **NO_REFCOUNT)
def positive_root(a, b, c):
    """The root u >= 0 of a u^2 + b u - c = 0 for a >= 0, b > 0 or a > 0, c >= 0, in the cancellation-free form."""
    return 2.0 * c / (b + math.sqrt(b * b + 4.0 * a * c))


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def solve_lce_closed(lmtc, A, B, lse0, kse, lpe0, kpe, guess, lse_prev):
    """CE length (m) with F_SE = F_CE + F_PE, F_CE = A + B lce (A.7), in closed form (D.4).

    The residual g = F_SE(lmtc - lce) - A - B lce - F_PE(lce) is piecewise quadratic and decreasing, with
    breaks at L = lmtc - lse0 (SEE slack above) and lpe0 (PEE taut above): the sign of g at the breaks
    picks the piece, whose root is the stable quadratic formula. Both springs taut (lpe0 < lce < L), B <= 0
    or kse = 0 go to the bracketed Newton solve solve_lce, which also holds the force-free rule.
    """
    L = lmtc - lse0
    if B <= 0.0 or kse <= 0.0:
        return solve_lce(lmtc, A, B, lse0, kse, lpe0, kpe, guess, lse_prev)
    b1, b2 = min(L, lpe0), max(L, lpe0)
    g1, _ = balance_residual(b1, lmtc, A, B, lse0, kse, lpe0, kpe)
    if g1 <= 0.0:                                 # SEE taut, PEE slack: kse u^2 + B u = A + B L, u = L - lce
        return L - positive_root(kse, B, A + B * L)
    g2, _ = balance_residual(b2, lmtc, A, B, lse0, kse, lpe0, kpe)
    if g2 >= 0.0:                                 # SEE slack, PEE taut (or kpe = 0): kpe v^2 + B v = -(A + B lpe0)
        return lpe0 + positive_root(kpe, B, -(A + B * lpe0))
    if L <= lpe0:                                 # both slack: A + B lce = 0
        return -A / B
    return solve_lce(lmtc, A, B, lse0, kse, lpe0, kpe, guess, lse_prev)


@njit(cache=True, **NO_REFCOUNT)
def solve_lce(lmtc, A, B, lse0, kse, lpe0, kpe, guess, lse_prev):
    """CE length (m) with F_SE = F_CE + F_PE by bracketing and safeguarded Newton; force-free: keep lse_prev."""
    g, dg = balance_residual(guess, lmtc, A, B, lse0, kse, lpe0, kpe)
    if g == 0.0:
        return guess
    step = 1e-4 * max(abs(guess), 1e-3)
    lo, hi = guess, guess
    found = False
    for _ in range(80):                      # bracket the single root of the decreasing g
        if g > 0.0:
            hi = hi + step
            gh, _ = balance_residual(hi, lmtc, A, B, lse0, kse, lpe0, kpe)
            if gh <= 0.0:
                lo = hi - step
                found = True
                break
        else:
            lo = lo - step
            gl, _ = balance_residual(lo, lmtc, A, B, lse0, kse, lpe0, kpe)
            if gl >= 0.0:
                hi = lo + step
                found = True
                break
        step *= 2.0
    if not found:
        return lmtc - lse_prev
    x = min(max(guess, lo), hi)
    for _ in range(100):
        g, dg = balance_residual(x, lmtc, A, B, lse0, kse, lpe0, kpe)
        if g > 0.0:
            lo = x
        else:
            hi = x
        if dg < 0.0:
            xn = x - g / dg
        else:
            xn = 0.5 * (lo + hi)
        if not (lo < xn < hi):
            xn = 0.5 * (lo + hi)
        if abs(xn - x) <= 1e-15 * max(abs(x), 1e-3) or hi - lo <= 1e-15 * max(abs(x), 1e-3):
            return xn
        x = xn
    if hi - lo > 1e-9 * max(abs(x), 1e-3):      # both springs slack and no bridges: force-free
        return lmtc - lse_prev
    return x


@njit(cache=True, **NO_REFCOUNT)
def flush(v):
    """Denormal-size values to 0 (they slow every flop ~100x)."""
    return v if abs(v) > 1e-200 else 0.0
