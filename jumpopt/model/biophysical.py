"""The biophysical cross-bridge muscle of the ISB 2025 tutorial at fibre level: pure functions (docs/model.md §13).

Model (Ting, Simha, Ryu, van der Zee & De Groote, ISB 2025 tutorial, Part 1): a cross-bridge distribution
n(x) with Gaussian attachment beta(x) and two-exponential detachment g(x) (§13.2), a cooperative thin
filament N_on (Campbell 2014; Simha & Ting 2023 eq. 2; §13.3), a thick filament SRX <-> DRX with force-
dependent recruitment (Campbell 2018; §13.4), the Zahalak (1981) three-moment Gaussian closure (§13.5), and
the series/parallel/tendon elements with the rate-form length constraint (§13.6). Units: strain x and the
cross-bridge length L in h (the power-stroke size), time in s, forces in cross-bridge units (XB) unless the
name says F0; Ca in uM. Parameter names and units are those of the tutorial's Part-1 set (docs/model.md §13.1).
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
from numba import njit

from ..errors import ConfigError
from . import numba_cache  # noqa: F401  (before any cached @njit; docs/model.md §8)

# parameter vector (the tutorial's names; docs/model.md §13.1). Order is the layout of the array `bp`.
PARAM_NAMES = ("f", "w", "k11", "k12", "k21", "k22", "J1", "J2", "JF", "kon", "koff", "kcoop", "kse", "kse0",
               "kpe", "Fpe0", "Fscale", "ps", "h", "s", "kT")
PARAM_UNITS = {"f": "1/s", "w": "h", "k11": "1/s", "k12": "1/h", "k21": "1/s", "k22": "1/h", "J1": "1/s",
               "J2": "1/s", "JF": "1", "kon": "1/(uM s)", "koff": "1/s", "kcoop": "1", "kse": "1/h", "kse0": "XB",
               "kpe": "F0/h", "Fpe0": "F0", "Fscale": "F0/XB", "ps": "h", "h": "m", "s": "m", "kT": "XB/h"}
(BP_F, BP_W, BP_K11, BP_K12, BP_K21, BP_K22, BP_J1, BP_J2, BP_JF, BP_KON, BP_KOFF, BP_KCOOP, BP_KSE, BP_KSE0,
 BP_KPE, BP_FPE0, BP_FSCALE, BP_PS, BP_H, BP_S, BP_KT) = range(len(PARAM_NAMES))
BP_GAMMA = len(PARAM_NAMES)         # derived: gamma_L = (s/2)/h, h per optimum length L0
N_BP = BP_GAMMA + 1
TUTORIAL = Path(__file__).resolve().parents[1] / "data" / "biophysical_tutorial.toml"
Q_EPS = 1e-8                        # floor of Q0 and sigma^2 in the closure (the tutorial's value)
EXP_CLIP = 100.0                    # clip of the closure's exponent (the tutorial's value)
NTOT_MIN = 1e-6                     # floor of N_tot (B.4)
OVERLAP_MIN = 1e-5                  # floor of N_overlap


def load_params(source: str | Path = "tutorial") -> np.ndarray:
    """The parameter vector `bp` from 'tutorial' or a TOML file of the same form (one-line errors)."""
    path = TUTORIAL if str(source) == "tutorial" else Path(source)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: parameter file not found") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    table = data.get("parameters")
    if not isinstance(table, dict) or set(data) - {"parameters", "source"}:
        raise ConfigError(f"{path}: expected a [parameters] table (and optionally a [source] table)")
    bp = np.empty(N_BP)
    for key, value in table.items():
        if key not in PARAM_NAMES:
            raise ConfigError(f"{path}: parameters.{key}: unknown parameter (expected one of {', '.join(PARAM_NAMES)})")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ConfigError(f"{path}: parameters.{key}: expected a finite number ({PARAM_UNITS[key]}), got {value!r}")
    missing = [k for k in PARAM_NAMES if k not in table]
    if missing:
        raise ConfigError(f"{path}: parameters: missing {', '.join(missing)}")
    for i, key in enumerate(PARAM_NAMES):
        bp[i] = float(table[key])
        if key not in ("Fpe0",) and bp[i] <= 0.0 and key not in ("k12", "k22", "kpe", "J1", "JF", "kcoop"):
            raise ConfigError(f"{path}: parameters.{key}: expected a positive number ({PARAM_UNITS[key]}), got {bp[i]!r}")
    bp[BP_GAMMA] = 0.5 * bp[BP_S] / bp[BP_H]
    return bp


# ---------------------------------------------------------------------------------------------------
# rates (B.3)

@njit(cache=True)
def calcium(pca):
    """Ca concentration (uM) from pCa: Ca = 10^(6 - pCa)."""
    return 10.0 ** (6.0 - pca)


@njit(cache=True)
def attachment(x, f, w):
    """beta(x) = f / (sqrt(2 pi) w) exp(-x^2 / (2 w^2)) (1/(s h)); its integral over x is f (docs/model.md §13.2)."""
    return f / (math.sqrt(2.0 * math.pi) * w) * math.exp(-0.5 * (x / w) ** 2)


@njit(cache=True)
def detachment(x, k11, k12, k21, k22):
    """g(x) = k11 exp(-k12 x) + k21 exp(k22 x) (1/s), exponents clipped at 700 (docs/model.md §13.2)."""
    return k11 * math.exp(min(-k12 * x, 700.0)) + k21 * math.exp(min(k22 * x, 700.0))


# ---------------------------------------------------------------------------------------------------
# thin filament (B.4)

@njit(cache=True)
def overlap(L, gamma):
    """N_overlap(L) = max(1 - (L / (0.5 gamma_L))^2, 1e-5) at the cross-bridge length L (h) (docs/model.md §13.3)."""
    return max(1.0 - (L / (0.5 * gamma)) ** 2, OVERLAP_MIN)


@njit(cache=True)
def n_total(act, n_overlap):
    """N_tot = max(act N_overlap, 1e-6): the sites that can be switched on."""
    return max(act * n_overlap, NTOT_MIN)


@njit(cache=True)
def thin_rate(non, q0, ntot, ca, kon, koff, kcoop):
    """dN_on/dt = J_on - J_off (1/s), Campbell 2014 cooperative two-state thin filament (docs/model.md §13.3)."""
    j_on = ca * kon * (ntot - non) * (1.0 + kcoop * non / ntot)
    j_off = koff * (non - q0) * (1.0 + kcoop * (ntot - non) / ntot)
    return j_on - j_off


@njit(cache=True)
def thin_step(non, q0, ntot, ca, kon, koff, kcoop, dt):
    """Backward-Euler N_on over dt for frozen Q0, N_tot: the root in [Q0, N_tot] of a quadratic (docs/model.md §13.3).

    dN/dt = A + B N + C N^2, so N1 - N0 = dt (A + B N1 + C N1^2). N_tot below Q0 (overlap falling under bound
    sites) is handled by the rule N_tot,eff = max(N_tot, Q0): bound sites stay on.
    """
    nt = max(ntot, q0)
    n0 = min(max(non, q0), nt)
    K = kcoop
    A = ca * kon * nt + koff * q0 * (1.0 + K)
    B = ca * kon * (K - 1.0) - koff * (1.0 + K + K * q0 / nt)
    C = K * (koff - ca * kon) / nt
    a = dt * C
    b = dt * B - 1.0
    c = dt * A + n0
    if abs(a) * max(nt, 1e-300) < 1e-14 * abs(b):
        r = -c / b
    else:
        disc = max(b * b - 4.0 * a * c, 0.0)
        qq = -0.5 * (b + math.copysign(math.sqrt(disc), b))
        r1 = qq / a
        r2 = c / qq if qq != 0.0 else r1
        # the residual r(N) = N - n0 - dt f(N) is <= 0 at Q0 and >= 0 at N_tot: one root lies in [Q0, N_tot]
        d1 = max(q0 - r1, 0.0) + max(r1 - nt, 0.0)
        d2 = max(q0 - r2, 0.0) + max(r2 - nt, 0.0)
        r = r1 if d1 <= d2 else r2
    return min(max(r, q0), nt)


# ---------------------------------------------------------------------------------------------------
# thick filament (B.5)

@njit(cache=True)
def recruitment(fxb, ntot, k1, kF):
    """k1' = k1 (1 + kF F_XB+ / N_tot) (1/s): the force-dependent SRX -> DRX rate (docs/model.md §13.4)."""
    return k1 * (1.0 + kF * max(fxb, 0.0) / ntot)


