"""The pendulum test (passive leg drop): a second task on the engine's CE models (docs/model.md §15).

The leg of the ISB 2025 tutorial (Part 2, Example 1) reduced to the knee angle, five knee muscles with path-point
geometry, a Hill (De Groote 2016) or biophysical-DM CE per muscle. Protocol: constant activation, a hold at
theta0, a second phase (regular: more hold; premovement: rect_fem and vas_int l_MT oscillation), then the release.
`simulate(pc, ce, condition)` returns a PendulumRun; `run(pc, ce, conditions)` the JSON report and trajectories.
"""
from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd

from ..errors import ConfigError
from ..fibre import kernels as K
from ..model import biophysical as B
from . import geometry as G, kernel as KN, muscle as U
from .config import CONDITIONS, PENDULUM_CE_MODELS, PendulumConfig, load_pendulum_config  # noqa: F401

DATA = Path(__file__).resolve().parents[1] / "data"
PARAM_SETS = {"jf": DATA / "pendulum_biophysical_jf.toml", "nojf": DATA / "pendulum_biophysical_nojf.toml"}
FEMUR_ANGLE = -0.25            # rad: shank angle phi = (theta + FEMUR_ANGLE) 180/pi, the tutorial's plotted angle
STATUS = {K.ST_OK: "ok", K.ST_REC_FULL: "record_full", K.ST_STEP_CAP: "step_cap", K.ST_NON_FINITE: "non_finite"}


class PendulumRun(NamedTuple):
    """One condition: release trajectory, JSON-able report, kernel status and step counts."""

    trajectory: pd.DataFrame
    report: dict
    status: str
    info: dict


def check_ce(ce: str) -> None:
    """Raise a one-line error unless ce is a pendulum CE model."""
    if ce not in PENDULUM_CE_MODELS:
        raise ConfigError(f"--ce: unknown CE model {ce!r} (expected one of {', '.join(PENDULUM_CE_MODELS)})")


def check_condition(condition: str) -> None:
    """Raise a one-line error unless condition is regular, premovement or both."""
    if condition not in CONDITIONS + ("both",):
        raise ConfigError(f"--condition: unknown condition {condition!r} (expected regular, premovement or both)")


@lru_cache(maxsize=4)
def _leg(theta0: float, tutorial: bool):
    """The packed geometry and muscle table (cached)."""
    leg = G.load_leg()
    return G.pack_geometry(leg, theta0, tutorial), G.muscle_table(leg)


def biophysical_params(pc: PendulumConfig) -> np.ndarray:
    """The biophysical parameter vector of the config: a shipped set ('jf', 'nojf') or a TOML file."""
    src = pc.biophysical.params
    path = PARAM_SETS.get(src.lower(), Path(pc.base_dir) / src)
    return B.load_params(path)


def pack(pc: PendulumConfig, ce: str, bp: np.ndarray | None = None) -> np.ndarray:
    """The kernel's parameter vector cp (header, geometry, muscle rows, biophysical parameters)."""
    check_ce(ce)
    gp, table = _leg(float(pc.theta0), pc.couplers == "tutorial")
    cp = np.zeros(KN.N_CP)
    cp[KN.H_CE] = KN.CE_HILL if ce == "hill" else KN.CE_DM
    cp[KN.H_KS] = pc.biophysical.ks
    cp[KN.H_CONS] = 1.0 if pc.biophysical.thick == "conserving" else 0.0
    cp[KN.H_AMP:KN.H_AMP + G.NMP] = pc.protocol.amplitudes
    cp[KN.C_GP:KN.C_MP] = gp
    mp = np.zeros((G.NMP, U.NMPAR))
    mp[:, :4] = table
    mp[:, U.MP_VMAX] = pc.hill.vmax * table[:, 1]
    cp[KN.C_MP:KN.C_BP] = mp.ravel()
    if ce != "hill":
        cp[KN.C_BP:] = biophysical_params(pc) if bp is None else bp
    return cp


