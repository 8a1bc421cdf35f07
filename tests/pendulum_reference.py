"""Independent statement of the pendulum release (plain numpy/scipy; docs/model.md §15), for the tests.

Written from the equations, not from jumpopt.pendulum: the FMM spline by its second-derivative form (third
derivative at each end equal to that of the cubic through the end four knots, solved densely), body positions
by explicit frame composition, M(theta) and G(theta) by central differences of positions and potential, moment
arms by central differences of the path length with the active point set frozen, the muscles written out again.
Integrated with scipy's Radau (Hill) or BDF (biophysical).
"""
from __future__ import annotations

import math
import tomllib

import numpy as np
from scipy.integrate import solve_ivp

from jumpopt.pendulum.geometry import DATA


class Spline:
    """Cubic spline with FMM end conditions and linear extrapolation."""

    def __init__(self, x, y):
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        n = x.size
        h = np.diff(x)
        A = np.zeros((n, n))
        r = np.zeros(n)
        for i in range(1, n - 1):
            A[i, i - 1], A[i, i], A[i, i + 1] = h[i - 1], 2 * (h[i - 1] + h[i]), h[i]
            r[i] = 6 * ((y[i + 1] - y[i]) / h[i] - (y[i] - y[i - 1]) / h[i - 1])

        def dd3(xs, ys):
            """Third divided difference."""
            d1 = np.diff(ys) / np.diff(xs)
            d2 = np.diff(d1) / (xs[2:] - xs[:-2])
            return (d2[1] - d2[0]) / (xs[3] - xs[0])
        A[0, 0], A[0, 1], r[0] = -1 / h[0], 1 / h[0], 6 * dd3(x[:4], y[:4])
        A[-1, -2], A[-1, -1], r[-1] = -1 / h[-1], 1 / h[-1], 6 * dd3(x[-4:], y[-4:])
        self.x, self.y, self.s = x, y, np.linalg.solve(A, r)
        self.slope0 = self._d(0, x[0])
        self.slope1 = self._d(n - 2, x[-1])

    def _d(self, i, t):
        """Derivative on interval i."""
        x, y, s = self.x, self.y, self.s
        h = x[i + 1] - x[i]
        a, b = (x[i + 1] - t) / h, (t - x[i]) / h
        return (y[i + 1] - y[i]) / h + h * (-(3 * a * a - 1) * s[i] + (3 * b * b - 1) * s[i + 1]) / 6

    def __call__(self, t):
        x, y, s = self.x, self.y, self.s
        if t <= x[0]:
            return y[0] + self.slope0 * (t - x[0])
        if t >= x[-1]:
            return y[-1] + self.slope1 * (t - x[-1])
        i = min(int(np.searchsorted(x, t, side="right")) - 1, x.size - 2)
        h = x[i + 1] - x[i]
        a, b = (x[i + 1] - t) / h, (t - x[i]) / h
        return a * y[i] + b * y[i + 1] + ((a ** 3 - a) * s[i] + (b ** 3 - b) * s[i + 1]) * h * h / 6


def R(a, v):
    """Rotate the first two components of v by a about z."""
    c, s = math.cos(a), math.sin(a)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])


