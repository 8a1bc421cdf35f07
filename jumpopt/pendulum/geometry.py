"""The pendulum leg: one-DOF skeleton and muscle paths as pure functions of the knee angle (docs/model.md §15.1-15.3).

OpenSim leg39 of the ISB 2025 tutorial (Part 2, Example 1) with pelvis and femur welded and the knee angle theta
the only coordinate; tib_tx, tib_ty, pat_tx, pat_ty and pat_angle follow theta through SimmSplines, which are
Forsythe-Malcolm-Moler cubic splines (Forsythe, Malcolm & Moler 1977, Computer Methods for Mathematical
Computations, `spline`/`seval`) extrapolated linearly. Everything is packed into one float array `gp` (layout
below) so that the compiled kernel reads it without Python objects. Units: m, kg, rad, N.
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
from numba import njit

from ..errors import ConfigError
from ..model import numba_cache  # noqa: F401  (before any cached @njit; docs/model.md §8)

DATA = Path(__file__).resolve().parents[1] / "data" / "pendulum_leg.toml"
MUSCLES = ("bifemlh", "bifemsh", "rect_fem", "vas_int", "med_gas")
NMP = len(MUSCLES)
COUPLERS = ("tib_tx", "tib_ty", "pat_tx", "pat_ty", "pat_angle")
S_TX, S_TY, S_PTX, S_PTY, S_PA, S_RFX, S_RFY, S_VIX, S_VIY = range(9)
NS = 9
NK = 17                                   # most knots of any spline
SPL = 1 + 5 * NK                          # per spline: n, x, a, b, c, d
BODY_CODES = {"pelvis": 0, "femur": 1, "tibia": 2, "calcn": 3, "tibia_rf": 4, "tibia_vi": 5}
NPT = 4                                   # most path points of a muscle
PF = 7                                    # per point: body, x, y, z, lo, hi, used
# scalar block after the splines
(B_PX, B_PY, B_HX, B_HY, B_HZ, B_FEMUR, B_TIBIA, B_G, B_PAT_M, B_PAT_I, B_CX, B_CY, B_CZ, B_RFZ, B_VIZ,
 B_OFF) = range(16)                       # B_OFF..B_OFF+4: additive offsets of the five couplers
B_RIGID = B_OFF + 5                       # 4 bodies x (m, cx, cy, izz) in the tibia frame
NB_RIGID = 4
N_SCALARS = B_RIGID + 4 * NB_RIGID
G_SCAL = NS * SPL
G_PATH = G_SCAL + N_SCALARS
N_GP = G_PATH + NMP * NPT * PF


def fmm_coefficients(x, y):
    """Forsythe-Malcolm-Moler cubic spline coefficients (b, c, d) of y(x) = y_i + b dx + c dx^2 + d dx^3."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    n = x.size
    b, c, d = np.zeros(n), np.zeros(n), np.zeros(n)
    if n < 2:
        raise ValueError("a spline needs at least two knots")
    if n == 2:
        b[:] = (y[1] - y[0]) / (x[1] - x[0])
        return b, c, d
    d[0] = x[1] - x[0]
    c[1] = (y[1] - y[0]) / d[0]
    for i in range(1, n - 1):
        d[i] = x[i + 1] - x[i]
        b[i] = 2.0 * (d[i - 1] + d[i])
        c[i + 1] = (y[i + 1] - y[i]) / d[i]
        c[i] = c[i + 1] - c[i]
    b[0] = -d[0]
    b[n - 1] = -d[n - 2]
    c[0] = c[n - 1] = 0.0
    if n > 3:
        c[0] = c[2] / (x[3] - x[1]) - c[1] / (x[2] - x[0])
        c[n - 1] = c[n - 2] / (x[n - 1] - x[n - 3]) - c[n - 3] / (x[n - 2] - x[n - 4])
        c[0] = c[0] * d[0] ** 2 / (x[3] - x[0])
        c[n - 1] = -c[n - 1] * d[n - 2] ** 2 / (x[n - 1] - x[n - 4])
    for i in range(1, n):
        t = d[i - 1] / b[i - 1]
        b[i] -= t * d[i - 1]
        c[i] -= t * c[i - 1]
    c[n - 1] /= b[n - 1]
    for i in range(n - 2, -1, -1):
        c[i] = (c[i] - d[i] * c[i + 1]) / b[i]
    b[n - 1] = (y[n - 1] - y[n - 2]) / d[n - 2] + d[n - 2] * (c[n - 2] + 2.0 * c[n - 1])
    for i in range(n - 1):
        b[i] = (y[i + 1] - y[i]) / d[i] - d[i] * (c[i + 1] + 2.0 * c[i])
        d[i] = (c[i + 1] - c[i]) / d[i]
        c[i] = 3.0 * c[i]
    c[n - 1] = 3.0 * c[n - 1]
    d[n - 1] = d[n - 2]
    return b, c, d


