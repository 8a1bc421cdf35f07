"""Compiled fibre-task kernels: a per-muscle CE composed with an integrator under a prescribed length.

The length path is piecewise linear: breakpoints tb (s) and lb (L0), constant velocity in between; steps never
cross a breakpoint. Two drivers (docs/model.md §13.7-13.8):
- `ros23`: any CE given as a MUSCLE_RHS function, integrated by the L-stable Rosenbrock 2(3) pair of Shampine
  & Reichelt (1997, SIAM J Sci Comput 18:1, the method of MATLAB's ode23s) with a finite-difference Jacobian;
- `full_run`: the biophysical full distribution on bins moving with the filaments (a window of a fixed
  buffer), advanced by a split step: backward-Euler quadratic N_on, exact DRX, exact exponential per bin,
  the length L from force balance (algebraic), with one corrector pass.
Rows of `rec`: t, l, v, force, then the CE's diagnostics. info: status, steps, rejected, rhs calls, rows.
"""
import math

import numpy as np
from numba import njit

from ..model import (
    biophysical as B,
    numba_cache,  # noqa: F401  (before any cached @njit; docs/model.md §8)
)
from .ce import CP_CONSERVING

I_STATUS, I_STEPS, I_REJECTED, I_RHS, I_ROWS, I_MAX_NON_NTOT, I_MIN_NON_Q0, I_WMAX = range(8)
N_INFO = 8
ST_OK, ST_REC_FULL, ST_STEP_CAP, ST_GRID_EXHAUSTED, ST_NON_FINITE = range(5)
RDIAG = 4            # first diagnostics column of rec
D_ROS = 1.0 / (2.0 + math.sqrt(2.0))
E32 = 6.0 + math.sqrt(2.0)


@njit(cache=True)
def lu_factor(a, piv):
    """In-place LU with partial pivoting of a small dense matrix."""
    n = a.shape[0]
    for k in range(n):
        p = k
        for i in range(k + 1, n):
            if abs(a[i, k]) > abs(a[p, k]):
                p = i
        piv[k] = p
        if p != k:
            for j in range(n):
                a[k, j], a[p, j] = a[p, j], a[k, j]
        if a[k, k] == 0.0:
            a[k, k] = 1e-300
        for i in range(k + 1, n):
            a[i, k] /= a[k, k]
            for j in range(k + 1, n):
                a[i, j] -= a[i, k] * a[k, j]


@njit(cache=True)
def lu_solve(a, piv, b):
    """Solve in place with the factors of lu_factor."""
    n = a.shape[0]
    for k in range(n):
        p = piv[k]
        if p != k:
            b[k], b[p] = b[p], b[k]
    for i in range(n):
        for j in range(i):
            b[i] -= a[i, j] * b[j]
    for i in range(n - 1, -1, -1):
        for j in range(i + 1, n):
            b[i] -= a[i, j] * b[j]
        b[i] /= a[i, i]


@njit(cache=True)
def put_row(rec, k, t, l, v, force, out):
    """Store one trajectory row."""
    rec[k, 0], rec[k, 1], rec[k, 2], rec[k, 3] = t, l, v, force
    for j in range(out.size):
        rec[k, RDIAG + j] = out[j]