class Leg:
    """Positions, inertia, gravity and muscle paths of the leg file."""

    def __init__(self):
        d = tomllib.loads(DATA.read_text())
        self.d = d
        self.sp = {k: Spline(v["x"], v["y"]) for k, v in d["couplers"].items()}
        mv = d["moving"]
        for k in ("rf_x", "rf_y", "vi_x", "vi_y"):
            self.sp[k] = Spline(mv["x"], mv[k])
        fr = d["frames"]
        self.P = np.array(fr["pelvis_origin"])
        self.H = self.P + np.array(fr["hip"])
        self.fa, self.ta, self.g = fr["femur_angle"], fr["tibia_angle"], fr["gravity"]
        self.talus = np.array(fr["talus"])
        self.calcn = self.talus + np.array(fr["calcn"])
        self.toes = self.calcn + np.array(fr["toes"])
        self.muscles = d["muscles"]

    def knee(self, th):
        """Tibia origin in ground."""
        return self.H + R(self.fa, np.array([self.sp["tib_tx"](th), self.sp["tib_ty"](th), 0.0]))

    def bodies(self, th):
        """[(mass, COM position, rotation angle, izz)] of the moving bodies."""
        K = self.knee(th)
        at = self.ta + th
        b = self.d["bodies"]
        out = []
        for name, origin in (("tibia", 0 * self.talus), ("talus", self.talus), ("calcn", self.calcn),
                             ("toes", self.toes)):
            out.append((b[name]["mass"], K + R(at, origin + np.array(b[name]["com"])), at, b[name]["izz"]))
        pat = K + R(at, np.array([self.sp["pat_tx"](th), self.sp["pat_ty"](th), 0.0]))
        out.append((b["patella"]["mass"], pat, at + self.sp["pat_angle"](th), b["patella"]["izz"]))
        return out

    def inertia(self, th, h=1e-4):
        """M(theta) from central differences of positions and angles."""
        bp, bm = self.bodies(th + h), self.bodies(th - h)
        M = 0.0
        for (m, rp, ap, I), (_, rm, am, _) in zip(bp, bm):
            dr = (rp - rm) / (2 * h)
            M += m * (dr[0] ** 2 + dr[1] ** 2) + I * ((ap - am) / (2 * h)) ** 2
        return M

    def potential(self, th):
        """V(theta) = g sum m y."""
        return self.g * sum(m * r[1] for m, r, _, _ in self.bodies(th))

    def point(self, th, pt):
        """Ground position of a path point."""
        body = pt[0]
        p = np.array(pt[1:4], float)
        if body == "pelvis":
            return self.P + p
        if body == "femur":
            return self.H + R(self.fa, p)
        K = self.knee(th)
        at = self.ta + th
        if body == "tibia":
            return K + R(at, p)
        if body == "calcn":
            return K + R(at, self.calcn + p)
        key = "rf" if body == "tibia_rf" else "vi"
        q = np.array([self.sp[f"{key}_x"](th), self.sp[f"{key}_y"](th), self.d["moving"][f"{key}_z"]])
        return K + R(at, q)

    def length(self, m, th, active_at=None):
        """Path length of muscle m at th with the point set active at `active_at` (default th)."""
        sel = th if active_at is None else active_at
        pts = [self.point(th, p) for p in self.muscles[m]["points"] if len(p) == 4 or p[4] <= sel <= p[5]]
        return sum(np.linalg.norm(b - a) for a, b in zip(pts[:-1], pts[1:]))

    def path(self, m, th, h=1e-5):
        """(l, dl/dtheta), frozen active set."""
        return self.length(m, th), (self.length(m, th + h, th) - self.length(m, th - h, th)) / (2 * h)


def fl(l):
    """Active force-length (three Gaussians)."""
    b = ((0.81448348, 1.05503343, 0.16238457, 0.06330345), (0.43300498, 0.71677541, -0.02994712, 0.20035685),
         (0.1, 1.0, 0.5 * math.sqrt(0.5), 0.0))
    return sum(b1 * math.exp(-0.5 * ((l - b2) / (b3 + b4 * l)) ** 2) for b1, b2, b3, b4 in b)


def fpe(l):
    """Passive force, and its stiffness."""
    e = math.exp(4.0) - 1.0
    x = math.exp(min(4 * (l - 1) / 0.6, 700.0))          # clipped: Newton iterates may wander far
    return (x - math.exp(4 * (0.2 - 1) / 0.6)) / e, 4 / (0.6 * e) * x


def geometry(fse, lmt, mus):
    """(l~M, cos alpha, F_M) of a muscle."""
    lmo, lts, a0 = mus["lmo"], mus["lts"], mus["alpha0"]
    w = lmt - lts * (1 + max(fse, 0) / 35.0)
    lm = math.hypot(lmo * math.sin(a0), w)
    return lm / lmo, w / lm, max(max(fse, 0) * lm / w - fpe(lm / lmo)[0], 0.0)


def hill_rate(fse, lmt, vmt, a, mus, vmax=10.0):
    """dfse/dt of the Hill muscle (De Groote 2016 inverse force-velocity)."""
    lm, ca, fm = geometry(fse, lmt, mus)
    arg = float(np.clip((fm / (a * fl(lm)) - 0.88564) / -0.31832, -50, 50))
    v = min((math.sinh(arg) + 0.37412) / -8.14916, 1.0) * vmax * mus["lmo"]
    return 35.0 * (vmt - v / ca) / mus["lts"]