def initial_state(pc: PendulumConfig, ce: str, cp: np.ndarray) -> np.ndarray:
    """State at the start of the hold (docs/model.md §15.8): theta0, 0, and per muscle fse (Hill) or
    [fse, Q0, Q2, N_on, DRX] (DM). `protocol.start = "equilibrium"`: fse at the muscle's static equilibrium
    (`muscle.isometric_fse`), Q0 = F_M/Fscale (Q1 = 0), Q2 = w^2 Q0 (the attachment Gaussian's spread), N_on = DRX = 0;
    `"fse0"`: fse = protocol.fse0, Q0 = F_M/Fscale, Q2 = N_on = DRX = 0 (the tutorial's literal guess)."""
    nst = 1 if ce == "hill" else U.N_DM
    y = np.zeros(KN.Y_MUS + nst * G.NMP)
    y[0] = pc.theta0
    gp = cp[KN.C_GP:KN.C_MP]
    mp = cp[KN.C_MP:KN.C_BP].reshape((G.NMP, U.NMPAR))
    eq = pc.protocol.start == "equilibrium"
    for m in range(G.NMP):
        i = KN.Y_MUS + nst * m
        lmt = G.muscle_path(gp, m, pc.theta0)[0]
        fse = U.isometric_fse(lmt, pc.activation, mp[m, 1], mp[m, 2], mp[m, 3]) if eq else pc.protocol.fse0
        y[i] = fse
        if ce != "hill":
            lm, ca = U.fibre_geometry(fse, lmt, mp[m, 1], mp[m, 2], mp[m, 3])
            y[i + 1] = U.ce_force(fse, lm, ca) / cp[KN.C_BP + B.BP_FSCALE]
            if eq:
                y[i + 2] = cp[KN.C_BP + B.BP_W] ** 2 * y[i + 1]
    return y


def integrate(cp, y0, duration, drive, pc: PendulumConfig, hmax: float):
    """One phase with the Rosenbrock driver: (final state, rows, status, info)."""
    rec = np.zeros((max(1000, int(4 * duration / hmax) + 100), K.RDIAG + KN.NOUT))
    info = np.zeros(K.N_INFO)
    tb = np.array([0.0, duration])
    lb = np.zeros(2)
    while True:
        y = K.ros23(KN.rhs, np.asarray(y0, float), tb, lb, np.asarray(drive, float), cp, KN.NOUT,
                    pc.numerics.rtol, pc.numerics.atol, hmax, 50_000_000, rec, info)
        if int(info[K.I_STATUS]) != K.ST_REC_FULL:
            break
        rec = np.zeros((rec.shape[0] * 4, rec.shape[1]))
    status = STATUS.get(int(info[K.I_STATUS]), "error")
    return y, rec[:int(info[K.I_ROWS])], status, {"steps": int(info[K.I_STEPS]), "rejected": int(info[K.I_REJECTED]),
                                                  "rhs": int(info[K.I_RHS])}


def release_state(pc: PendulumConfig, ce: str, condition: str, cp: np.ndarray | None = None, phases: list | None = None):
    """(cp, state at the release, status): the hold and the second phase of `condition` (their rows appended to
    `phases` if given)."""
    check_ce(ce)
    check_condition(condition)
    cp = pack(pc, ce) if cp is None else cp
    a, pr = pc.activation, pc.protocol
    y = initial_state(pc, ce, cp)
    y, rows, st1, _ = integrate(cp, y, pr.hold, (a, KN.MODE_HOLD, 0.0, pr.frequency), pc, pc.numerics.max_step_hold)
    if phases is not None:
        phases.append(rows)
    st2 = "ok"
    if pr.second > 0:
        scale = 1.0 if condition == "premovement" else 0.0
        hmax = pc.numerics.max_step if scale else pc.numerics.max_step_hold
        y, rows, st2, _ = integrate(cp, y, pr.second, (a, KN.MODE_PREMOVE, scale, pr.frequency), pc, hmax)
        if phases is not None:
            phases.append(rows)
    y[0], y[1] = pc.theta0, 0.0
    return cp, y, next((s for s in (st1, st2) if s != "ok"), "ok")


def moments(rows) -> np.ndarray:
    """(rows, 5, 3) array of Q0, Q1, Q2 per muscle from the kernel's rows (biophysical-dm; zeros for hill)."""
    return rows[:, K.RDIAG + KN.O_MOM:K.RDIAG + KN.NOUT].reshape((-1, G.NMP, 3))