@njit(cache=True)
def ros23(rhs, y0, tb, lb, drive, cp, nout, rtol, atol, hmax, max_steps, rec, info):
    """Integrate one CE along the length path with ode23s (Shampine & Reichelt 1997); rows at every step."""
    n = y0.size
    y = y0.copy()
    f0 = np.empty(n)
    f1 = np.empty(n)
    f2 = np.empty(n)
    ft = np.empty(n)
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    yt = np.empty(n)
    ynew = np.empty(n)
    W = np.empty((n, n))
    piv = np.empty(n, dtype=np.int64)
    out = np.empty(nout)
    scratch = np.empty(nout)
    nrhs = 0
    steps = 0
    rejected = 0
    row = 0
    h = 1e-5
    status = ST_OK
    for seg in range(tb.size - 1):
        ta, tz = tb[seg], tb[seg + 1]
        v = (lb[seg + 1] - lb[seg]) / (tz - ta) if tz > ta else 0.0
        t = ta
        force = rhs(t, y, lb[seg], v, drive, cp, f0, out)
        nrhs += 1
        if row >= rec.shape[0]:
            status = ST_REC_FULL
            break
        put_row(rec, row, t, lb[seg], v, force, out)
        row += 1
        h = min(h, hmax)
        while t < tz and status == ST_OK:
            if steps + rejected >= max_steps:
                status = ST_STEP_CAP
                break
            last = t + h >= tz - 1e-12 * max(1.0, abs(tz))
            hs = tz - t if last else h
            l0 = lb[seg] + v * (t - ta)
            # Jacobian by forward differences, time derivative through l(t)
            for j in range(n):
                yt[:] = y
                dj = 1e-7 * max(abs(y[j]), 1e-3)
                yt[j] += dj
                rhs(t, yt, l0, v, drive, cp, ft, scratch)
                for i in range(n):
                    W[i, j] = -hs * D_ROS * (ft[i] - f0[i]) / dj
                W[j, j] += 1.0
            nrhs += n
            dt_fd = 1e-7 * max(abs(t), 1e-3)
            rhs(t + dt_fd, y, l0 + v * dt_fd, v, drive, cp, ft, scratch)
            nrhs += 1
            for i in range(n):
                ft[i] = (ft[i] - f0[i]) / dt_fd
            lu_factor(W, piv)
            for i in range(n):
                k1[i] = f0[i] + hs * D_ROS * ft[i]
            lu_solve(W, piv, k1)
            for i in range(n):
                yt[i] = y[i] + 0.5 * hs * k1[i]
            rhs(t + 0.5 * hs, yt, l0 + 0.5 * hs * v, v, drive, cp, f1, scratch)
            for i in range(n):
                k2[i] = f1[i] - k1[i]
            lu_solve(W, piv, k2)
            for i in range(n):
                k2[i] += k1[i]
                ynew[i] = y[i] + hs * k2[i]
            t1 = tz if last else t + hs
            l1 = lb[seg + 1] if last else l0 + hs * v
            force1 = rhs(t1, ynew, l1, v, drive, cp, f2, out)
            for i in range(n):
                k3[i] = f2[i] - E32 * (k2[i] - f1[i]) - 2.0 * (k1[i] - f0[i]) + hs * D_ROS * ft[i]
            lu_solve(W, piv, k3)
            nrhs += 2
            err = 0.0
            finite = True
            for i in range(n):
                e = hs / 6.0 * (k1[i] - 2.0 * k2[i] + k3[i])
                sc = atol + rtol * max(abs(y[i]), abs(ynew[i]))
                err = max(err, abs(e) / sc)
                if not math.isfinite(ynew[i]):
                    finite = False
            if not finite or not math.isfinite(err):
                if hs < 1e-14:
                    status = ST_NON_FINITE
                    break
                h = 0.1 * hs
                rejected += 1
                continue
            if err <= 1.0:
                t = t1
                y[:] = ynew
                f0[:] = f2
                steps += 1
                if row >= rec.shape[0]:
                    status = ST_REC_FULL
                    break
                put_row(rec, row, t, l1, v, force1, out)
                row += 1
                fac = 5.0 if err == 0.0 else min(5.0, max(0.2, 0.8 * err ** (-1.0 / 3.0)))
                h = min(hmax, hs * fac) if not last else max(h, min(hmax, hs * fac))
            else:
                rejected += 1
                h = hs * max(0.2, 0.8 * err ** (-1.0 / 3.0))
        if status != ST_OK:
            break
    info[I_STATUS], info[I_STEPS], info[I_REJECTED], info[I_RHS], info[I_ROWS] = status, steps, rejected, nrhs, row
    return y


# ---------------------------------------------------------------------------------------------------
# full distribution (B.3 with D.1-D.4)