def dm_rate(s, lmt, vmt, a, mus, p, ks=100.0):
    """Rates of [fse, Q0, Q2, Non, DRX] of the biophysical DM whole muscle (tutorial, non-conserving)."""
    fse, q0, q2, non, drx = s
    lm, ca, fm = geometry(fse, lmt, mus)
    gam = 0.5 * p["s"] / p["h"]
    Fs = p["Fscale"]
    q1 = fm / Fs - q0
    nt = max(a * fl(lm), 1e-6)
    mean = q1 / max(q0, 1e-8)
    var = max(q2 / max(q0, 1e-8) - mean ** 2, 1e-8)
    phi = np.zeros(3)
    for k1, k2 in ((p["k11"], p["k12"]), (p["k21"], -p["k22"])):
        E = q0 * k1 * math.exp(min(var * k2 * k2 / 2 - mean * k2, 100.0))
        mm = mean - var * k2
        phi += E * np.array([1.0, mm, mm * mm + var])
    att = drx * (non - q0) * p["f"]
    dq0, dq1, dq2 = att - phi[0], -phi[1], att * p["w"] ** 2 - phi[2]
    fdot = dq1 + dq0
    kT = 35.0 * mus["lmo"] / mus["lts"] / (Fs * gam)
    kP = fpe(lm)[1] / (Fs * gam)
    vx = vmt / mus["lmo"] * gam
    c2 = ca * ca
    Ld = (ca * vx * ks * kT - (c2 * (ks + kP) + kT) * fdot) / (ks * kT + c2 * (ks * (q0 + kP) + kP * q0) + kT * q0)
    K = p["kcoop"]
    jon = p["kon"] * (nt - non) * (1 + K * non / nt)
    joff = p["koff"] * (non - q0) * (1 + K * (nt - non) / nt)
    fxb = max(q1 + q0, 0.0)
    ddrx = p["J1"] * (1 + p["JF"] * fxb / nt) * (1 - drx) - p["J2"] * drx
    dfse = 35.0 * (vmt - Ld / gam * mus["lmo"] / ca) / mus["lts"]
    return [dfse, dq0, dq2 + 2 * Ld * q1, jon - joff, ddrx]


def release(y0, ce, a, T=5.0, params=None, rtol=1e-9, atol=1e-11, t_eval=None, method="Radau"):
    """Integrate the free swing from state y0 (jumpopt's layout) with Radau or BDF: the scipy solution object.

    Use BDF for the biophysical muscle (docs/model.md §15.11): with Radau the length constraint overflows in its
    Newton iterates and the steps collapse (t = 0.243 s, TD, premovement); BDF runs the 5 s with no overflow.
    """
    leg = Leg()
    nst = 1 if ce == "hill" else 5
    h = 1e-4

    cache = {}

    def skeleton(th):
        """Paths, M, M' and G at th (memoised: the Jacobian's columns share theta)."""
        if th not in cache:
            if len(cache) > 64:
                cache.clear()
            paths = [leg.path(m, th) for m in range(5)]
            M = leg.inertia(th)
            M1 = (leg.inertia(th + h) - leg.inertia(th - h)) / (2 * h)
            G = -(leg.potential(th + h) - leg.potential(th - h)) / (2 * h)
            cache[th] = paths, M, M1, G
        return cache[th]

    def f(t, y):
        th, om = y[0], y[1]
        dy = np.zeros_like(y)
        torque = 0.0
        paths, M, M1, G = skeleton(float(th))
        for m, mus in enumerate(leg.muscles):
            l, dl = paths[m]
            i = 2 + nst * m
            if ce == "hill":
                dy[i] = hill_rate(y[i], l, dl * om, a, mus)
            else:
                dy[i:i + 5] = dm_rate(y[i:i + 5], l, dl * om, a, mus, params)
            torque -= max(y[i], 0.0) * mus["fmax"] * dl
        dy[0] = om
        dy[1] = (G + torque - 0.5 * M1 * om * om) / M
        return dy
    n = len(y0)
    S = np.zeros((n, n), int)
    S[0, 1] = S[1, :] = 1
    for m in range(5):
        i = 2 + nst * m
        S[i:i + nst, i:i + nst] = 1
        S[i:i + nst, :2] = 1
    return solve_ivp(f, (0.0, T), np.asarray(y0, float), method=method, rtol=rtol, atol=atol, jac_sparsity=S,
                     dense_output=True, t_eval=t_eval)