@njit(cache=True)
def spline(gp, s, x):
    """(y, dy/dx, d2y/dx2) of packed spline s at x; linear extrapolation with the end slopes outside the knots."""
    o = s * SPL
    n = int(gp[o])
    xs = o + 1
    a = xs + NK
    b = a + NK
    c = b + NK
    d = c + NK
    if x <= gp[xs]:
        return gp[a] + gp[b] * (x - gp[xs]), gp[b], 0.0
    if x >= gp[xs + n - 1]:
        return gp[a + n - 1] + gp[b + n - 1] * (x - gp[xs + n - 1]), gp[b + n - 1], 0.0
    i = 0
    while i < n - 2 and x >= gp[xs + i + 1]:
        i += 1
    h = x - gp[xs + i]
    return (gp[a + i] + h * (gp[b + i] + h * (gp[c + i] + h * gp[d + i])),
            gp[b + i] + h * (2.0 * gp[c + i] + 3.0 * h * gp[d + i]), 2.0 * gp[c + i] + 6.0 * h * gp[d + i])


@njit(cache=True)
def coupler(gp, s, theta):
    """A coupled coordinate (value, d/dtheta, d2/dtheta2), with its additive offset (docs/model.md §15.1)."""
    y, y1, y2 = spline(gp, s, theta)
    return y + gp[G_SCAL + B_OFF + s], y1, y2


@njit(cache=True)
def rot(ang, x, y):
    """R(ang) (x, y): rotation about z."""
    c, s = math.cos(ang), math.sin(ang)
    return c * x - s * y, s * x + c * y


@njit(cache=True)
def knee(gp, theta):
    """Tibia origin K and its first and second theta-derivatives (ground x, y), R_F (tx, ty) from the hip."""
    q = G_SCAL
    tx, tx1, tx2 = coupler(gp, S_TX, theta)
    ty, ty1, ty2 = coupler(gp, S_TY, theta)
    fa = gp[q + B_FEMUR]
    kx, ky = rot(fa, tx, ty)
    k1x, k1y = rot(fa, tx1, ty1)
    k2x, k2y = rot(fa, tx2, ty2)
    hx, hy = gp[q + B_PX] + gp[q + B_HX], gp[q + B_PY] + gp[q + B_HY]
    return hx + kx, hy + ky, k1x, k1y, k2x, k2y


@njit(cache=True)
def mass_gravity(gp, theta):
    """(M, dM/dtheta, G): generalised inertia (kg m^2) and gravity torque (N m) of shank, foot and patella (§15.1).

    M = sum_b m_b |dr_b/dtheta|^2 + Izz_b (dpsi_b/dtheta)^2 and G = -dV/dtheta, V = g sum_b m_b y_b.
    """
    q = G_SCAL
    _, _, k1x, k1y, k2x, k2y = knee(gp, theta)
    at = gp[q + B_TIBIA] + theta
    g = gp[q + B_G]
    M = 0.0
    M1 = 0.0
    G = 0.0
    for b in range(NB_RIGID):
        o = q + B_RIGID + 4 * b
        m, cx, cy, izz = gp[o], gp[o + 1], gp[o + 2], gp[o + 3]
        jx, jy = rot(at, -cy, cx)            # R_T J c
        rx, ry = rot(at, cx, cy)
        d1x, d1y = k1x + jx, k1y + jy
        d2x, d2y = k2x - rx, k2y - ry
        M += m * (d1x * d1x + d1y * d1y) + izz
        M1 += 2.0 * m * (d1x * d2x + d1y * d2y)
        G -= g * m * d1y
    ptx, ptx1, ptx2 = coupler(gp, S_PTX, theta)
    pty, pty1, pty2 = coupler(gp, S_PTY, theta)
    _, pa1, pa2 = coupler(gp, S_PA, theta)
    ax, ay = rot(at, -pty + ptx1, ptx + pty1)
    bx, by = rot(at, -ptx - 2.0 * pty1 + ptx2, -pty + 2.0 * ptx1 + pty2)
    d1x, d1y = k1x + ax, k1y + ay
    d2x, d2y = k2x + bx, k2y + by
    m, izz = gp[q + B_PAT_M], gp[q + B_PAT_I]
    M += m * (d1x * d1x + d1y * d1y) + izz * (1.0 + pa1) ** 2
    M1 += 2.0 * m * (d1x * d2x + d1y * d2y) + 2.0 * izz * (1.0 + pa1) * pa2
    G -= g * m * d1y
    return M, M1, G