def shank_angle(theta):
    """The tutorial's plotted shank angle (deg): (theta - 0.25 rad) 180/pi."""
    return (np.asarray(theta) + FEMUR_ANGLE) * 180.0 / math.pi


def first_minimum(t, phi):
    """(angle, time) of the first local minimum of phi(t), refined by a parabola through the three samples."""
    d = np.diff(phi)
    idx = np.flatnonzero((d[:-1] < 0) & (d[1:] >= 0))
    if idx.size == 0:
        k = int(np.argmin(phi))
        return float(phi[k]), float(t[k])
    k = int(idx[0]) + 1
    t0, t1, t2 = t[k - 1], t[k], t[k + 1]
    p0, p1, p2 = phi[k - 1], phi[k], phi[k + 1]
    den = (t0 - t1) * (t0 - t2) * (t1 - t2)
    A = (t2 * (p1 - p0) + t1 * (p0 - p2) + t0 * (p2 - p1)) / den
    Bc = (t2 * t2 * (p0 - p1) + t1 * t1 * (p2 - p0) + t0 * t0 * (p1 - p2)) / den
    if A <= 0:
        return float(p1), float(t1)
    tm = -Bc / (2 * A)
    Cc = p1 - A * t1 * t1 - Bc * t1
    return float(A * tm * tm + Bc * tm + Cc), float(tm)


def metrics(t, phi) -> dict:
    """fse_deg (max - min of phi over the release), first_min_deg and first_min_time."""
    mn, tm = first_minimum(np.asarray(t), np.asarray(phi))
    return {"fse_deg": float(np.max(phi) - min(np.min(phi), mn)), "first_min_deg": mn, "first_min_time": tm}


def simulate(pc: PendulumConfig, ce: str, condition: str, phases: list | None = None) -> PendulumRun:
    """Hold, second phase and release for one condition: the release trajectory and its report (every phase's rows
    appended to `phases` if given)."""
    cp, y0, status0 = release_state(pc, ce, condition, phases=phases)
    _, rows, status, info = integrate(cp, y0, pc.protocol.release, (pc.activation, KN.MODE_RELEASE, 0.0, 0.0), pc,
                                      pc.numerics.max_step)
    if phases is not None:
        phases.append(rows)
    frame = trajectory_frame(rows)
    report = {"ce": ce, "condition": condition, **metrics(frame["t"].to_numpy(), frame["shank_angle"].to_numpy())}
    return PendulumRun(frame, report, status0 if status0 != "ok" else status, info)


def trajectory_frame(rows) -> pd.DataFrame:
    """t, knee_angle, knee_velocity, shank_angle, fse_<m>, lmt_<m> from the kernel's rows."""
    data = {"t": rows[:, 0], "knee_angle": rows[:, 3], "knee_velocity": rows[:, K.RDIAG],
            "shank_angle": shank_angle(rows[:, 3])}
    for m, name in enumerate(G.MUSCLES):
        data[f"fse_{name}"] = rows[:, K.RDIAG + 1 + m]
    for m, name in enumerate(G.MUSCLES):
        data[f"lmt_{name}"] = rows[:, K.RDIAG + 1 + G.NMP + m]
    return pd.DataFrame(data)


def run(pc: PendulumConfig, ce: str, condition: str = "both"):
    """(report, trajectory with a `condition` column, status) for one condition or both."""
    check_ce(ce)
    check_condition(condition)
    conds = CONDITIONS if condition == "both" else (condition,)
    runs = {c: simulate(pc, ce, c) for c in conds}
    status = next((r.status for r in runs.values() if r.status != "ok"), "ok")
    traj = pd.concat([r.trajectory.assign(condition=c) for c, r in runs.items()], ignore_index=True)
    if condition != "both":
        return runs[condition].report, traj, status
    keys = ("fse_deg", "first_min_deg", "first_min_time")
    report = {"ce": ce}
    for c, r in runs.items():
        report[c] = {k: r.report[k] for k in keys}
    report["delta_fse_deg"] = report["premovement"]["fse_deg"] - report["regular"]["fse_deg"]
    return report, traj, status
