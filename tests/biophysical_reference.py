"""An independent plain-numpy/scipy statement of the biophysical fibre equations (ISB 2025 tutorial, Part 1).

Written from the equations (docs/model.md §13), not from jumpopt.model.biophysical: the DM closure, the full
distribution on bins moving with L (with its analytic Jacobian), the thin and thick filaments and the
rate-form length constraint, integrated with scipy's Radau/BDF along a piecewise-linear length path.
"""
import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve

NAMES = ("f", "w", "k11", "k12", "k21", "k22", "J1", "J2", "JF", "kon", "koff", "kcoop", "kse", "kse0",
         "kpe", "Fpe0", "Fscale", "ps", "h", "s", "kT")


def params(bp):
    """Dict of the named parameters from the kernel's vector (only the values are shared)."""
    p = {k: float(bp[i]) for i, k in enumerate(NAMES)}
    p["gamma"] = p["s"] / 2 / p["h"]
    return p


def thin(p, non, q0, ntot, ca):
    """dNon/dt."""
    K = p["kcoop"]
    return ca * p["kon"] * (ntot - non) * (1 + K * non / ntot) - p["koff"] * (non - q0) * (1 + K * (ntot - non) / ntot)


def thick(p, drx, fxb, ntot, q0=0.0, dq0=0.0, conserving=False):
    """dDRX/dt."""
    srx = 1 - q0 - drx if conserving else 1 - drx
    r = p["J1"] * (1 + p["JF"] * max(fxb, 0) / ntot) * srx - p["J2"] * drx
    return r - dq0 if conserving else r


def ntot_of(p, L, act=1.0):
    """N_tot at cross-bridge length L."""
    return max(act * max(1 - (L / (0.5 * p["gamma"])) ** 2, 1e-5), 1e-6)


def ldot(p, vmtc, fdi, q0, fxb):
    """The B.7 length constraint (cos alpha = 1)."""
    ks = p["kse"] * max(fxb + p["kse0"], 1e-12 * p["kse0"])
    kp, kt = p["kpe"], p["kT"]
    return (vmtc * ks * kt - (ks + kp + kt) * fdi) / (ks * kt + ks * (q0 + kp) + kp * q0 + kt * q0)


def dm_rhs(p, y, vmtc, ca, act=1.0, conserving=False):
    """Derivative of [Non, Q0, Q1, Q2, DRX, L]."""
    non, q0, q1, q2, drx, L = y
    pm = q1 / max(q0, 1e-8)
    var = max(q2 / max(q0, 1e-8) - pm * pm, 1e-8)
    phi = np.zeros(3)
    for k1, k2 in ((p["k11"], p["k12"]), (p["k21"], -p["k22"])):
        e = q0 * k1 * np.exp(min(0.5 * var * k2 ** 2 - pm * k2, 100.0))
        m = pm - var * k2
        phi += (e, e * m, e * (m * m + var))
    src = drx * (non - q0) * p["f"]
    r0, r1, r2 = src - phi[0], -phi[1], src * p["w"] ** 2 - phi[2]
    fxb = q1 + p["ps"] * q0
    ld = ldot(p, vmtc, r1 + p["ps"] * r0, q0, fxb)
    nt = ntot_of(p, L, act)
    return np.array([thin(p, non, q0, nt, ca), r0, r1 + ld * q0, r2 + 2 * ld * q1,
                     thick(p, drx, fxb, nt, q0, r0, conserving), ld])


def force(p, fxb, lmtc_h):
    """Fibre force (F0)."""
    return p["Fscale"] * fxb + p["kpe"] * max(lmtc_h, 0) + p["Fpe0"]


