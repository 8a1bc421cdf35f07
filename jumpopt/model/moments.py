"""Distribution-moment (DM) approximation of the two-state Huxley CE (Zahalak 1981, Math Biosci 55:89).

Sources
-------
* Zahalak (1981) Math Biosci 55:89-114: moment equations of the Huxley PDE and the Gaussian closure.
* docs/model.md §11 (A.2 PDE, A.3 rates, A.4 source
  factor a = q f_L, A.5 force, A.6 velocity constraint). B.6 gives the moment equations of the ISB
  model; the ones here are derived for Part A in docs/model.md §11.3.

Units and conventions
---------------------
x in units of h; u [h/s] = sf * lce'/lce_opt, u > 0 lengthening (docs/model.md §11 convention);
rates in s^-1; n is the attached fraction per h, so the moments Q_lambda = int x^lambda n dx have
units h^lambda.

Moment equations (from u dn/dx + dn/dt = a f - (f + g) n, integration by parts on the convection)::

    dQ0/dt =            a S0 - Phi0
    dQ1/dt =   u Q0   + a S1 - Phi1
    dQ2/dt = 2 u Q1   + a S2 - Phi2

with the source constants S_lambda = int x^lambda f dx and the losses Phi_lambda = int x^lambda (f + g) n dx
evaluated on the Gaussian n(x) = Q0 N(x; p, sigma^2), p = Q1/Q0, sigma^2 = Q2/Q0 - p^2.

Quadrature of the losses
------------------------
The A.3 rates are piecewise: quadratic tails g2 (1 + (x + eps)^2) below -eps and g3 (1 + (x - 1 - eps)^2)
above 1 + eps, the constant f1 + g1 on [eps, 1 - eps], and cosine blends on [-eps, eps] and
[1 - eps, 1 + eps]. The polynomial pieces are integrated exactly against the Gaussian (truncated
normal moments, Zahalak 1981 appendix; docs/model.md §11.3 (B.6)); only the two blend intervals use
Gauss-Legendre quadrature with ``nq`` nodes each, whose rates are tabulated once. The integrand is
analytic on each blend, so a few nodes reach machine precision (unlike Gauss-Hermite over the
whole line, which converges slowly across the C1 kinks of the rates). Cost (docs/model.md §11.3 (8)): the
upper-tail masses come from Cody's (1969) rational erfc and the exp of the density at each breakpoint (no libm
erfc), and the blend sums are one vectorised loop around a branch-free exp (`fast_exp`).

Tabulated losses (docs/model.md §11.3 (8))
------------------------------------------
The kernel (`shape_rates_table`) reads the losses inside a domain of shapes around the jumps' from a table
(`loss_table`) of E0 = E[k], C1 = E[(x - p) k], D2 = E[((x - p)^2 - sigma^2) k] / sigma^2 and Eg = E[g] on
(p, ln sigma^2), with exact derivatives from the Hermite moments E[k He_n(tau)] (`hermite_moments`), interpolated
by bicubic Hermite (`table_losses`; error < 1e-4 s^-1, 1e-8 relative); outside the domain the exact losses.

State variables and guards (docs/model.md §11.3)
----------------------------------------------
The simulation integrates the shape state z = (ln Q0, p, ln sigma^2) (`shape_rates`), an exact change of
variables of the moment equations: Q0 > 0 and sigma^2 > 0 by construction, Q0 enters only through the
restoring rate r = a/Q0, and the error control sees the shape of a small population. The loss expectations
are evaluated on a clamped shape, p in [P_MIN, P_MAX] h and sigma^2 in [S2_MIN, S2_MAX] h^2 (never active in
the jumps measured: p in [-0.03, 1.53] h, sigma in [0.13, 0.55] h), and centred on it, so they stay bounded.
The moment form (`full_rates`, Q-space: the equations as written, used by tests and the step cap) keeps the
factor Q0 in the losses (Phi_l = Q0 E[x^l k]) and uses the source shape for Q0 <= Q0_TINY: finite for any finite Q.
"""
from __future__ import annotations

import functools
import math

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from . import numba_cache  # noqa: F401  (before any cached @njit; docs/model.md §8)
from .jit import NO_REFCOUNT

__all__ = [
    "P_MIN", "P_MAX", "S2_MIN", "S2_MAX", "Q0_TINY",
    "blend_table", "source_moments", "gaussian_shape", "loss_moments", "moment_rates", "full_rates", "shape_rates",
    "hermite_moments", "loss_table", "table_losses", "shape_rates_table", "LT_P_LO", "LT_P_HI", "LT_S_LO", "LT_S_HI",
    "shape_from_moments", "moments_from_shape", "DMRates",
    "true_iso_moments", "steady_shape", "steady_moments", "isometric_moments", "dm_steady_fv",
]

P_MIN, P_MAX = -3.0, 4.0          # h, clamp of the Gaussian mean p
S2_MIN, S2_MAX = 1e-3, 4.0        # h^2, clamp of the Gaussian variance sigma^2
Q0_TINY = 1e-200                  # below this Q0 the shape is undefined: use the source shape

_SQRT2 = math.sqrt(2.0)
_INV_SQRT2PI = 1.0 / math.sqrt(2.0 * math.pi)
_TCLIP = 40.0                     # |tau| beyond which phi(tau) = 0 and Phi(tau) = 0 or 1 in double


# --------------------------------------------------------------------------------------------
# setup helpers (numpy): the blend table and the source constants


def blend_table(f1, g1, g2, g3, eps, nq):
    """Gauss-Legendre nodes x [h] on the two blends and the weighted rates w f, w g [h/s], as one flat array (A.3).

    Layout: [x (2 nq), w f (2 nq), w g (2 nq)]; the first nq nodes lie on [-eps, eps], the next nq on
    [1 - eps, 1 + eps]. eps = 0 gives zero weights (the blends vanish).
    """
    from .huxley import rate_f, rate_g
    t, wt = np.polynomial.legendre.leggauss(int(nq))
    xs, wf, wg = [], [], []
    for centre in (0.0, 1.0):
        x = centre + eps * t
        w = eps * wt
        xs.append(x)
        wf.append(w * np.array([rate_f(v, f1, eps) for v in x]))
        wg.append(w * np.array([rate_g(v, g1, g2, g3, eps) for v in x]))
    return np.concatenate(xs + wf + wg).astype(np.float64)