@njit(cache=True)
def bins_update(n_old, n_new, k_lo, k_hi, x_lo, dx, s_mid, a_bar, dt, f, w, k11, k12, k21, k22):
    """Exact exponential update of bins k_lo..k_hi for frozen source a_bar and rates at x = x0 + s_mid (D.3)."""
    for k in range(k_lo, k_hi + 1):
        x = x_lo + k * dx + s_mid
        kk = B.detachment(x, k11, k12, k21, k22)
        src = a_bar * B.attachment(x, f, w)
        e = math.exp(-kk * dt)
        inf = src / kk
        n_new[k] = inf + (n_old[k] - inf) * e
        if n_new[k] < 1e-300:
            n_new[k] = 0.0


@njit(cache=True)
def bin_moments(n, k_lo, k_hi, x_lo, dx, s, ps):
    """(Q0, Q1, Q2, fa): sums over the window times dx at x = x0 + s; fa = sum (x0 + ps) n dx."""
    q0 = 0.0
    q1 = 0.0
    q2 = 0.0
    fa = 0.0
    for k in range(k_lo, k_hi + 1):
        x0 = x_lo + k * dx
        x = x0 + s
        q0 += n[k]
        q1 += x * n[k]
        q2 += x * x * n[k]
        fa += (x0 + ps) * n[k]
    return q0 * dx, q1 * dx, q2 * dx, fa * dx