@njit(cache=True)
def thick_rate(drx, q0, dq0, fxb, ntot, k1, k2, kF, conserving):
    """dDRX/dt (1/s): tutorial form SRX = 1 - DRX; myosin-conserving SRX = 1 - Q0 - DRX, minus dQ0/dt (§13.4)."""
    srx = 1.0 - q0 - drx if conserving else 1.0 - drx
    rate = recruitment(fxb, ntot, k1, kF) * srx - k2 * drx
    return rate - dq0 if conserving else rate


@njit(cache=True)
def thick_step(drx, q0, dq0, fxb, ntot, k1, k2, kF, conserving, dt):
    """Exact DRX over dt for frozen F_XB, N_tot, Q0 and dQ0/dt (linear in DRX; docs/model.md §13.4)."""
    k1p = recruitment(fxb, ntot, k1, kF)
    k = k1p + k2
    src = k1p * (1.0 - q0) - dq0 if conserving else k1p
    inf = src / k
    return inf + (drx - inf) * math.exp(-k * dt)


# ---------------------------------------------------------------------------------------------------
# distribution-moment closure (B.6)

@njit(cache=True)
def branch_loss(q0, p, var, k1, k2):
    """(Phi0, Phi1, Phi2) of one branch k1 exp(-k2 x) on n = Q0 N(p, var): Gaussian moment-generating function."""
    e = q0 * k1 * math.exp(min(0.5 * var * k2 * k2 - p * k2, EXP_CLIP))
    m = p - var * k2
    return e, e * m, e * (m * m + var)


