"""The biophysical CE's steady force-velocity and the fit of its rates to the jump's Hill curve (docs/model.md §14).

Steady state at constant strain rate u (h/s, > 0 lengthening) of the tutorial's full distribution model (§13.2-13.4)
at N_tot = 1: u dn/dx = a beta(x) - g(x) n with the global source factor a = DRX (N_on - Q0), so n = a phi(x) with
phi the solution for a = 1 (a linear ODE in x, integrated along the characteristic by the exact exponential cell
update from where beta vanishes). The filaments then fix a: with Q0 = a Phi0, F_XB = a (Phi1 + ps Phi0),
DRX = k1'/(k1' + k2) (thick filament at rest, non-conserving form), N_on = a / DRX + Q0, and a solves
dN_on/dt = 0 (the thin filament) by bisection. Force-velocity F(v) / F(0) with u = gamma_L v (v in lce_opt/s).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .model import (
    biophysical as B,
    numba_cache,  # noqa: F401  (before any cached @njit; docs/model.md §8)
)

X_SUPPORT = 1.5            # h, |x| beyond which beta is treated as 0 (9 w at the tutorial's w)
MAX_SPAN = 400.0           # h, the march stops this far past the support at the latest
NTOL = 1e-14               # the march stops once phi has fallen below NTOL times its largest value past the support


@njit(cache=True)
def unit_moments(u, f, w, k11, k12, k21, k22, dx):
    """(Phi0, Phi1) of the steady distribution for unit source a = 1 at strain rate u (h/s); h and h^2 units."""
    xs = max(X_SUPPORT, 9.0 * w)
    if u == 0.0:
        n = math.ceil(2.0 * xs / dx)
        h = 2.0 * xs / n
        p0 = 0.0
        p1 = 0.0
        for i in range(n):
            x = -xs + (i + 0.5) * h
            v = B.attachment(x, f, w) / B.detachment(x, k11, k12, k21, k22)
            p0 += v * h
            p1 += x * v * h
        return p0, p1
    d = 1.0 if u > 0.0 else -1.0
    au = abs(u)
    x = -d * xs
    phi = 0.0
    p0 = 0.0
    p1 = 0.0
    peak = 0.0
    while True:
        xm = x + 0.5 * d * dx
        g = B.detachment(xm, k11, k12, k21, k22)
        beta = B.attachment(xm, f, w)
        inf = beta / g
        e = math.exp(-g * dx / au)
        phi1 = inf + (phi - inf) * e
        # exact integral of phi over the cell for frozen rates: inf dx + (phi - inf) (1 - e) au / g
        cell = inf * dx + (phi - inf) * (1.0 - e) * au / g
        p0 += cell
        p1 += xm * cell
        phi = phi1
        x += d * dx
        past = d * x - xs
        if past > 0.0:
            peak = max(peak, phi)
            if phi <= NTOL * peak or past > MAX_SPAN:
                break
    return p0, p1


@njit(cache=True)
def steady_a(p0, p1, ps, ca, kon, koff, kcoop, j1, j2, jf):
    """Source factor a = DRX (N_on - Q0) of the steady state at N_tot = 1 (bisection on the thin-filament rate)."""
    lo, hi = 0.0, 1.0
    # largest a with N_on <= 1
    for _ in range(200):
        fxb = hi * (p1 + ps * p0)
        kp = B.recruitment(fxb, 1.0, j1, jf)
        drx = kp / (kp + j2)
        if hi / drx + hi * p0 >= 1.0:
            break
        hi *= 2.0
    a_hi = hi
    lo2, hi2 = 0.0, a_hi
    for _ in range(200):
        mid = 0.5 * (lo2 + hi2)
        fxb = mid * (p1 + ps * p0)
        kp = B.recruitment(fxb, 1.0, j1, jf)
        drx = kp / (kp + j2)
        if mid / drx + mid * p0 >= 1.0:
            hi2 = mid
        else:
            lo2 = mid
    a_max = lo2
    lo, hi = 0.0, a_max
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        fxb = mid * (p1 + ps * p0)
        kp = B.recruitment(fxb, 1.0, j1, jf)
        drx = kp / (kp + j2)
        q0 = mid * p0
        non = mid / drx + q0
        if B.thin_rate(non, q0, 1.0, ca, kon, koff, kcoop) > 0.0:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-15 * hi:
            break
    return 0.5 * (lo + hi)


@njit(cache=True)
def steady_forces(v, gamma, f, w, k11, k12, k21, k22, ps, ca, kon, koff, kcoop, j1, j2, jf, dx):
    """Steady F_XB (XB units, N_tot = 1) at each velocity v (lce_opt/s) and the isometric one."""
    out = np.empty(v.size + 1)
    for i in range(v.size + 1):
        u = gamma * v[i] if i < v.size else 0.0
        p0, p1 = unit_moments(u, f, w, k11, k12, k21, k22, dx)
        a = steady_a(p0, p1, ps, ca, kon, koff, kcoop, j1, j2, jf)
        out[i] = a * (p1 + ps * p0)
    return out


@dataclass(frozen=True)
class Rates:
    """The four fitted rates and the two fixed shape parameters of the biophysical CE (tutorial names and units)."""

    f: float = 88.91
    w: float = 1.0 / 6.0
    k11: float = 29.24
    k12: float = 2.0
    k21: float = 13.92
    k22: float = 1.258


def steady_fv(v, rates: Rates, bp: np.ndarray, ca: float = 31.6227766016838, dx: float = 0.002,
              normalise: bool = True) -> np.ndarray:
    """Steady F(v) of the full model at N_tot = 1: divided by F(0) (normalise) or in F0 via bp's Fscale."""
    v = np.atleast_1d(np.asarray(v, float))
    out = steady_forces(v, bp[B.BP_GAMMA], rates.f, rates.w, rates.k11, rates.k12, rates.k21, rates.k22,
                        bp[B.BP_PS], ca, bp[B.BP_KON], bp[B.BP_KOFF], bp[B.BP_KCOOP], bp[B.BP_J1], bp[B.BP_J2],
                        bp[B.BP_JF], dx)
    return out[:-1] / out[-1] if normalise else out[:-1] * bp[B.BP_FSCALE]