@njit(cache=True)
def full_run(tb, lb, drive, cp, n0, x_lo, dx, x_sup, drop, seg_dt, rec_dt, state0, rec, info):
    """The full biophysical model along the length path with the split step (docs/model.md §13.8); steps seg_dt[k] in
    segment k, rows every rec_dt (and at every breakpoint)."""
    g = cp[B.BP_GAMMA]
    f, w, k11, k12, k21, k22 = cp[B.BP_F], cp[B.BP_W], cp[B.BP_K11], cp[B.BP_K12], cp[B.BP_K21], cp[B.BP_K22]
    kon, koff, kc = cp[B.BP_KON], cp[B.BP_KOFF], cp[B.BP_KCOOP]
    j1, j2, jf = cp[B.BP_J1], cp[B.BP_J2], cp[B.BP_JF]
    kse, kse0, kpe, kT, ps, fs = cp[B.BP_KSE], cp[B.BP_KSE0], cp[B.BP_KPE], cp[B.BP_KT], cp[B.BP_PS], cp[B.BP_FSCALE]
    conserving = cp[CP_CONSERVING] != 0.0
    act, ca = drive[0], drive[1]
    nb = n0.size
    n = n0.copy()
    nn = n0.copy()
    non, drx, L = state0[0], state0[1], state0[2]
    L_init = state0[3]                       # bins: x = x0 + (L - L_init)
    # initial window: bins with n > 0 and the support
    k_lo, k_hi = nb, -1
    for k in range(nb):
        if n[k] > 0.0:
            k_lo = min(k_lo, k)
            k_hi = max(k_hi, k)
    q0, q1, q2, fa = bin_moments(n, max(k_lo, 0), k_hi, x_lo, dx, L - L_init, ps) if k_hi >= 0 else (0., 0., 0., 0.)
    fxb = q1 + ps * q0
    out = np.empty(8)
    row = 0
    steps = 0
    status = ST_OK
    max_non_ntot = -np.inf
    min_non_q0 = np.inf
    wmax = 0
    ld = 0.0
    for seg in range(tb.size - 1):
        ta, tz = tb[seg], tb[seg + 1]
        v = (lb[seg + 1] - lb[seg]) / (tz - ta) if tz > ta else 0.0
        nsteps = max(1, int(math.ceil((tz - ta) / seg_dt[seg] - 1e-9)))
        h = (tz - ta) / nsteps
        rec_every = max(1, int(round(rec_dt / h)))
        for i in range(nsteps + 1):
            t = ta + i * h
            lm = (lb[seg] + v * (t - ta)) * g
            ntot = B.n_total(act, B.overlap(L, g))
            if i == 0 or i == nsteps or i % rec_every == 0:
                if row >= rec.shape[0]:
                    status = ST_REC_FULL
                    break
                out[0], out[1], out[2], out[3], out[4], out[5], out[6], out[7] = non, drx, q0, q1, q2, ntot, L, 0.0
                put_row(rec, row, t, lm / g, v, fs * fxb + B.passive_force(lm, kpe, cp[B.BP_FPE0]), out)
                row += 1
            max_non_ntot = max(max_non_ntot, non - ntot)
            min_non_q0 = min(min_non_q0, non - q0)
            if i == nsteps:
                break
            lm1 = lm + h * v * g
            # window: the support of beta over the step, plus the bins still holding n
            s0 = L - L_init
            s_pred = s0 + h * ld
            a_lo = int(math.floor((-x_sup - max(s0, s_pred) - x_lo) / dx)) - 1
            a_hi = int(math.ceil((x_sup - min(s0, s_pred) - x_lo) / dx)) + 1
            if a_lo < 0 or a_hi >= nb:
                status = ST_GRID_EXHAUSTED
                break
            if k_hi < k_lo:
                k_lo, k_hi = a_lo, a_hi
            else:
                k_lo, k_hi = min(k_lo, a_lo), max(k_hi, a_hi)
            wmax = max(wmax, k_hi - k_lo + 1)
            a0 = drx * (non - q0)
            # predictor (coefficients frozen at t), then one corrector with step means
            q0m, fm, s_mid, L1 = q0, fxb, s0 + 0.5 * h * ld, L
            non1, drx1, q0n, q1n, q2n, fan = non, drx, q0, q1, q2, fa
            for _ in range(2):
                ntm = B.n_total(act, B.overlap(L_init + s_mid, g))
                non1 = B.thin_step(non, q0m, ntm, ca, kon, koff, kc, h)
                dq0 = (q0n - q0) / h
                drx1 = B.thick_step(drx, q0m, dq0, fm, ntm, j1, j2, jf, conserving, h)
                a1 = drx1 * (non1 - q0n)
                bins_update(n, nn, k_lo, k_hi, x_lo, dx, s_mid, 0.5 * (a0 + a1), h, f, w, k11, k12, k21, k22)
                m0, _, _, fa_new = bin_moments(nn, k_lo, k_hi, x_lo, dx, 0.0, ps)
                # L from force balance: F_XB = fa - Q0 L_init + Q0 L
                L1 = B.solve_length(lm1, fa_new - m0 * L_init, m0, kse, kse0, kpe, kT, L + h * ld)
                q0n, q1n, q2n, fan = bin_moments(nn, k_lo, k_hi, x_lo, dx, L1 - L_init, ps)
                q0m = 0.5 * (q0 + q0n)
                fm = 0.5 * (fxb + q1n + ps * q0n)
                s_mid = 0.5 * (L + L1) - L_init
            ld = (L1 - L) / h
            non, drx, L = non1, drx1, L1
            q0, q1, q2, fa = q0n, q1n, q2n, fan
            fxb = q1 + ps * q0
            for k in range(k_lo, k_hi + 1):
                n[k] = nn[k]
            # shrink the window from both ends: outside the support and below drop * max n
            nmax = 0.0
            for k in range(k_lo, k_hi + 1):
                nmax = max(nmax, n[k])
            thr = drop * nmax
            s_now = L - L_init
            while k_lo < k_hi and n[k_lo] <= thr and x_lo + k_lo * dx + s_now < -x_sup:
                n[k_lo] = 0.0
                k_lo += 1
            while k_hi > k_lo and n[k_hi] <= thr and x_lo + k_hi * dx + s_now > x_sup:
                n[k_hi] = 0.0
                k_hi -= 1
            steps += 1
            if not math.isfinite(L) or not math.isfinite(q0):
                status = ST_NON_FINITE
                break
        if status != ST_OK:
            break
    info[I_STATUS], info[I_STEPS], info[I_ROWS] = status, steps, row
    info[I_MAX_NON_NTOT], info[I_MIN_NON_Q0], info[I_WMAX] = max_non_ntot, min_non_q0, wmax
    return n