def source_moments(f1, eps, nq=64):
    """S_l = int x^l f(x) dx, l = 0, 1, 2 [s^-1 h^(l+1)] (A.3; the blends by nq-point Gauss-Legendre)."""
    tab = blend_table(f1, 0.0, 0.0, 0.0, eps, nq)
    x, wf = tab[:2 * nq], tab[2 * nq:4 * nq]
    lo, hi = eps, 1.0 - eps
    s = [f1 * (hi ** (k + 1) - lo ** (k + 1)) / (k + 1) + float(np.sum(wf * x ** k)) for k in range(3)]
    return np.array(s)


def true_iso_moments(f1, g1, g2, g3, eps, nq=64):
    """Moments int x^lambda n_iso dx of the true isometric distribution f/(f+g), a = 1 (A.5, A.8) [h^(lambda+1)]."""
    from .huxley import n_iso
    t, wt = np.polynomial.legendre.leggauss(int(nq))
    lo, hi = eps, 1.0 - eps
    niso_mid = f1 / (f1 + g1)
    out = np.array([niso_mid * (hi ** (k + 1) - lo ** (k + 1)) / (k + 1) for k in range(3)])
    for centre in (0.0, 1.0):
        x = centre + eps * t
        n = np.array([n_iso(v, f1, g1, g2, g3, eps) for v in x])
        out += np.array([float(np.sum(eps * wt * n * x ** k)) for k in range(3)])
    return out


_HE = ((1.0,), (0.0, 1.0), (-1.0, 0.0, 1.0), (0.0, -3.0, 0.0, 1.0), (3.0, 0.0, -6.0, 0.0, 1.0),
       (0.0, 15.0, 0.0, -10.0, 0.0, 1.0))     # probabilists' Hermite polynomials He_0..He_5, coefficients of tau^j


def _std_moments_np(ta, tb, jmax):
    """M_j = int_ta^tb tau^j phi(tau) dtau, j = 0..jmax, for arrays ta < tb (+-inf allowed; numpy, setup only)."""
    from scipy.special import ndtr
    fa, fb = np.isfinite(ta), np.isfinite(tb)
    ta0, tb0 = np.where(fa, ta, 0.0), np.where(fb, tb, 0.0)
    pa = np.where(fa, _INV_SQRT2PI * np.exp(-0.5 * ta0 * ta0), 0.0)
    pb = np.where(fb, _INV_SQRT2PI * np.exp(-0.5 * tb0 * tb0), 0.0)
    m = [np.where(ta > 0.0, ndtr(-ta) - ndtr(-tb), ndtr(tb) - ndtr(ta)), pa - pb]
    for j in range(2, jmax + 1):
        m.append((j - 1) * m[j - 2] + ta0 ** (j - 1) * pa - tb0 ** (j - 1) * pb)
    return m


def hermite_moments(p, sigma, f1, g1, g2, g3, eps, ngl=32):
    """D_n[k] = E[k He_n(tau)] and D_n[g] = E[g He_n(tau)], n = 0..5, k = f + g, over N(p, sigma^2) [s^-1] (A.3).

    Arrays (6, N) for arrays p, sigma of N shapes (numpy, setup only; docs/model.md §11.3 (8)). sigma^n d^n/dp^n E[h]
    = D_n[h], and dE/d(sigma^2) = E_pp / 2 (the heat equation): every derivative of the loss table comes from these.
    The polynomial pieces exactly (truncated normal moments up to tau^7), the blends by ngl-point Gauss-Legendre.
    """
    p, s = np.asarray(p, float), np.asarray(sigma, float)
    dk, dg = np.zeros((6,) + p.shape), np.zeros((6,) + p.shape)

    def piece(ta, tb, ck, cg):
        m = _std_moments_np(ta, tb, 7)
        for n, he in enumerate(_HE):
            for i in range(len(ck)):
                acc = sum(c * m[i + j] for j, c in enumerate(he) if c != 0.0)
                dk[n] += ck[i] * acc
                dg[n] += cg[i] * acc

    inf = np.full(p.shape, np.inf)
    for lo, hi, gq, c in ((-inf, (-eps - p) / s, g2, p + eps), ((1.0 + eps - p) / s, inf, g3, p - 1.0 - eps)):
        coef = [gq * (1.0 + c * c), 2.0 * gq * c * s, gq * s * s]      # g_q (1 + (x - x_q)^2) in tau = (x - p)/s
        piece(lo, hi, coef, coef)
    zero = np.zeros(p.shape)
    piece((eps - p) / s, (1.0 - eps - p) / s, [f1 + g1 + zero], [g1 + zero])
    if eps > 0.0:
        from .huxley import rate_f, rate_g
        t, wt = np.polynomial.legendre.leggauss(int(ngl))
        for centre in (0.0, 1.0):
            for x, w in zip(centre + eps * t, eps * wt):
                gx = rate_g(x, g1, g2, g3, eps)
                kx = rate_f(x, f1, eps) + gx
                tau = (x - p) / s
                dens = w * _INV_SQRT2PI * np.exp(-0.5 * tau * tau) / s
                he0, he1 = dens, tau * dens                  # He_n(tau) dens by He_(n+1) = tau He_n - n He_(n-1)
                for n in range(6):
                    dk[n] += kx * he0
                    dg[n] += gx * he0
                    he0, he1 = he1, tau * he1 - (n + 1) * he0
    return dk, dg