def run_dm(bp, tb, lb, ca, drx0=1 / 11, method="Radau", rtol=1e-10, atol=1e-12, t_eval=None):
    """Integrate the DM along the path; returns (t, force, states)."""
    p = params(bp)
    g = p["gamma"]
    y = np.array([0, 0, 0, 0, drx0, lb[0] * g], float)
    ts, fs, ys = [], [], []
    for a, b, la, lz in zip(tb[:-1], tb[1:], lb[:-1], lb[1:]):
        v = (lz - la) / (b - a) * g
        te = None if t_eval is None else np.unique(t_eval[(t_eval >= a) & (t_eval <= b)])
        sol = solve_ivp(lambda t, yy, v=v: dm_rhs(p, yy, v, ca), (a, b), y, method=method, rtol=rtol, atol=atol,
                        t_eval=te, dense_output=False)
        assert sol.success, sol.message
        y = sol.y[:, -1].copy()
        if te is None:
            te, yy = sol.t, sol.y
        else:
            yy = sol.y
        for j, t in enumerate(te):
            st = yy[:, j]
            ts.append(t)
            fs.append(force(p, st[2] + p["ps"] * st[1], (la * g + v * (t - a))))
            ys.append(st)
    return np.array(ts), np.array(fs), np.array(ys)


def dm_steady(bp, ca, lmtc_h=0.0):
    """The isometric DM steady state [Non, Q0, Q1, Q2, DRX, L] by root finding (L from the force balance)."""
    p = params(bp)

    def res(z):
        non, q0, q1, q2, drx, L = z
        r = dm_rhs(p, np.array([non, q0, q1, q2, drx, L]), 0.0, ca)
        fxb = q1 + p["ps"] * q0
        lf = (p["kT"] * lmtc_h - fxb) / (p["kT"] + p["kpe"])
        return [r[0], r[1], r[2], r[3], r[4], lf - L - np.log(fxb / p["kse0"] + 1) / p["kse"]]
    return fsolve(res, [0.97, 0.63, 0.015, 0.017, 0.92, -8.4], xtol=1e-14)


def full_steady(bp, ca, lmtc_h=0.0, x=None):
    """The isometric steady state of the full model: n = a beta/g, a = DRX (Non - Q0) (continuum quadrature)."""
    p = params(bp)
    x = np.linspace(-6, 8, 140001) if x is None else x
    beta = p["f"] / (np.sqrt(2 * np.pi) * p["w"]) * np.exp(-0.5 * (x / p["w"]) ** 2)
    gx = p["k11"] * np.exp(-p["k12"] * x) + p["k21"] * np.exp(p["k22"] * x)
    shape = beta / gx
    dx = x[1] - x[0]
    m0, m1 = np.sum(shape) * dx, np.sum(x * shape) * dx

    def res(z):
        non, drx, L = z
        a = drx * (non - a_q0(z))
        return [thin(p, non, a * m0, ntot_of(p, L), ca),
                thick(p, drx, a * (m1 + p["ps"] * m0), ntot_of(p, L)),
                (p["kT"] * lmtc_h - a * (m1 + p["ps"] * m0)) / (p["kT"] + p["kpe"]) - L
                - np.log(a * (m1 + p["ps"] * m0) / p["kse0"] + 1) / p["kse"]]

    def a_q0(z):
        non, drx, _ = z
        return drx * non * m0 / (1 + drx * m0)      # Q0 = a m0 with a = drx (non - Q0)
    non, drx, L = fsolve(res, [0.97, 0.92, -8.4], xtol=1e-14)
    q0 = a_q0((non, drx, L))
    a = drx * (non - q0)
    fxb = a * (m1 + p["ps"] * m0)
    return {"Non": non, "DRX": drx, "Q0": q0, "L": L, "F": force(p, fxb, lmtc_h)}