@njit(cache=True)
def path_point(gp, k, theta, kx, ky, k1x, k1y):
    """Ground position (x, y, z) and d(x, y)/dtheta of path point row k of the path block."""
    q = G_SCAL
    body = int(gp[k])
    px, py, pz = gp[k + 1], gp[k + 2], gp[k + 3]
    if body == 0:
        return gp[q + B_PX] + px, gp[q + B_PY] + py, pz, 0.0, 0.0
    hz = gp[q + B_HZ]
    if body == 1:
        fx, fy = rot(gp[q + B_FEMUR], px, py)
        return gp[q + B_PX] + gp[q + B_HX] + fx, gp[q + B_PY] + gp[q + B_HY] + fy, hz + pz, 0.0, 0.0
    at = gp[q + B_TIBIA] + theta
    vx1, vy1 = 0.0, 0.0
    if body == 3:
        px += gp[q + B_CX]
        py += gp[q + B_CY]
        pz += gp[q + B_CZ]
    elif body >= 4:
        sx, sy = (S_RFX, S_RFY) if body == 4 else (S_VIX, S_VIY)
        px, vx1, _ = spline(gp, sx, theta)
        py, vy1, _ = spline(gp, sy, theta)
        pz = gp[q + (B_RFZ if body == 4 else B_VIZ)]
    rx, ry = rot(at, px, py)
    dx, dy = rot(at, -py + vx1, px + vy1)
    return kx + rx, ky + ry, hz + pz, k1x + dx, k1y + dy


@njit(cache=True)
def muscle_path(gp, m, theta):
    """(l_MT, dl_MT/dtheta) of muscle m: 3-D polyline over the points active at theta, frozen set (§15.2)."""
    kx, ky, k1x, k1y, _, _ = knee(gp, theta)
    return muscle_path_at(gp, m, theta, kx, ky, k1x, k1y)


@njit(cache=True)
def muscle_path_at(gp, m, theta, kx, ky, k1x, k1y):
    """muscle_path with the tibia origin K and dK/dtheta already evaluated at theta."""
    l = 0.0
    dl = 0.0
    have = False
    x0 = y0 = z0 = d0x = d0y = 0.0
    for j in range(NPT):
        k = G_PATH + (m * NPT + j) * PF
        if gp[k + 6] == 0.0 or theta < gp[k + 4] or theta > gp[k + 5]:
            continue
        x, y, z, dx, dy = path_point(gp, k, theta, kx, ky, k1x, k1y)
        if have:
            ex, ey, ez = x - x0, y - y0, z - z0
            seg = math.sqrt(ex * ex + ey * ey + ez * ez)
            l += seg
            dl += (ex * (dx - d0x) + ey * (dy - d0y)) / seg
        x0, y0, z0, d0x, d0y = x, y, z, dx, dy
        have = True
    return l, dl


# ---------------------------------------------------------------------------------------------------
# loading and packing (Python)

def _vec(data, key, n, where):
    """A list of n numbers from the leg file."""
    value = data.get(key)
    if not isinstance(value, list) or len(value) != n or not all(isinstance(v, (int, float)) for v in value):
        raise ConfigError(f"{where}.{key}: expected {n} numbers")
    return [float(v) for v in value]