# the loss table (docs/model.md §11.3 (8)): rows at v = ln sigma^2 = v_lo + j dv, each row's p nodes spaced sigma_j/R
LT_P_LO, LT_P_HI = -0.6, 2.2      # h, table domain in p (outside: the exact losses)
LT_S_LO, LT_S_HI = 0.09, 0.85     # h, table domain in sigma
LT_DV = 0.025                     # row spacing in ln sigma^2
LT_R = 24                         # p nodes per sigma
LT_NODE = 16                      # per node: T (4), dT/dp (4), dT/dv (4), d2T/dp dv (4)
LT_HEAD = 7                       # [p_lo, p_hi, v_lo, v_hi, 1/dv, dv, rows], then 4 per row: [node offset, h, 1/h, n]
LT_P_LO_I, LT_P_HI_I, LT_V_LO_I, LT_V_HI_I, LT_INV_DV_I, LT_DV_I, LT_NV_I = range(LT_HEAD)


@functools.lru_cache(maxsize=8)
def loss_table(f1, g1, g2, g3, eps, p_lo=LT_P_LO, p_hi=LT_P_HI, s_lo=LT_S_LO, s_hi=LT_S_HI, dv=LT_DV, r=LT_R):
    """The tabulated losses T = (E0, C1, D2, Eg) of the Gaussian closure on (p, ln sigma^2), one flat array (§11.3 (8)).

    E0 = E[k], C1 = E[(x - p) k], D2 = E[((x - p)^2 - sigma^2) k] / sigma^2, Eg = E[g] [s^-1, h/s, s^-1, s^-1], with
    their exact derivatives in p and v = ln sigma^2 from `hermite_moments`, for `table_losses` (bicubic Hermite).
    Read-only (cached per rate set).
    """
    nv = int(math.ceil((2.0 * math.log(s_hi) - 2.0 * math.log(s_lo)) / dv)) + 1
    v_lo = 2.0 * math.log(s_lo)
    head = [p_lo, p_hi, v_lo, v_lo + (nv - 1) * dv, 1.0 / dv, dv, nv]
    rows, ps, vs = [], [], []
    off = LT_HEAD + 4 * nv
    for j in range(nv):
        v = v_lo + j * dv
        h = math.exp(0.5 * v) / r
        n = int(math.ceil((p_hi - p_lo) / h)) + 1
        rows += [off, h, 1.0 / h, n]
        ps.append(p_lo + h * np.arange(n))
        vs.append(np.full(n, v))
        off += LT_NODE * n
    p, v = np.concatenate(ps), np.concatenate(vs)
    s = np.exp(0.5 * v)
    dk, dg = hermite_moments(p, s, f1, g1, g2, g3, eps)
    nodes = np.stack([
        dk[0], s * dk[1], dk[2], dg[0],                                                   # T
        dk[1] / s, dk[2], dk[3] / s, dg[1] / s,                                           # dT/dp
        0.5 * dk[2], s * (dk[1] + 0.5 * dk[3]), dk[2] + 0.5 * dk[4], 0.5 * dg[2],         # dT/dv
        0.5 * dk[3] / s, dk[2] + 0.5 * dk[4], (dk[3] + 0.5 * dk[5]) / s, 0.5 * dg[3] / s,  # d2T/dp dv
    ], axis=1)
    out = np.concatenate([np.array(head + rows, float), nodes.ravel()])
    out.setflags(write=False)
    return out


# --------------------------------------------------------------------------------------------
# njit kernels: the Gaussian closure and the moment right-hand sides


@intrinsic
def _f64_from_bits(typingctx, i):
    """The float64 whose bit pattern is the int64 i (an LLVM bitcast)."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())
    return types.float64(types.int64), codegen


@intrinsic
def _bits_of_f64(typingctx, x):
    """The bit pattern of the float64 x as an int64 (an LLVM bitcast)."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))
    return types.int64(types.float64), codegen


@intrinsic
def _fma(typingctx, a, b, c):
    """a b + c with one rounding (llvm.fma: the FMA instruction, or libm's fma on a CPU without one)."""
    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        return builder.call(builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d])), args)
    return types.float64(types.float64, types.float64, types.float64), codegen


_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01           # ln 2 in 32 bits (k LN2_HI exact for |k| < 2^21), and the rest
_LN2_LO = 1.90821492927058770002e-10
_SHIFT = 6755399441055744.0                    # 1.5 * 2^52: x + SHIFT rounds x to an integer held in the low bits
_EXP_C = tuple(1.0 / math.factorial(k) for k in range(14))
_E2, _E3, _E4, _E5, _E6, _E7, _E8, _E9, _E10, _E11, _E12, _E13 = _EXP_C[2:]


@numba.njit(cache=True, **NO_REFCOUNT)
def fast_exp(x):
    """e^x for x <= 709 within 1 ulp of libm's, 0 below -708 (docs/model.md §11.3 (8)): branch-free, so it vectorises.

    x = k ln 2 + r (|r| <= ln 2 / 2, Cody-Waite with FMA), e^r by its Taylor polynomial of degree 13 (truncation
    < 4e-18 relative) in Estrin's scheme, 2^k from the exponent bits.
    """
    xc = min(max(x, -708.0), 709.0)
    t = _fma(xc, _LOG2E, _SHIFT)
    k = t - _SHIFT
    r = _fma(-k, _LN2_LO, _fma(-k, _LN2_HI, xc))
    r2 = r * r
    r4 = r2 * r2
    lo = _fma(r2, _fma(r, _E3, _E2), 1.0 + r)                      # Estrin's scheme: a short dependency chain
    mid = _fma(r2, _fma(r, _E7, _E6), _fma(r, _E5, _E4))
    hi = _fma(r2, _fma(r, _E11, _E10), _fma(r, _E9, _E8))
    s = _fma(r4 * r4, _fma(r4, _fma(r, _E13, _E12), hi), _fma(r4, mid, lo))
    y = s * _f64_from_bits((_bits_of_f64(t) + 1023) << 52)
    return y if x >= -708.0 else 0.0


@numba.njit(cache=True, **NO_REFCOUNT)
def _gauss_exp(t):
    """exp(-t^2/2) to ~1 ulp for |t| <= 40: the rounding error of t^2 (an FMA residual) corrected to first order."""
    tt = t * t
    return fast_exp(-0.5 * tt) * (1.0 - 0.5 * _fma(t, t, -tt))