def run_full(bp, tb, lb, ca, x0, drx0=1 / 11, rtol=1e-8, atol=1e-10, t_eval=None):
    """Integrate the full model on bins x = x0 + L - L(0) with Radau and its analytic Jacobian."""
    p = params(bp)
    g = p["gamma"]
    dx = x0[1] - x0[0]
    N = x0.size
    L_init = lb[0] * g

    def parts(y):
        non, n, drx, L = y[0], y[1:N + 1], y[N + 1], y[N + 2]
        x = x0 + (L - L_init)
        beta = p["f"] / (np.sqrt(2 * np.pi) * p["w"]) * np.exp(-0.5 * (x / p["w"]) ** 2)
        gx = p["k11"] * np.exp(np.minimum(-p["k12"] * x, 700)) + p["k21"] * np.exp(np.minimum(p["k22"] * x, 700))
        return non, n, drx, L, x, beta, gx

    def rhs(t, y, v):
        non, n, drx, L, x, beta, gx = parts(y)
        q0 = n.sum() * dx
        q1 = (x * n).sum() * dx
        nd = drx * (non - q0) * beta - gx * n
        fdi = ((x + p["ps"]) * nd).sum() * dx
        fxb = q1 + p["ps"] * q0
        ld = ldot(p, v, fdi, q0, fxb)
        nt = ntot_of(p, L)
        out = np.empty(N + 3)
        out[0] = thin(p, non, q0, nt, ca)
        out[1:N + 1] = nd
        out[N + 1] = thick(p, drx, fxb, nt)
        out[N + 2] = ld
        return out

    def jac(t, y, v):
        # analytic in n and the filament states; the dependence on L through the rates by differences
        non, n, drx, L, x, beta, gx = parts(y)
        J = np.zeros((N + 3, N + 3))
        q0 = n.sum() * dx
        K = p["kcoop"]
        nt = ntot_of(p, L)
        J[0, 0] = (ca * p["kon"] * (-(1 + K * non / nt) + (nt - non) * K / nt)
                   - p["koff"] * ((1 + K * (nt - non) / nt) - (non - q0) * K / nt))
        J[0, 1:N + 1] = p["koff"] * (1 + K * (nt - non) / nt) * dx
        J[1:N + 1, 0] = drx * beta
        J[1:N + 1, 1:N + 1] = -np.outer(drx * beta, np.full(N, dx))
        J[np.arange(1, N + 1), np.arange(1, N + 1)] -= gx
        J[1:N + 1, N + 1] = (non - q0) * beta
        f0 = rhs(t, y, v)
        # rows of DRX and L and the column of L: forward differences (cheap, N + 3 long)
        for j in (N + 1, N + 2):
            yy = y.copy()
            h = 1e-7 * max(abs(y[j]), 1e-3)
            yy[j] += h
            J[:, j] = (rhs(t, yy, v) - f0) / h
        # DRX row in n (through F_XB+)
        xp = x + p["ps"]
        if ((xp * n).sum() * dx) > 0:
            J[N + 1, 1:N + 1] = p["J1"] * p["JF"] / nt * (1 - drx) * xp * dx
        J[N + 1, 0] = 0.0
        # L row in n and Non: L' = ldot(q0, F_XB, F'_iso), each linear in n
        fxb = (xp * n).sum() * dx
        nd = drx * (non - q0) * beta - gx * n
        fdi = (xp * nd).sum() * dx
        d = [0.0, 0.0, 0.0]
        for k, (a0, a1, a2) in enumerate(((1e-7, 0, 0), (0, 1e-7, 0), (0, 0, 1e-7))):
            d[k] = (ldot(p, v, fdi + a2, q0 + a0, fxb + a1) - ldot(p, v, fdi - a2, q0 - a0, fxb - a1)) / 2e-7
        dfdi_dn = -drx * dx * dx * (xp * beta).sum() - xp * gx * dx
        J[N + 2, 1:N + 1] = d[0] * dx + d[1] * xp * dx + d[2] * dfdi_dn
        J[N + 2, 0] = d[2] * drx * (xp * beta).sum() * dx
        return J

    y = np.zeros(N + 3)
    y[N + 1] = drx0
    y[N + 2] = L_init
    ts, fs, ys = [], [], []
    for a, b, la, lz in zip(tb[:-1], tb[1:], lb[:-1], lb[1:]):
        v = (lz - la) / (b - a) * g
        te = None if t_eval is None else np.unique(t_eval[(t_eval >= a) & (t_eval <= b)])
        sol = solve_ivp(rhs, (a, b), y, method="Radau", rtol=rtol, atol=atol, t_eval=te, args=(v,),
                        jac=lambda t, yy, vv: jac(t, yy, vv))
        assert sol.success, sol.message
        y = sol.y[:, -1].copy()
        for j, t in enumerate(sol.t):
            st = sol.y[:, j]
            _, n, _, _, x, _, _ = parts(st)
            fxb = ((x + p["ps"]) * n).sum() * dx
            ts.append(t)
            fs.append(force(p, fxb, la * g + v * (t - a)))
            ys.append(st[[0, N + 1, N + 2]])
    return np.array(ts), np.array(fs), np.array(ys)