#: deterministic starts for (f, k11, k21, k22): around the Huxley fit's magnitudes and a factor ~3 around them
DEFAULT_STARTS = ((1000.0, 300.0, 300.0, 1.0), (3000.0, 1000.0, 100.0, 2.0), (300.0, 100.0, 1000.0, 0.5),
                  (1000.0, 3000.0, 30.0, 3.0))


@dataclass(frozen=True)
class BioFit:
    """Result of fit_rates: the rates, RMS and largest misfit (F0) and where, and both curves on the grid."""

    rates: Rates
    rms: float
    max_abs: float
    v_max_abs: float
    v: np.ndarray = field(repr=False)
    F_target: np.ndarray = field(repr=False)
    F_model: np.ndarray = field(repr=False)
    free: tuple = ("f", "k11", "k21", "k22")
    nfev: int = 0
    seconds: float = 0.0
    starts: tuple = field(default=(), repr=False)


V_GRID = np.linspace(-12.0, 8.0, 41)   # lce_opt/s, the Huxley fit's 41 velocities (A.11)


def fit_rates(bp, v_grid=V_GRID, target=None, ca: float = 31.6227766016838,
              free=("f", "k11", "k21", "k22"), starts=DEFAULT_STARTS, base: Rates = Rates(), dx: float = 0.002,
              tol: float = 1e-10) -> BioFit:
    """Fit the free rates (log parameters, scipy least_squares, vertical residuals F(v)/F(0) - Hill(v); A.11)."""
    from scipy.optimize import least_squares

    from .crossbridge import hill_fv_target
    target = target or hill_fv_target
    t0 = time.perf_counter()
    v = np.asarray(v_grid, float).ravel()
    F_t = np.asarray(target(v), float)
    names = tuple(free)

    def rates_of(theta):
        vals = dict(zip(names, np.exp(theta)))
        return Rates(**{k: vals.get(k, getattr(base, k)) for k in ("f", "w", "k11", "k12", "k21", "k22")})

    def resid(theta):
        return steady_fv(v, rates_of(theta), bp, ca, dx) - F_t

    best, tried, nfev = None, [], 0
    for s in starts:
        start = dict(zip(("f", "k11", "k21", "k22"), s))
        th0 = np.log([start.get(k, getattr(base, k)) for k in names])
        r = least_squares(resid, th0, method="trf", bounds=(math.log(1e-3), math.log(1e6)), ftol=tol, xtol=tol,
                          gtol=tol, max_nfev=400)
        nfev += int(r.nfev)
        tried.append((tuple(s), tuple(float(q) for q in np.exp(r.x)), float(np.sqrt(np.mean(r.fun ** 2)))))
        if best is None or r.cost < best.cost:
            best = r
    rates = rates_of(best.x)
    F_m = steady_fv(v, rates, bp, ca, dx)
    res = F_m - F_t
    i = int(np.argmax(np.abs(res)))
    return BioFit(rates, float(np.sqrt(np.mean(res ** 2))), float(abs(res[i])), float(v[i]), v, F_t, F_m, names,
                  nfev, time.perf_counter() - t0, tuple(tried))