# W. J. Cody (1969) Math Comp 23:631, rational Chebyshev approximations of erf and erfc (SPECFUN CALERF):
# erf(x) = x A(x^2)/B(x^2) (|x| < 0.5), erfc(x) = e^(-x^2) C(x)/D(x) (0.5 <= x <= 4),
# erfc(x) = e^(-x^2)/x (1/sqrt(pi) - z P(z)/Q(z)), z = 1/x^2 (x > 4)
_CA = (3.16112374387056560e00, 1.13864154151050156e02, 3.77485237685302021e02, 3.20937758913846947e03,
       1.85777706184603153e-1)
_CB = (2.36012909523441209e01, 2.44024637934444173e02, 1.28261652607737228e03, 2.84423683343917062e03)
_CC = (5.64188496988670089e-1, 8.88314979438837594e00, 6.61191906371416295e01, 2.98635138197400131e02,
       8.81952221241769090e02, 1.71204761263407058e03, 2.05107837782607147e03, 1.23033935479799725e03,
       2.15311535474403846e-8)
_CD = (1.57449261107098347e01, 1.17693950891312499e02, 5.37181101862009858e02, 1.62138957456669019e03,
       3.29079923573345963e03, 4.36261909014324716e03, 3.43936767414372164e03, 1.23033935480374942e03)
_CP = (3.05326634961232344e-1, 3.60344899949804439e-1, 1.25781726111229246e-1, 1.60837851487422766e-2,
       6.58749161529837803e-4, 1.63153871373020978e-2)
_CQ = (2.56852019228982242e00, 1.87295284992346725e00, 5.27905102951428412e-1, 6.05183413124413191e-2,
       2.33520497626869185e-3)
_A0, _A1, _A2, _A3, _A4 = _CA
_B0, _B1, _B2, _B3 = _CB
_C0, _C1, _C2, _C3, _C4, _C5, _C6, _C7, _C8 = _CC
_D0, _D1, _D2, _D3, _D4, _D5, _D6, _D7 = _CD
_P0, _P1, _P2, _P3, _P4, _P5 = _CP
_Q0, _Q1, _Q2, _Q3, _Q4 = _CQ
_SQRT1_2 = math.sqrt(0.5)
_INV_SQRTPI = 1.0 / math.sqrt(math.pi)


@numba.njit(cache=True, **NO_REFCOUNT)
def _upper_tail(t, e):
    """Upper-tail mass erfc(t/sqrt 2)/2 of the standard normal at t, given e = exp(-t^2/2) (Cody 1969).

    No exp of its own: Cody's e^(-x^2) factor (x = t/sqrt 2) is e. Error < 1e-15 relative and 1.2e-16 absolute
    against 40-digit erfc for |t| <= 40 (docs/model.md §11.3 (8)).
    """
    x = t * _SQRT1_2
    y = abs(x)
    if y < 0.5:
        z = x * x
        num = _fma(_fma(_fma(_fma(_A4, z, _A0), z, _A1), z, _A2), z, _A3)
        den = _fma(_fma(_fma(z + _B0, z, _B1), z, _B2), z, _B3)
        return 0.5 - 0.5 * x * num / den
    if y <= 4.0:
        num = _fma(_fma(_fma(_fma(_fma(_fma(_fma(_fma(_C8, y, _C0), y, _C1), y, _C2), y, _C3), y, _C4), y, _C5), y, _C6),
                   y, _C7)
        den = _fma(_fma(_fma(_fma(_fma(_fma(_fma(y + _D0, y, _D1), y, _D2), y, _D3), y, _D4), y, _D5), y, _D6), y, _D7)
        r = e * num / den
    else:
        z = 1.0 / (y * y)
        num = _fma(_fma(_fma(_fma(_fma(_P5, z, _P0), z, _P1), z, _P2), z, _P3), z, _P4)
        den = _fma(_fma(_fma(_fma(z + _Q0, z, _Q1), z, _Q2), z, _Q3), z, _Q4)
        r = e * (_INV_SQRTPI - z * num / den) / y
    return 0.5 * r if x > 0.0 else 1.0 - 0.5 * r


@numba.njit(cache=True, **NO_REFCOUNT)
def _phi(t):
    """Standard normal density phi(t) (0 beyond |t| = 38.6, where it underflows)."""
    return _INV_SQRT2PI * _gauss_exp(t)


@numba.njit(cache=True, **NO_REFCOUNT)
def _end(x, p, inv_s):
    """tau = (x - p)/s clipped to +-40, phi(tau) and the upper-tail mass erfc(tau/sqrt 2)/2 at a breakpoint x [h].

    One exp for both (`_gauss_exp`, `_upper_tail`).
    """
    t = max(min((x - p) * inv_s, _TCLIP), -_TCLIP)
    e = _gauss_exp(t)
    return t, _INV_SQRT2PI * e, _upper_tail(t, e)


@numba.njit(cache=True, **NO_REFCOUNT)
def _std_moments(ta, pa, ca, tb, pb, cb):
    """M_k = int_ta^tb tau^k phi dtau, k = 0..4, from tau, phi and upper-tail mass at both ends (Zahalak 1981 app. A).

    M_0 = c(ta) - c(tb), M_1 = phi(ta) - phi(tb), M_k = (k - 1) M_(k-2) + ta^(k-1) phi(ta) - tb^(k-1) phi(tb)
    (docs/model.md §11.3 (B.6)). An infinite end is tau = -+40 with phi = 0 and mass 1 or 0.
    """
    m0 = ca - cb
    m1 = pa - pb
    m2 = m0 + ta * pa - tb * pb
    m3 = 2.0 * m1 + ta * ta * pa - tb * tb * pb
    m4 = 3.0 * m2 + ta * ta * ta * pa - tb * tb * tb * pb
    return m0, m1, m2, m3, m4


