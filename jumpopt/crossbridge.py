"""Offline cross-bridge tools: steady Huxley force-velocity and fitting the rates to a Hill curve.

Everything here is for the two-state Huxley-type model of Lemaire et al. (2016, J Exp Biol
219:977) with the 2019 rate set of van Soest, Casius & Lemaire (2019, J Biomech, Appendix A);
docs/model.md §11.4, §11 (A.1, A.3, A.5, A.10, A.11) and docs/model.md §4
(the Hill target). Description of the method and measured numbers: docs/model.md §11.4.

Conventions: x in units of h; u [h/s] = sf * v with v in lceopt/s; u > 0 (v > 0) is lengthening,
v < 0 shortening. Forces are relative, F/F0, with F0 the isometric force at a = 1.

Steady state at constant u (A.10)
---------------------------------
``u dn/dx = a f(x) - k(x) n``, k = f + g, integrated in the direction of motion from the upstream
edge of the attachment support (n = 0 there) until n is negligible far downstream. The x axis is cut
into cells [j dx, (j+1) dx] (nodes at integer multiples of dx, so x = 0 and, if 1/dx and eps/dx are
integers, x = 1 and the blend ends are nodes). In each cell f and k are frozen at the cell midpoint
and the linear ODE is solved exactly in the travel coordinate s (0 <= s <= dx, U = |u|)::

    n(s) = n_inf + (n_j - n_inf) exp(-k s / U),   n_inf = a f / k,
    n_{j+1} = n(dx).

Quadrature convention (the same for the moving and the isometric distribution): the force moment
is the exact integral of x n(s) over every cell of that piecewise-exponential solution,

    int_cell x n ds = n_inf x_mid dx + (n_j - n_inf) (x_j E0 + sign(u) E1),
    E0 = int_0^dx e^{-k s/U} ds,  E1 = int_0^dx s e^{-k s/U} ds,

and the isometric normaliser is its U -> 0 limit on the same cells, sum_cells x_mid (f/k)_mid dx
(midpoint rule with the same frozen rates). Hence F(v) -> a continuously as v -> 0, and v = 0 returns
exactly a.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numba
import numpy as np

from jumpopt.model.huxley import HuxleyRates, bin_rate as _bin_rate, rate_f, rate_g

from .model import numba_cache  # noqa: F401  (before any cached @njit; docs/model.md §8)

__all__ = [
    "steady_fv",
    "steady_distribution",
    "iso_moment",
    "hill_fv_target",
    "fit_rates",
    "FitResult",
    "plot_fv",
    "DEFAULT_STARTS",
]

# Stop marching once past the support and n <= _NTOL * a. n decays at least as fast as
# exp(-g s / U) there, so the neglected tail of int x n is ~ _NTOL * (|x| + U/g) * U/g.
_NTOL = 1e-15
# Hard cap on the marched distance [h] (reached only if a tail rate is ~0).
_MAX_SPAN = 400.0


# --------------------------------------------------------------------------------------------
# numba kernels
# --------------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _phi(z):
    """phi1 = (1 - e^-z)/z and phi2 = (1 - e^-z (1 + z))/z^2, stable for small z >= 0."""
    if z < 1e-3:
        phi1 = 1.0 - z / 2.0 + z * z / 6.0 - z * z * z / 24.0
        phi2 = 0.5 - z / 3.0 + z * z / 8.0 - z * z * z / 30.0
    else:
        em = math.exp(-z)
        phi1 = -math.expm1(-z) / z
        phi2 = (1.0 - em * (1.0 + z)) / (z * z)
    return phi1, phi2


@numba.njit(cache=True)
def _start_node(u, eps, dx):
    """Upstream node index and marching direction (A.10)."""
    e = eps if eps > 0.0 else 0.0
    if u < 0.0:
        return int(math.ceil((1.0 + e) / dx - 1e-9)), -1
    return int(math.floor(-e / dx + 1e-9)), 1


@numba.njit(cache=True)
def _cell(n, xa, dirn, U, dx, f1, g1, g2, g3, eps):
    """Advance n over one cell starting at node xa in direction dirn; return (n_next, moment)."""
    xm = xa + 0.5 * dirn * dx
    f = rate_f(xm, f1, eps)
    k = f + rate_g(xm, g1, g2, g3, eps)
    ninf = f / k if k > 0.0 else 0.0
    z = k * dx / U
    phi1, phi2 = _phi(z)
    c = n - ninf
    mom = ninf * xm * dx + c * (xa * dx * phi1 + dirn * dx * dx * phi2)
    return ninf + c * math.exp(-z), mom


@numba.njit(cache=True)
def _moment(u, f1, g1, g2, g3, eps, dx):
    """int x n dx of the steady distribution at constant u != 0, a = 1 (cell-exact quadrature)."""
    U = abs(u)
    j, dirn = _start_node(u, eps, dx)
    e = eps if eps > 0.0 else 0.0
    x_end = -e if dirn < 0 else 1.0 + e  # downstream end of the support (f = 0 beyond)
    max_steps = int(_MAX_SPAN / dx)
    n = 0.0
    total = 0.0
    for _ in range(max_steps):
        xa = j * dx
        n, mom = _cell(n, xa, dirn, U, dx, f1, g1, g2, g3, eps)
        total += mom
        j += dirn
        xb = j * dx
        past = xb <= x_end + 1e-12 if dirn < 0 else xb >= x_end - 1e-12
        if past and n <= _NTOL:
            break
    return total


@numba.njit(cache=True)
def _distribution(u, f1, g1, g2, g3, eps, dx):
    """Nodes x (in marching order) and n at the nodes, a = 1; same stepping as _moment."""
    U = abs(u)
    j, dirn = _start_node(u, eps, dx)
    e = eps if eps > 0.0 else 0.0
    x_end = -e if dirn < 0 else 1.0 + e
    max_steps = int(_MAX_SPAN / dx)
    xs = np.empty(max_steps + 1)
    ns = np.empty(max_steps + 1)
    xs[0] = j * dx
    ns[0] = 0.0
    n = 0.0
    m = 1
    for _ in range(max_steps):
        xa = j * dx
        n, mom = _cell(n, xa, dirn, U, dx, f1, g1, g2, g3, eps)
        j += dirn
        xb = j * dx
        xs[m] = xb
        ns[m] = n
        m += 1
        past = xb <= x_end + 1e-12 if dirn < 0 else xb >= x_end - 1e-12
        if past and n <= _NTOL:
            break
    return xs[:m], ns[:m]


@numba.njit(cache=True)
def _iso_moment(f1, g1, g2, g3, eps, dx):
    """sum over the support cells of x_mid * (f/k)_mid * dx: the U -> 0 limit of _moment."""
    e = eps if eps > 0.0 else 0.0
    j0 = int(math.floor(-e / dx + 1e-9))
    j1 = int(math.ceil((1.0 + e) / dx - 1e-9))
    total = 0.0
    for j in range(j0, j1):
        xm = (j + 0.5) * dx
        f = rate_f(xm, f1, eps)
        if f > 0.0:
            total += xm * f / (f + rate_g(xm, g1, g2, g3, eps)) * dx
    return total


@numba.njit(cache=True)
def _fv_many(v, f1, g1, g2, g3, eps, sf, dx):
    """F/F0 (a = 1) for an array of v [lceopt/s]."""
    iso = _iso_moment(f1, g1, g2, g3, eps, dx)
    out = np.empty(v.size)
    for i in range(v.size):
        if v[i] == 0.0:
            out[i] = 1.0
        else:
            out[i] = _moment(sf * v[i], f1, g1, g2, g3, eps, dx) / iso
    return out


# --------------------------------------------------------------------------------------------
# public API: steady state
# --------------------------------------------------------------------------------------------


def _p(rates: HuxleyRates):
    return (float(rates.f1), float(rates.g1), float(rates.g2), float(rates.g3), float(rates.eps))


def steady_fv(v, rates: HuxleyRates = HuxleyRates(), a: float = 1.0, dx: float = 0.002):
    """Steady-state Huxley force F/F0 at constant CE velocity v [lceopt/s] (docs/model.md §11.4 (A.10)).

    Parameters
    ----------
    v : float or array_like
        CE velocity in lceopt/s, v < 0 shortening. u = rates.sf * v [h/s].
    rates : HuxleyRates
        Rate parameters (s^-1), smoothing half-width eps (h) and sf.
    a : float
        Attachment source factor q * fisom (A.2, A.4); the result is linear in a.
    dx : float
        Cell width along x [h]. 0.002 is converged to ~1e-5 F0 (see docs/model.md §11.4).

    Returns
    -------
    float or ndarray
        F/F0 = a * int x n dx / int x n_iso dx, both with the cell quadrature of the module
        docstring. v = 0 returns exactly ``a``.
    """
    va = np.asarray(v, dtype=np.float64)
    out = _fv_many(va.ravel(), *_p(rates), float(rates.sf), float(dx)) * float(a)
    if va.ndim == 0:
        return float(out[0])
    return out.reshape(va.shape)


def iso_moment(rates: HuxleyRates = HuxleyRates(), dx: float = 0.002) -> float:
    """The normaliser int x n_iso dx [h^2] on the cell grid (1/2 for unsmoothed rates, g1 = 0)."""
    return float(_iso_moment(*_p(rates), float(dx)))


def steady_distribution(v: float, rates: HuxleyRates = HuxleyRates(), a: float = 1.0,
                        dx: float = 0.002):
    """Steady distribution (x, n) at constant v [lceopt/s], x [h] ascending (A.10).

    n is at the cell nodes of the marching grid, from the upstream edge (n = 0) to the point far
    downstream where n <= 1e-15 a. For v = 0 the isometric distribution a f/(f+g) is returned at
    the cell midpoints of the support (the values the normaliser uses).
    """
    f1, g1, g2, g3, eps = _p(rates)
    dx = float(dx)
    if v == 0.0:
        from jumpopt.model.huxley import n_iso_vec

        e = max(eps, 0.0)
        j0 = int(math.floor(-e / dx + 1e-9))
        j1 = int(math.ceil((1.0 + e) / dx - 1e-9))
        x = (np.arange(j0, j1) + 0.5) * dx
        return x, float(a) * n_iso_vec(x, rates)
    x, n = _distribution(float(rates.sf) * float(v), f1, g1, g2, g3, eps, dx)
    if v < 0.0:
        x, n = x[::-1], n[::-1]
    return x.copy(), float(a) * n.copy()


# --------------------------------------------------------------------------------------------
# Hill target (docs/model.md §4, docs/model.md §11.4 (A.11))
# --------------------------------------------------------------------------------------------


def hill_fv_target(v, arel: float = 0.41, brel: float = 5.2, fasympt: float = 1.5,
                   slopfac: float = 2.0):
    """Hill CE force-velocity F/F0 at q = 1, lcerel = 1 (docs/model.md §4; docs/model.md §11.4 (A.11)).

    Concentric (v <= 0): F = (brel + arel v)/(brel - v), the inverse of
    v = brel (F - 1)/(F + arel); F(0) = 1, F(-brel/arel) = 0.
    Eccentric (v > 0): the van Soest & Bobbert hyperbola without the linear tail (the
    large-``sloplin`` limit), F = fasympt - (fasympt - 1) p1/(v + p1),
    p1 = (fasympt - 1) brel/(slopfac (1 + arel)); asymptote fasympt and dv/dF at v = 0+ equal to
    the concentric dv/dF at 0- divided by slopfac (equivalently dF/dv is slopfac times larger).
    v in lceopt/s; arel [-], brel [lceopt/s].
    """
    va = np.asarray(v, dtype=np.float64)
    p1 = (fasympt - 1.0) * brel / (slopfac * (1.0 + arel))
    with np.errstate(divide="ignore", invalid="ignore"):
        conc = (brel + arel * va) / (brel - va)
        ecc = fasympt - (fasympt - 1.0) * p1 / (va + p1)
    out = np.where(va > 0.0, ecc, conc)
    if va.ndim == 0:
        return float(out)
    return out


# --------------------------------------------------------------------------------------------
# fitting (A.11)
# --------------------------------------------------------------------------------------------

#: Deterministic starts for (f1, g2, g3) [s^-1]: Lemaire's tutorial defaults, and points a factor
#: ~2 below / above / mixed around them. None of them is the 2019 answer.
DEFAULT_STARTS: tuple[tuple[float, float, float], ...] = (
    (800.0, 3000.0, 1400.0),
    (400.0, 1500.0, 700.0),
    (1600.0, 6000.0, 2800.0),
    (1600.0, 1500.0, 700.0),
    (400.0, 6000.0, 2800.0),
)


@dataclass(frozen=True)
class FitResult:
    """Result of :func:`fit_rates`: fitted rates [s^-1], fit quality and both curves on the grid."""

    f1: float
    g2: float
    g3: float
    rms: float  # sqrt(mean((F_huxley - F_target)^2)) over the grid [F0]
    max_abs: float  # max |F_huxley - F_target| over the grid [F0]
    v: np.ndarray = field(repr=False)  # velocity grid [lceopt/s]
    F_target: np.ndarray = field(repr=False)  # Hill (target) F/F0 on the grid
    F_huxley: np.ndarray = field(repr=False)  # steady Huxley F/F0 on the grid at the fitted rates
    g1: float = 0.0
    eps: float = 0.05
    sf: float = 130.0
    dx: float = 0.002
    nfev: int = 0  # residual evaluations, all starts
    seconds: float = 0.0  # wall time of the fit
    starts: tuple = field(default=(), repr=False)  # ((start), (f1, g2, g3), rms) per start
    target: Callable | None = field(default=None, repr=False, compare=False)

    @property
    def rates(self) -> HuxleyRates:
        return HuxleyRates(self.f1, self.g1, self.g2, self.g3, self.eps, self.sf)


def fit_rates(v_grid=np.linspace(-12.0, 8.0, 41), eps: float = 0.05,
              starts: Sequence[Sequence[float]] = DEFAULT_STARTS,
              target: Callable = hill_fv_target, g1: float = 0.0, sf: float = 130.0,
              dx: float = 0.002, tol: float = 1e-12) -> FitResult:
    """Fit (f1, g2, g3) so the steady Huxley F-v matches ``target`` (docs/model.md §11.4 (A.11)).

    Vertical residuals F_huxley(v) - target(v) on ``v_grid`` [lceopt/s], parameters
    log(f1), log(g2), log(g3) (g1 fixed), ``scipy.optimize.least_squares`` (trf, 2-point
    Jacobian, ftol = xtol = gtol = ``tol``, log-parameter bounds [log 1, log 1e6]) from each of
    the deterministic ``starts``; the start with the lowest cost wins.
    """
    from scipy.optimize import least_squares

    t0 = time.perf_counter()
    v = np.asarray(v_grid, dtype=np.float64).ravel()
    F_t = np.asarray(target(v), dtype=np.float64)
    g1 = float(g1)
    eps = float(eps)
    sf = float(sf)
    dx = float(dx)

    def resid(theta):
        f1, g2, g3 = np.exp(theta)
        return _fv_many(v, f1, g1, g2, g3, eps, sf, dx) - F_t

    best = None
    tried = []
    nfev = 0
    for s in starts:
        th0 = np.log(np.asarray(s, dtype=np.float64))
        r = least_squares(resid, th0, method="trf", bounds=(0.0, math.log(1e6)),
                          ftol=tol, xtol=tol, gtol=tol, max_nfev=2000)
        nfev += int(r.nfev)
        p = tuple(float(q) for q in np.exp(r.x))
        tried.append((tuple(float(q) for q in s), p, float(np.sqrt(np.mean(r.fun**2)))))
        if best is None or r.cost < best.cost:
            best = r
    f1, g2, g3 = (float(q) for q in np.exp(best.x))
    F_h = _fv_many(v, f1, g1, g2, g3, eps, sf, dx)
    res = F_h - F_t
    return FitResult(
        f1=f1, g2=g2, g3=g3,
        rms=float(np.sqrt(np.mean(res**2))), max_abs=float(np.max(np.abs(res))),
        v=v, F_target=F_t, F_huxley=F_h, g1=g1, eps=eps, sf=sf, dx=dx,
        nfev=nfev, seconds=time.perf_counter() - t0, starts=tuple(tried), target=target,
    )


def plot_fv(fit: FitResult, path):
    """Draw the paper's Fig. 1: Hill target vs steady Huxley F-v at the fitted rates; save to path.

    Hill: solid line; Huxley: dashed line (fine grid) with the fit-grid points as markers.
    Uses matplotlib's Agg backend (imported here only). Returns ``path``.
    """
    from .analysis.figures import _pyplot
    plt = _pyplot("fit-fv --plot")

    target = fit.target if fit.target is not None else hill_fv_target
    vf = np.linspace(float(fit.v.min()), float(fit.v.max()), 401)
    fig, ax = plt.subplots(figsize=(5.0, 3.8))
    ax.plot(vf, target(vf), "b-", lw=1.6, label="Hill")
    ax.plot(vf, steady_fv(vf, fit.rates, dx=fit.dx), "r--", lw=1.6,
            label=f"Huxley (f1={fit.f1:.0f}, g2={fit.g2:.0f}, g3={fit.g3:.0f})")
    ax.plot(fit.v, fit.F_huxley, "r.", ms=4)
    ax.axhline(0.0, color="0.7", lw=0.6)
    ax.axvline(0.0, color="0.7", lw=0.6)
    ax.set_xlabel("CE velocity [lceopt/s] (< 0: shortening)")
    ax.set_ylabel("F / F0")
    ax.set_title(f"Steady F-v, eps = {fit.eps:g} h, RMS = {fit.rms:.4f} F0", fontsize=9)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    from .io import write_figure_atomic
    write_figure_atomic(path, fig, dpi=150)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------------------------------
# time simulation of one CE under a prescribed constant velocity (test harness of the bin scheme)


@numba.njit(cache=True)
def _constant_velocity(u, x0, n0, a, f1, g1, g2, g3, eps, dt, n_steps, prune):
    """Heun on bins moving at u (h/s) with pruning of negligible bins outside the support; sum x n per step."""
    nb = x0.size
    n = n0.copy()
    k1 = np.zeros(nb)
    k2 = np.zeros(nb)
    ny = np.zeros(nb)
    out = np.empty(n_steps + 1)
    out[0] = np.sum(x0 * n)
    for s in range(n_steps):
        sh0 = u * s * dt
        sh1 = u * (s + 1) * dt
        for i in range(nb):
            k1[i], _ = _bin_rate(n[i], x0[i] + sh0, a, f1, g1, g2, g3, eps)
            ny[i] = n[i] + dt * k1[i]
        acc = 0.0
        nmax = 0.0
        for i in range(nb):
            k2[i], _ = _bin_rate(ny[i], x0[i] + sh1, a, f1, g1, g2, g3, eps)
            n[i] = n[i] + 0.5 * dt * (k1[i] + k2[i])
            nmax = max(nmax, abs(n[i]))
        for i in range(nb):
            x = x0[i] + sh1
            if (x < -eps or x > 1.0 + eps) and abs(n[i]) < prune * nmax:
                n[i] = 0.0
            acc += x * n[i]
        out[s + 1] = acc
    return out


def constant_velocity_force(v, duration=0.05, rates: HuxleyRates = HuxleyRates(), dx=0.01, dt=1e-5,
                            prune=1e-20):
    """F/F0 over time of one CE at constant velocity v (lce_opt/s) from isometric rest, a = 1 (f_L = q = 1).

    The same bins, rates, Heun step and pruning as the reference kernel (docs/model.md §11, §11.1 (A.2, A.9)):
    the test of the time-dependent scheme against `steady_fv` (A.10). Returns (t, F/F0).
    """
    from .model.huxley import n_iso_vec
    u = rates.sf * v
    travel = abs(u) * duration
    lo, hi = -rates.eps - 1.0, 1.0 + rates.eps + 1.0
    lo, hi = (lo - travel, hi) if u > 0 else (lo, hi + travel)
    x0 = np.arange(np.floor(lo / dx), np.ceil(hi / dx) + 1) * dx
    n0 = n_iso_vec(x0, rates)
    iso = float(np.sum(x0 * n0))
    n_steps = int(round(duration / dt))
    series = _constant_velocity(u, x0, n0, 1.0, rates.f1, rates.g1, rates.g2, rates.g3, rates.eps, dt, n_steps,
                                prune)
    return np.arange(n_steps + 1) * dt, series / iso


def constant_velocity_force_fast(v, duration=0.05, rates: HuxleyRates = HuxleyRates(), dx=0.025, dt=6e-4,
                                 max_travel=0.3):
    """F/F0 over time at constant velocity v (lce_opt/s), a = 1, with the huxley-fast bin update (D.3).

    The exact two-point Magnus exponential step of `ce_huxley_fast.sweep` on bins moving with the
    filaments, from isometric rest; no window upkeep (every bin kept). Returns (t, F/F0).
    """
    from .model.huxley import n_iso_vec
    from .simulate.ce_huxley_fast import sweep
    u = rates.sf * v
    travel = abs(u) * duration
    lo, hi = -rates.eps - 1.0, 1.0 + rates.eps + 1.0
    lo, hi = (lo - travel, hi) if u > 0 else (lo, hi + travel)
    k = np.arange(int(np.floor(lo / dx)), int(np.ceil(hi / dx)) + 1)
    xi = k * dx
    n = n_iso_vec(xi, rates)
    iso = float(np.sum(xi * n))
    n_steps = int(round(duration / dt))
    out = np.empty(n_steps + 1)
    out[0] = 1.0
    new = np.empty_like(n)
    for s in range(n_steps):
        s0, s1 = u * s * dt, u * (s + 1) * dt
        m0, m1 = sweep(n, new, 0, n.size - 1, 0, n.size - 1, int(k[0]), dx, s0, s1, 1.0, 1.0, dt, max_travel,
                       rates.f1, rates.g1, rates.g2, rates.g3, rates.eps)
        n, new = new, n
        out[s + 1] = (m1 + s1 * m0) / iso
    return np.arange(n_steps + 1) * dt, out