def load_leg(path: str | Path = DATA) -> dict:
    """The leg file as a dict (frames, bodies, couplers, moving points, muscles); one-line errors."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: leg file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    names = tuple(m.get("name") for m in data.get("muscles", []))
    if names != MUSCLES:
        raise ConfigError(f"{path}: muscles: expected {', '.join(MUSCLES)} in that order, got {names}")
    return data


def pack_geometry(leg: dict, theta0: float = 0.0, tutorial_couplers: bool = False) -> np.ndarray:
    """The packed geometry array gp; with tutorial_couplers the couplers keep their theta = 0 offset (§15.1)."""
    gp = np.zeros(N_GP)
    fr = leg["frames"]
    splines = [(leg["couplers"][c]["x"], leg["couplers"][c]["y"]) for c in COUPLERS]
    mv = leg["moving"]
    splines += [(mv["x"], mv[k]) for k in ("rf_x", "rf_y", "vi_x", "vi_y")]
    for s, (x, y) in enumerate(splines):
        if len(x) != len(y) or len(x) > NK:
            raise ConfigError(f"spline {s}: expected matching x and y lists of at most {NK} knots")
        b, c, d = fmm_coefficients(x, y)
        o = s * SPL
        n = len(x)
        gp[o] = n
        for j, arr in enumerate((x, y, b, c, d)):
            gp[o + 1 + j * NK:o + 1 + j * NK + n] = arr
    q = G_SCAL
    pel = _vec(fr, "pelvis_origin", 3, "frames")
    hip = _vec(fr, "hip", 3, "frames")
    gp[q + B_PX], gp[q + B_PY] = pel[0], pel[1]
    gp[q + B_HX], gp[q + B_HY], gp[q + B_HZ] = hip[0], hip[1], pel[2] + hip[2]
    gp[q + B_FEMUR], gp[q + B_TIBIA], gp[q + B_G] = fr["femur_angle"], fr["tibia_angle"], fr["gravity"]
    talus = np.array(_vec(fr, "talus", 3, "frames"))
    calcn = talus + np.array(_vec(fr, "calcn", 3, "frames"))
    toes = calcn + np.array(_vec(fr, "toes", 3, "frames"))
    gp[q + B_CX], gp[q + B_CY], gp[q + B_CZ] = calcn
    gp[q + B_RFZ], gp[q + B_VIZ] = mv["rf_z"], mv["vi_z"]
    bodies = leg["bodies"]
    for b, (name, origin) in enumerate((("tibia", np.zeros(3)), ("talus", talus), ("calcn", calcn),
                                        ("toes", toes))):
        com = origin + np.array(_vec(bodies[name], "com", 3, f"bodies.{name}"))
        o = q + B_RIGID + 4 * b
        gp[o:o + 4] = bodies[name]["mass"], com[0], com[1], bodies[name]["izz"]
    gp[q + B_PAT_M], gp[q + B_PAT_I] = bodies["patella"]["mass"], bodies["patella"]["izz"]
    for m, mus in enumerate(leg["muscles"]):
        if len(mus["points"]) > NPT:
            raise ConfigError(f"muscles.{mus['name']}.points: at most {NPT} points")
        for j, pt in enumerate(mus["points"]):
            k = G_PATH + (m * NPT + j) * PF
            if pt[0] not in BODY_CODES:
                raise ConfigError(f"muscles.{mus['name']}.points: unknown body {pt[0]!r}")
            lo, hi = (pt[4], pt[5]) if len(pt) == 6 else (-np.inf, np.inf)
            gp[k:k + PF] = BODY_CODES[pt[0]], pt[1], pt[2], pt[3], lo, hi, 1.0
    if tutorial_couplers and theta0 != 0.0:
        for s in range(5):
            gp[q + B_OFF + s] = spline(gp, s, 0.0)[0] - spline(gp, s, theta0)[0]
    return gp


def muscle_table(leg: dict) -> np.ndarray:
    """Rows (Fmax N, lMo m, lTs m, alpha0 rad) of the five muscles."""
    return np.array([[m["fmax"], m["lmo"], m["lts"], m["alpha0"]] for m in leg["muscles"]], float)