@numba.njit(cache=True, **NO_REFCOUNT)
def _raw_moments(m0, m1, m2, m3, m4, p, s):
    """J_k = int x^k N(x; p, s^2) dx over the same interval, k = 0..4: binomial expansion of (p + s tau)^k."""
    s2 = s * s
    p2 = p * p
    j1 = p * m0 + s * m1
    j2 = p2 * m0 + 2.0 * p * s * m1 + s2 * m2
    j3 = p2 * p * m0 + 3.0 * p2 * s * m1 + 3.0 * p * s2 * m2 + s2 * s * m3
    j4 = p2 * p2 * m0 + 4.0 * p2 * p * s * m1 + 6.0 * p2 * s2 * m2 + 4.0 * p * s2 * s * m3 + s2 * s2 * m4
    return m0, j1, j2, j3, j4


@numba.njit(cache=True, **NO_REFCOUNT)
def truncated_moments(alpha, beta, p, sigma):
    """J_k = int_alpha^beta x^k N(x; p, sigma^2) dx, k = 0..4 [h^k] (Zahalak 1981 app. A; docs/model.md §11.3, B.6).

    alpha = -inf and beta = +inf are allowed; sigma > 0. loss_moments does the same with shared breakpoints.
    """
    ta, pa, ca = _end(alpha, p, 1.0 / sigma)
    tb, pb, cb = _end(beta, p, 1.0 / sigma)
    m0, m1, m2, m3, m4 = _std_moments(ta, pa, ca, tb, pb, cb)
    return _raw_moments(m0, m1, m2, m3, m4, p, sigma)


@numba.njit(cache=True, **NO_REFCOUNT)
def gaussian_shape(q0, q1, q2, s0, s1, s2):
    """Mean p [h] and variance sigma^2 [h^2] of the Gaussian closure, clamped (Zahalak 1981; docs/model.md §11.3).

    p = Q1/Q0 in [P_MIN, P_MAX], sigma^2 = Q2/Q0 - p^2 in [S2_MIN, S2_MAX]; for Q0 <= Q0_TINY the shape of the
    attachment source (moments S0, S1, S2) is used.
    """
    if q0 > Q0_TINY:
        p = q1 / q0
        var = q2 / q0 - p * p
    else:
        p = s1 / s0
        var = s2 / s0 - p * p
    p = min(max(p, P_MIN), P_MAX)
    var = min(max(var, S2_MIN), S2_MAX)
    return p, var


@numba.njit(cache=True, fastmath={"reassoc"}, **NO_REFCOUNT)
def _blend_sums(tab, nq, p, inv):
    """Sums over the 2 nq blend nodes of w k e, w k e x, w k e x^2, w g e, e = exp(-((x - p) inv)^2 / 2), k = f + g.

    The Gauss-Legendre sums of the two blends (`blend_table`; docs/model.md §11.3 (2), (8)). fastmath "reassoc"
    lets the compiler vectorise the loop (the exp is `fast_exp`, branch-free): the sums are then added in the
    vector lanes' order, fixed for a given CPU, so results stay deterministic.
    """
    b0 = b1 = b2 = bg = 0.0
    for i in range(2 * nq):
        x = tab[i]
        z = (x - p) * inv
        e = fast_exp(-0.5 * z * z)
        wg = tab[4 * nq + i] * e
        wk = tab[2 * nq + i] * e + wg
        b0 += wk
        b1 += wk * x
        b2 += wk * x * x
        bg += wg
    return b0, b1, b2, bg


@numba.njit(cache=True, **NO_REFCOUNT)
def _tail(j_l, j_l1, j_l2, c):
    """int x^l (1 + (x - c)^2) N dx from the truncated moments J_l, J_(l+1), J_(l+2) (A.3 quadratic tails)."""
    return (1.0 + c * c) * j_l - 2.0 * c * j_l1 + j_l2


@numba.njit(cache=True, **NO_REFCOUNT)
def loss_moments(q0, p, var, f1, g1, g2, g3, eps, tab, nq):
    """Losses Phi_l = int x^l (f + g) n dx (l = 0, 1, 2) and the detachment flux int g n dx of the Gaussian (A.2, A.3).

    n = Q0 N(x; p, var); units s^-1 h^l times those of Q0. The polynomial pieces exactly (truncated moments with
    the four breakpoints -eps, eps, 1 - eps, 1 + eps shared), the two cosine blends by the tabulated nq-point
    Gauss-Legendre rule (`blend_table`).
    """
    sigma = math.sqrt(var)
    inv = 1.0 / sigma
    t1, p1, c1 = _end(-eps, p, inv)
    t2, p2, c2 = _end(eps, p, inv)
    t3, p3, c3 = _end(1.0 - eps, p, inv)
    t4, p4, c4 = _end(1.0 + eps, p, inv)
    # x < -eps: k = g = g2 (1 + (x + eps)^2)
    m0, m1, m2, m3, m4 = _std_moments(-_TCLIP, 0.0, 1.0, t1, p1, c1)
    j0, j1, j2, j3, j4 = _raw_moments(m0, m1, m2, m3, m4, p, sigma)
    c = -eps
    l0 = g2 * _tail(j0, j1, j2, c)
    l1 = g2 * _tail(j1, j2, j3, c)
    l2 = g2 * _tail(j2, j3, j4, c)
    d = l0
    # x > 1 + eps: k = g = g3 (1 + (x - 1 - eps)^2)
    m0, m1, m2, m3, m4 = _std_moments(t4, p4, c4, _TCLIP, 0.0, 0.0)
    j0, j1, j2, j3, j4 = _raw_moments(m0, m1, m2, m3, m4, p, sigma)
    c = 1.0 + eps
    tail = g3 * _tail(j0, j1, j2, c)
    l0 += tail
    l1 += g3 * _tail(j1, j2, j3, c)
    l2 += g3 * _tail(j2, j3, j4, c)
    d += tail
    # eps <= x <= 1 - eps: k = f1 + g1 (moments up to 2 only)
    m0 = c2 - c3
    m1 = p2 - p3
    m2 = m0 + t2 * p2 - t3 * p3
    kin = f1 + g1
    l0 += kin * m0
    l1 += kin * (p * m0 + sigma * m1)
    l2 += kin * (p * p * m0 + 2.0 * p * sigma * m1 + var * m2)
    d += g1 * m0
    # the two blends: Gauss-Legendre with the tabulated w f, w g
    if eps > 0.0:                                 # the density's factor 1/(sqrt(2 pi) sigma) once, after the sums
        b0, b1, b2, bg = _blend_sums(tab, nq, p, inv)
        c = _INV_SQRT2PI * inv
        l0 += c * b0
        l1 += c * b1
        l2 += c * b2
        d += c * bg
    return q0 * l0, q0 * l1, q0 * l2, q0 * d