def plot_fit(fit: BioFit, bp, path, ca: float = 31.6227766016838):
    """The 2019 paper's Fig. 1 for the biophysical CE: Hill target and the steady F-v at the fitted rates."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .crossbridge import hill_fv_target
    vf = np.linspace(float(fit.v.min()), float(fit.v.max()), 201)
    r = fit.rates
    fig, ax = plt.subplots(figsize=(5.0, 3.8))
    ax.plot(vf, hill_fv_target(vf), "b-", lw=1.6, label="Hill")
    ax.plot(vf, steady_fv(vf, r, bp, ca), "r--", lw=1.6,
            label=f"biophysical (f={r.f:.0f}, k11={r.k11:.0f}, k21={r.k21:.0f}, k22={r.k22:.3g})")
    ax.plot(fit.v, fit.F_model, "r.", ms=4)
    ax.axhline(0.0, color="0.7", lw=0.6)
    ax.axvline(0.0, color="0.7", lw=0.6)
    ax.set_xlabel("CE velocity [lceopt/s] (< 0: shortening)")
    ax.set_ylabel("F / F(0)")
    ax.set_title(f"Steady F-v, RMS = {fit.rms:.4f} F0", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    from .io import write_figure_atomic
    write_figure_atomic(path, fig, dpi=150)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------------------------------------
# Hill curves from the biophysical model (B.10 of the tutorial; docs/model.md §14.5)

FL_LENGTHS = tuple(round(-0.5 + 0.1 * i, 10) for i in range(11))                       # L0 from the reference
FV_VELOCITIES = tuple(round(-2.0 + 0.1 * i, 10) for i in range(41))                    # L0/s, > 0 lengthening
PCAS = (4.5, 5.0) + tuple(round(5.5 + 0.1 * i, 10) for i in range(11)) + (7.0, 7.5, 8.0, 8.5, 9.0)
HOLD = 3.0                                                                             # s, isometric hold


def fl_parabola(x, fmax, x0, width):
    """F-L form fitted to the model: fmax (1 - ((x - x0)/width)^2), floored at 0 (x in L0)."""
    return fmax * np.maximum(1.0 - ((np.asarray(x) - x0) / width) ** 2, 0.0)


def fpca_hill(pca, n, pca50, floor):
    """Normalised F-pCa form fitted to the model: floor + (1 - floor) / (1 + 10^(n (pCa - pCa50))) (Hill in Ca)."""
    return floor + (1.0 - floor) / (1.0 + 10.0 ** (n * (np.asarray(pca) - pca50)))


def hill_curves(bp, ca: float = 31.6227766016838, hold: float = HOLD, lengths=FL_LENGTHS, velocities=FV_VELOCITIES,
                pcas=PCAS) -> dict:
    """F-L and F-pCa (the full model's fibre, isometric, force at the end of `hold`) and the steady F-v, in F0.

    F-L at pCa 4.5 at each imposed length; F-pCa at the reference length; F-v the constant-velocity steady state
    of the full model at N_tot = 1 (Fscale F_XB, no passive force; §14.5). F-v and F-pCa also normalised.
    """
    from .config import load_fibre_config
    from .fibre import run_protocol
    pca_ref = 6.0 - math.log10(ca)
    fc = load_fibre_config(None, {"protocol.tiso": hold, "protocol.lengths": list(lengths),
                                  "protocol.pcas": list(pcas), "protocol.pca": pca_ref})
    fl, _, st1 = run_protocol("isometric", "biophysical", _with_pca(fc, pca_ref), bp)
    fp, _, st2 = run_protocol("fpca", "biophysical", fc, bp)
    rates = Rates(*(float(bp[i]) for i in (B.BP_F, B.BP_W, B.BP_K11, B.BP_K12, B.BP_K21, B.BP_K22)))
    v = np.asarray(velocities, float)
    fv = steady_fv(v, rates, bp, ca, normalise=False)
    f_iso = steady_fv([0.0], rates, bp, ca, normalise=False)[0]
    fpf = np.asarray(fp["force"], float)
    ref = fpf[int(np.argmin(np.abs(np.asarray(pcas) - 4.5)))]
    return {"fl": {"x": list(map(float, lengths)), "force": list(map(float, fl["force"]))},
            "fv": {"x": list(map(float, v)), "force": fv.tolist(), "force_norm": (fv / f_iso).tolist()},
            "fpca": {"x": list(map(float, pcas)), "force": fpf.tolist(), "force_norm": (fpf / ref).tolist()},
            "status": "ok" if st1 == st2 == "ok" else (st1 if st1 != "ok" else st2)}


def _with_pca(fc, pca):
    """The fibre config with protocol.pca set."""
    import dataclasses
    return dataclasses.replace(fc, protocol=dataclasses.replace(fc.protocol, pca=pca))


def fit_hill(curves: dict) -> dict:
    """Hill forms fitted to the curves: F-L parabola, the van Soest & Bobbert F-v (arel, brel, fasympt, slopfac)
    on the normalised F-v, and the Hill equation in Ca on the normalised F-pCa; each with its largest residual."""
    import warnings

    from scipy.optimize import OptimizeWarning, curve_fit

    from .crossbridge import hill_fv_target
    warnings.simplefilter("ignore", OptimizeWarning)      # the covariance is not used
    out = {}
    x, F = np.asarray(curves["fl"]["x"]), np.asarray(curves["fl"]["force"])
    (fmax, x0, width), _ = curve_fit(fl_parabola, x, F, p0=(F.max(), x[np.argmax(F)], 0.6))
    out["fl"] = {"fmax": float(fmax), "x0": float(x0), "width": float(abs(width)),
                 "max_residual": float(np.abs(fl_parabola(x, fmax, x0, width) - F).max())}
    x, F = np.asarray(curves["fv"]["x"]), np.asarray(curves["fv"]["force_norm"])
    def form(v, arel, brel, fas, slop):
        return hill_fv_target(v, arel, brel, fas, slop)
    p, _ = curve_fit(form, x, F, p0=(0.3, 1.0, 1.5, 2.0), bounds=([1e-3, 1e-3, 1.0 + 1e-6, 1e-3], [10, 100, 10, 100]))
    out["fv"] = {"arel": float(p[0]), "brel": float(p[1]), "fasympt": float(p[2]), "slopfac": float(p[3]),
                 "max_residual": float(np.abs(form(x, *p) - F).max())}
    x, F = np.asarray(curves["fpca"]["x"]), np.asarray(curves["fpca"]["force_norm"])
    (n, pca50, floor), _ = curve_fit(fpca_hill, x, F, p0=(10.0, 6.05, 0.01))
    out["fpca"] = {"n": float(n), "pca50": float(pca50), "floor": float(floor),
                   "max_residual": float(np.abs(fpca_hill(x, n, pca50, floor) - F).max())}
    return out


def curves_table(curves: dict):
    """The curves as one long table: curve, x, force (F0), force_norm (NaN for F-L)."""
    import pandas as pd
    parts = [pd.DataFrame({"curve": name, "x": curves[name]["x"], "force": curves[name]["force"],
                           "force_norm": curves[name].get("force_norm", [float("nan")] * len(curves[name]["x"]))})
             for name in ("fl", "fv", "fpca")]
    return pd.concat(parts, ignore_index=True)


def plot_curves(curves: dict, hill: dict, path):
    """The three curves (points) and their fitted Hill forms (lines), saved to path (PNG)."""
    from .analysis.figures import _pyplot
    from .crossbridge import hill_fv_target
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    x = np.asarray(curves["fl"]["x"])
    xf = np.linspace(x.min(), x.max(), 201)
    h = hill["fl"]
    axes[0].plot(x, curves["fl"]["force"], "o")
    axes[0].plot(xf, fl_parabola(xf, h["fmax"], h["x0"], h["width"]), "-")
    axes[0].set_xlabel("length (L0 from the reference)")
    axes[0].set_ylabel("force (F0)")
    x = np.asarray(curves["fv"]["x"])
    xf = np.linspace(x.min(), x.max(), 201)
    h = hill["fv"]
    axes[1].plot(x, curves["fv"]["force_norm"], "o", ms=3)
    axes[1].plot(xf, hill_fv_target(xf, h["arel"], h["brel"], h["fasympt"], h["slopfac"]), "-")
    axes[1].set_xlabel("velocity (L0/s, > 0 lengthening)")
    axes[1].set_ylabel("F / F(0)")
    x = np.asarray(curves["fpca"]["x"])
    xf = np.linspace(x.min(), x.max(), 201)
    h = hill["fpca"]
    axes[2].plot(x, curves["fpca"]["force_norm"], "o")
    axes[2].plot(xf, fpca_hill(xf, h["n"], h["pca50"], h["floor"]), "-")
    axes[2].set_xlabel("pCa")
    axes[2].set_ylabel("F / F(pCa 4.5)")
    axes[2].invert_xaxis()
    fig.tight_layout()
    from .io import write_figure_atomic
    write_figure_atomic(path, fig, dpi=120)
    plt.close(fig)
    return path