@njit(cache=True)
def dm_rates(non, q0, q1, q2, drx, f, w, k11, k12, k21, k22):
    """Isometric moment rates (dQ0, dQ1, dQ2)/dt of the Gaussian closure (Zahalak 1981; docs/model.md §13.5)."""
    p = q1 / max(q0, Q_EPS)
    var = max(q2 / max(q0, Q_EPS) - p * p, Q_EPS)
    a0, a1, a2 = branch_loss(q0, p, var, k11, k12)
    b0, b1, b2 = branch_loss(q0, p, var, k21, -k22)
    src = drx * (non - q0) * f
    return src - a0 - b0, -a1 - b1, src * w * w - a2 - b2


# ---------------------------------------------------------------------------------------------------
# elements and length constraint (B.7)

@njit(cache=True)
def series_force(dls, kse, kse0):
    """F_S = kse0 (exp(kse dL_S) - 1) (XB): the myofilament series element at stretch dL_S (h)."""
    return kse0 * (math.exp(min(kse * dls, 700.0)) - 1.0)


@njit(cache=True)
def series_stiffness(fxb, kse, kse0):
    """k_S = kse (F + kse0) (XB/h) at force F, floored at 1e-12 kse kse0 (docs/model.md §13.6)."""
    return kse * max(fxb + kse0, 1e-12 * kse0)


@njit(cache=True)
def passive_force(lmtc, kpe, fpe0):
    """F_pas = kpe max(lmtc, 0) + Fpe0 (F0), lmtc in h from the reference length."""
    return kpe * max(lmtc, 0.0) + fpe0


@njit(cache=True)
def length_rate(vmtc, fdot_iso, q0, kS, kP, kT):
    """dL/dt (h/s) from dF_XB/dt = dF_S/dt and dF_XB/dt + dF_P/dt = dF_T/dt (cos alpha = 1; docs/model.md §13.6)."""
    return (vmtc * kS * kT - (kS + kP + kT) * fdot_iso) / (kS * kT + kS * (q0 + kP) + kP * q0 + kT * q0)


@njit(cache=True)
def length_residual(L, lmtc, fa, q0, kse, kse0, kP, kT):
    """g(L) = L_f - L - dL_S(F) with F = fa + Q0 L and L_f from the tendon balance; decreasing in L (§13.6)."""
    fxb = fa + q0 * L
    lf = (kT * lmtc - fxb) / (kT + kP)
    arg = max(fxb / kse0 + 1.0, 1e-300)
    g = lf - L - math.log(arg) / kse
    dg = -q0 / (kT + kP) - 1.0 - q0 / (kse * max(fxb + kse0, 1e-300))
    return g, dg


@njit(cache=True)
def solve_length(lmtc, fa, q0, kse, kse0, kP, kT, guess):
    """Cross-bridge length L (h) with F_XB(L) = F_S(L_f - L) and k_T (lmtc - L_f) = F_XB + k_P L_f (Newton)."""
    L = guess
    lo = -1e300
    if q0 > 0.0:
        lo = (-kse0 * (1.0 - 1e-15) - fa) / q0     # F_XB > -kse0 keeps the series inverse defined
    for _ in range(100):
        if L <= lo:
            L = lo + 1e-9 * (1.0 + abs(lo))
        g, dg = length_residual(L, lmtc, fa, q0, kse, kse0, kP, kT)
        step = -g / dg
        L_new = L + step
        if L_new <= lo:
            L_new = 0.5 * (L + lo)
        if abs(L_new - L) <= 1e-13 * (1.0 + abs(L)):
            return L_new
        L = L_new
    return L


@njit(cache=True)
def length_rate_pennated(vmtc, fdot_iso, q0, kS, kP, kT, cos_a):
    """dL/dt (h/s) of the length constraint with pennation cos alpha (crossbridge B.7; docs/model.md §13.6, §15.4).

    From dF_XB/dt = k_S (L_f' - L') and cos a (dF_XB/dt + k_P L_f') = k_T (v_mtc - L_f'/cos a); at cos a = 1 it
    is `length_rate`.
    """
    c2 = cos_a * cos_a
    return ((cos_a * vmtc * kS * kT - (c2 * (kS + kP) + kT) * fdot_iso)
            / (kS * kT + c2 * (kS * (q0 + kP) + kP * q0) + kT * q0))