@numba.njit(cache=True, **NO_REFCOUNT)
def moment_rates(q0, q1, q2, a, s0, s1, s2, f1, g1, g2, g3, eps, tab, nq):
    """Kinetic parts a S_l - Phi_l of dQ_l/dt [h^l/s] and the detachment flux int g n dx (Zahalak 1981; A.2, A.4).

    The full rates add the convection: dQ0 = k0, dQ1 = k1 + u Q0+, dQ2 = k2 + 2 u Q1, Q0+ = max(Q0, 0) (the A.6
    stiffness uses the same Q0+). a = q f_L; the caller adds u after solving the velocity constraint.
    """
    p, var = gaussian_shape(q0, q1, q2, s0, s1, s2)
    l0, l1, l2, d = loss_moments(q0, p, var, f1, g1, g2, g3, eps, tab, nq)
    return a * s0 - l0, a * s1 - l1, a * s2 - l2, d


@numba.njit(cache=True, **NO_REFCOUNT)
def full_rates(q, a, u, s, f1, g1, g2, g3, eps, tab, nq, out):
    """dQ/dt [h^l/s] of the three moments at source factor a and filament velocity u [h/s] into out (Zahalak 1981)."""
    k0, k1, k2, d = moment_rates(q[0], q[1], q[2], a, s[0], s[1], s[2], f1, g1, g2, g3, eps, tab, nq)
    out[0] = k0
    out[1] = k1 + u * max(q[0], 0.0)
    out[2] = k2 + 2.0 * u * q[1]
    return d


@numba.njit(cache=True, **NO_REFCOUNT)
def shape_rates(lq0, p, lvar, a, s0, s1, s2, f1, g1, g2, g3, eps, tab, nq):
    """Kinetic rates of the shape state z = (ln Q0, p, ln sigma^2), K1 = a S1 - Phi1, int g n dx (docs/model.md §11.3).

    The moment equations (Zahalak 1981) in the scale-free variables Q0 = e^z0, p = Q1/Q0, sigma^2 = Q2/Q0 - p^2,
    with r = a/Q0 [s^-1] and E_l = E[x^l (f + g)] over N(p, sigma^2):

        d ln Q0/dt     = r S0 - E0
        dp/dt          = r (S1 - p S0) - E[(x - p)(f + g)]                      (+ u: the convection only shifts p)
        d sigma^2/dt   = r int((x - p)^2 - sigma^2) f dx - E[((x - p)^2 - sigma^2)(f + g)]

    Returns (d ln Q0/dt, dp/dt without u, d ln sigma^2/dt, K1 [h/s], int g n dx, Q0). The loss expectations use the
    clamped shape (P_MIN..P_MAX, S2_MIN..S2_MAX) and are centred on it, so they stay bounded and never push p or
    sigma^2 further out; the source terms use the state itself and pull it back. Q0 > 0 and sigma^2 > 0 by
    construction.
    """
    lq = min(max(lq0, -300.0), 300.0)          # keeps every term finite for any finite state (never reached)
    q0 = fast_exp(lq)
    var = fast_exp(min(max(lvar, -30.0), 30.0))
    p = min(max(p, -1e3), 1e3)
    pe = min(max(p, P_MIN), P_MAX)
    ve = min(max(var, S2_MIN), S2_MAX)
    e0, e1, e2, eg = loss_moments(1.0, pe, ve, f1, g1, g2, g3, eps, tab, nq)
    c1 = e1 - pe * e0
    c2 = e2 - 2.0 * pe * e1 + (pe * pe - ve) * e0
    dl0, dp, dlv, k1 = _rates_from_losses(q0, a, p, var, s0, s1, s2, e0, c1, c2, e1 + (p - pe) * e0)
    return dl0, dp, dlv, k1, q0 * eg, q0


@numba.njit(cache=True, inline="always", **NO_REFCOUNT)
def _rates_from_losses(q0, a, p, var, s0, s1, s2, e0, c1, c2, phi1):
    """(d ln Q0/dt, dp/dt without u, d ln sigma^2/dt, K1) from the centred losses (`shape_rates`, §11.3).

    e0 = E[k], c1 = E[(x - p) k], c2 = E[((x - p)^2 - sigma^2) k], phi1 = Phi1 / Q0 = E[x k], k = f + g.
    """
    r = a / q0
    src2 = s2 - 2.0 * p * s1 + (p * p - var) * s0
    dl0 = r * s0 - e0
    dp = r * (s1 - p * s0) - c1
    dlv = (r * src2 - c2) / var
    k1 = a * s1 - q0 * phi1
    return dl0, dp, dlv, k1


@intrinsic
def _hermite4(typingctx, arr, k, n, b1, b2, b3, b4):
    """(b1 arr[k+o] + b2 arr[k+4+o] + b3 arr[n+o] + b4 arr[n+4+o], o = 0..3) as `_dot4` does it, on <4 x double>.

    The four outputs of a table node are contiguous: one vector load per value kind, three vector FMAs (the same
    operations and rounding as four `_dot4` calls). k, n: unsigned offsets; no bounds check (the caller's indices
    lie inside the table).
    """
    sig = types.UniTuple(types.float64, 4)(arr, k, n, b1, b2, b3, b4)

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        vt = ir.VectorType(ir.DoubleType(), 4)
        i32 = ir.IntType(32)

        def load(off, extra):
            ptr = builder.gep(ary.data, [builder.add(off, ir.Constant(off.type, extra))])
            return builder.load(builder.bitcast(ptr, vt.as_pointer()), align=8)

        def splat(x):
            v = builder.insert_element(ir.Constant(vt, ir.Undefined), x, ir.Constant(i32, 0))
            return builder.shuffle_vector(v, ir.Constant(vt, ir.Undefined), ir.Constant(ir.VectorType(i32, 4), [0] * 4))

        fma = cgutils.get_or_insert_function(builder.module, ir.FunctionType(vt, [vt, vt, vt]), "llvm.fma.v4f64")
        kk, nn = args[1], args[2]
        acc = builder.fmul(splat(args[6]), load(nn, 4))
        acc = builder.call(fma, [splat(args[5]), load(nn, 0), acc])
        acc = builder.call(fma, [splat(args[4]), load(kk, 4), acc])
        acc = builder.call(fma, [splat(args[3]), load(kk, 0), acc])
        vals = [builder.extract_element(acc, ir.Constant(i32, o)) for o in range(4)]
        return context.make_tuple(builder, signature.return_type, vals)
    return sig, codegen


@numba.njit(cache=True, inline="always", **NO_REFCOUNT)
def _dot4(b1, x1, b2, x2, b3, x3, b4, x4):
    """b1 x1 + b2 x2 + b3 x3 + b4 x4 by three FMAs (the same rounding whatever the caller's fastmath flags)."""
    return _fma(b1, x1, _fma(b2, x2, _fma(b3, x3, b4 * x4)))


@numba.njit(cache=True, inline="always", **NO_REFCOUNT)
def _table_row(lt, j, p):
    """Row j of the loss table at p: T_o and dT_o/dv (o = 0..3) by cubic Hermite interpolation in p (§11.3 (8)).

    Unsigned indices (no negative-index wraparound code: j >= 0 and the cell index >= 0 inside the table domain).
    """
    base = np.uint64(LT_HEAD + 4 * j)
    h = lt[base + np.uint64(1)]
    sp = (p - lt[np.uint64(LT_P_LO_I)]) * lt[base + np.uint64(2)]
    i = min(int(sp), int(lt[base + np.uint64(3)]) - 2)
    t = sp - i
    t2 = t * t
    b1 = t2 * (2.0 * t - 3.0) + 1.0                  # Hermite basis h00, h h10, h01, h h11
    b3 = 1.0 - b1
    b2 = h * (t * (t2 - 2.0 * t) + t)
    b4 = h * (t2 * (t - 1.0))
    k = np.uint64(int(lt[base]) + LT_NODE * i)
    n = k + np.uint64(LT_NODE)
    f0, f1, f2, f3 = _hermite4(lt, k, n, b1, b2, b3, b4)
    d0, d1, d2, d3 = _hermite4(lt, k + np.uint64(8), n + np.uint64(8), b1, b2, b3, b4)
    out = (f0, f1, f2, f3, d0, d1, d2, d3)
    return out


@numba.njit(cache=True, inline="always", **NO_REFCOUNT)
def _table_losses(lt, p, v):
    """The body of `table_losses` (inlined into `shape_rates_table`)."""
    sv = (v - lt[np.uint64(LT_V_LO_I)]) * lt[np.uint64(LT_INV_DV_I)]
    j = min(int(sv), int(lt[np.uint64(LT_NV_I)]) - 2)
    t = sv - j
    dv = lt[np.uint64(LT_DV_I)]
    a0, a1, a2, a3, da0, da1, da2, da3 = _table_row(lt, j, p)
    c0, c1, c2, c3, dc0, dc1, dc2, dc3 = _table_row(lt, j + 1, p)
    t2 = t * t
    b1 = t2 * (2.0 * t - 3.0) + 1.0
    b3 = 1.0 - b1
    b2 = dv * (t * (t2 - 2.0 * t) + t)
    b4 = dv * (t2 * (t - 1.0))
    return (_dot4(b1, a0, b2, da0, b3, c0, b4, dc0), _dot4(b1, a1, b2, da1, b3, c1, b4, dc1),
            _dot4(b1, a2, b2, da2, b3, c2, b4, dc2), _dot4(b1, a3, b2, da3, b3, c3, b4, dc3))


@numba.njit(cache=True, **NO_REFCOUNT)
def table_losses(lt, p, v):
    """(E0, C1, D2, Eg) of the Gaussian closure at p [h], v = ln sigma^2 inside the table domain (`loss_table`, §11.3 (8)).

    Row-wise bicubic Hermite: cubic in p on the two rows around v (each row its own spacing sigma_j/R), then cubic in
    v from the rows' values and v-derivatives; C1 everywhere. The weighted sums by FMA (`_dot4`).
    """
    return _table_losses(lt, p, v)


@numba.njit(cache=True, inline="always", **NO_REFCOUNT)
def shape_rates_table(lq0, p, lvar, a, s0, s1, s2, f1, g1, g2, g3, eps, tab, nq, lt):
    """`shape_rates` with the losses from the table `lt` inside its domain, exact outside (docs/model.md §11.3 (8)).

    Same returns as `shape_rates`. Inside the table domain (LT_P_LO..LT_P_HI, LT_S_LO..LT_S_HI, within the clamps)
    the losses are `table_losses` (interpolation error < 1e-8 of E0, < 1e-4 s^-1 in all four); elsewhere it is
    `shape_rates` itself.
    """
    if not (lt[LT_P_LO_I] <= p <= lt[LT_P_HI_I] and lt[LT_V_LO_I] <= lvar <= lt[LT_V_HI_I]):
        return shape_rates(lq0, p, lvar, a, s0, s1, s2, f1, g1, g2, g3, eps, tab, nq)
    q0 = fast_exp(min(max(lq0, -300.0), 300.0))
    var = fast_exp(lvar)
    e0, c1, d2, eg = _table_losses(lt, p, lvar)
    dl0, dp, dlv, k1 = _rates_from_losses(q0, a, p, var, s0, s1, s2, e0, c1, var * d2, c1 + p * e0)
    return dl0, dp, dlv, k1, q0 * eg, q0


def shape_from_moments(q):
    """z = (ln Q0, p, ln sigma^2) from Q = (Q0, Q1, Q2) (Q0 > 0, positive variance)."""
    p = q[1] / q[0]
    return np.array([math.log(q[0]), p, math.log(q[2] / q[0] - p * p)])


def moments_from_shape(z):
    """Q = (Q0, Q0 p, Q0 (sigma^2 + p^2)) from z = (ln Q0, p, ln sigma^2)."""
    q0 = math.exp(z[0])
    return np.array([q0, q0 * z[1], q0 * (math.exp(z[2]) + z[1] ** 2)])


# --------------------------------------------------------------------------------------------
# steady states (scipy): isometric (u = 0) and constant velocity


class DMRates:
    """Rates, source constants and the blend table of one DM model (setup-time helper, not used in kernels)."""

    def __init__(self, f1=943.0, g1=0.0, g2=3023.0, g3=1382.0, eps=0.05, sf=130.0, nq=6, table=False):
        self.f1, self.g1, self.g2, self.g3, self.eps, self.sf, self.nq = (
            float(f1), float(g1), float(g2), float(g3), float(eps), float(sf), int(nq))
        self.tab = blend_table(self.f1, self.g1, self.g2, self.g3, self.eps, self.nq)
        self.s = source_moments(self.f1, self.eps)
        # table=True: shape_rates (so the steady states) use the kernel's tabulated losses (docs/model.md §11.3 (8))
        self.lt = loss_table(self.f1, self.g1, self.g2, self.g3, self.eps) if table else None

    @classmethod
    def from_config(cls, hc, table=False):
        """From a HuxleyConfig (the [huxley] section)."""
        return cls(hc.f1, hc.g1, hc.g2, hc.g3, hc.eps, hc.sf, hc.dm_quadrature, table)

    def rates(self, q, a, u):
        """dQ/dt [h^l/s] (array of 3) of the moments Q at a and u [h/s] (the moment equations as written)."""
        out = np.empty(3)
        full_rates(np.asarray(q, float), float(a), float(u), self.s, self.f1, self.g1, self.g2, self.g3, self.eps,
                   self.tab, self.nq, out)
        return out

    def shape_rates(self, z, a, u, exact=False):
        """dz/dt of the shape state z = (ln Q0, p, ln sigma^2) at a and u [h/s] (what the kernel integrates).

        exact=True: the exact losses even when the table is on (the smooth rates for the transient of steady_shape).
        """
        args = (float(z[0]), float(z[1]), float(z[2]), float(a), self.s[0], self.s[1], self.s[2], self.f1, self.g1,
                self.g2, self.g3, self.eps, self.tab, self.nq)
        if self.lt is None or exact:
            dl0, dp, dlv, _, _, _ = shape_rates(*args)
        else:
            dl0, dp, dlv, _, _, _ = shape_rates_table(*args, self.lt)
        return np.array([dl0, dp + u, dlv])


def _polish(u, dm, z, iters=4):
    """Newton iterations on dz/dt = 0 (a = 1) with a central finite-difference Jacobian."""
    for _ in range(iters):
        r = dm.shape_rates(z, 1.0, u)
        jac = np.empty((3, 3))
        for j in range(3):
            e = np.zeros(3)
            e[j] = 1e-7
            jac[:, j] = (dm.shape_rates(z + e, 1.0, u) - dm.shape_rates(z - e, 1.0, u)) / 2e-7
        z = z - np.linalg.solve(jac, r)
    return z


def steady_shape(u, dm: DMRates, guess=None):
    """The DM steady state z = (ln Q0, p, ln sigma^2) at constant u [h/s] and a = 1 (docs/model.md §11.3).

    The shape ODE is integrated from `guess` (default: the true isometric block) with scipy's Radau for 50 ms
    (> 40 of its slowest time constants; exact losses) and Newton-polished on dm's rates (the table's if on);
    raises RuntimeError unless |dz/dt| < 1e-10 s^-1 h.
    """
    from scipy.integrate import solve_ivp

    if guess is None:
        guess = shape_from_moments(true_iso_moments(dm.f1, dm.g1, dm.g2, dm.g3, dm.eps))
    sol = solve_ivp(lambda t, y: dm.shape_rates(y, 1.0, u, exact=True), (0.0, 0.05), np.asarray(guess, float),
                    method="Radau", rtol=1e-10, atol=1e-13)
    z = _polish(u, dm, sol.y[:, -1])           # with the table (if on): its fixed point is within ~1e-8 of the exact
    res = np.abs(dm.shape_rates(z, 1.0, u)).max()
    if not (np.all(np.isfinite(z)) and res < 1e-10):
        raise RuntimeError(f"no DM steady state at u = {u} h/s (residual {res:.3g})")
    return z


def steady_moments(u, dm: DMRates, a=1.0, guess=None):
    """The DM steady moments Q (3,) at constant u [h/s]: 0 = l u Q_(l-1) + a S_l - Phi_l (linear in a)."""
    return a * moments_from_shape(steady_shape(u, dm, None if guess is None else shape_from_moments(guess)))


def isometric_moments(dm: DMRates):
    """The DM isometric steady state Q_iso at a = 1 (u = 0); not the moments of the true f/(f+g) block."""
    return steady_moments(0.0, dm)


def dm_steady_fv(v, dm: DMRates):
    """Steady DM force F/F0 = Q1(u)/Q1_iso at constant v [lceopt/s] (u = sf v), a = 1, normalised by its own Q_iso."""
    va = np.atleast_1d(np.asarray(v, float))
    qiso = isometric_moments(dm)
    out = np.empty(va.size)
    for i in range(va.size):
        out[i] = steady_moments(dm.sf * va[i], dm, guess=qiso)[1] / qiso[1]
    return out if np.ndim(v) else float(out[0])
