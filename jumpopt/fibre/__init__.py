"""The fibre task: one muscle (fibre) under a prescribed length, for the fibre protocols (docs/model.md §13.7-13.9).

`run_path(ce, fc, bp, tb, lb, ...)` integrates one CE along a piecewise-linear length path and returns a
`FibreRun` (trajectory DataFrame and run info); `run_protocol(name, ce, fc, bp)` runs isometric, fv, fpca or
stretch and returns (report dict, trajectory). CE models: the jump's hill, huxley, huxley-fast and huxley-dm (one
jump muscle with a stiff tendon, through their per-muscle functions), biophysical (full distribution) and
biophysical-dm (three moments).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pandas as pd

from .. import memory
from ..config import FIBRE_CE_MODELS, FibreConfig
from ..errors import ConfigError
from ..model import biophysical as B
from . import ce as C, kernels as K

PROTOCOLS = ("isometric", "fv", "fpca", "stretch")
STATUS = {K.ST_OK: "ok", K.ST_REC_FULL: "record_full", K.ST_STEP_CAP: "step_cap",
          K.ST_GRID_EXHAUSTED: "grid_exhausted", K.ST_NON_FINITE: "non_finite"}


class FibreRun(NamedTuple):
    """One fibre simulation: trajectory (t, length, velocity, force, CE states) and what the kernel reports."""

    trajectory: pd.DataFrame
    status: str
    info: dict


def check_ce(ce: str) -> None:
    """Raise a one-line error unless ce is a fibre CE model."""
    if ce not in FIBRE_CE_MODELS:
        raise ConfigError(f"--ce: unknown CE model {ce!r} (expected one of {', '.join(FIBRE_CE_MODELS)})")


def biophysical_cp(fc: FibreConfig, bp: np.ndarray) -> np.ndarray:
    """The biophysical CE parameter vector: bp plus the thick-filament variant flag."""
    cp = np.zeros(B.N_BP + 1)
    cp[:B.N_BP] = bp
    cp[C.CP_CONSERVING] = 1.0 if fc.biophysical.thick == "conserving" else 0.0
    return cp


def run_path(ce: str, fc: FibreConfig, bp: np.ndarray | None, tb, lb, drive=None, *, dt=None, dx=None,
             dt_hold=None) -> FibreRun:
    """Integrate CE `ce` along the length path (tb s, lb L0) from its start state at lb[0]; drive = (act, Ca)."""
    check_ce(ce)
    tb = np.asarray(tb, float)
    lb = np.asarray(lb, float)
    pc, bc = fc.protocol, fc.biophysical
    if drive is None:
        drive = (pc.act, B.calcium(pc.pca))
    drive = np.asarray(drive, float)
    if not ce.startswith("biophysical"):
        from . import jump_ce
        rows, status, info = jump_ce.run(ce, fc, tb, lb, float(drive[0]))
        return FibreRun(_frame(rows, jump_ce.OUT, jump_ce.OUT), STATUS[status], info)
    cp = biophysical_cp(fc, bp if bp is not None else B.load_params())
    g = cp[B.BP_GAMMA]
    if ce == "biophysical-dm":
        y0 = np.array([0.0, 0.0, 0.0, 0.0, bc.drx0, lb[0] * g])
        return _ros(C.dm_rhs, y0, tb, lb, drive, cp, C.DM_OUT, ("Non", "DRX", "Q0", "Q1", "Q2"), bc,
                    extra=("Ntot", "L"))
    dt = dt or bc.dt
    return _full(tb, lb, drive, cp, bc, dt, dx or bc.dx, dt_hold or max(bc.dt_hold, dt), fc.memory_limit_gb)


def _ros(rhs, y0, tb, lb, drive, cp, out_names, keep, bc, extra=()) -> FibreRun:
    """Run the Rosenbrock driver and frame its rows."""
    max_rows = 2_000_000
    rec = np.zeros((min(max_rows, 200_000), K.RDIAG + len(out_names)))
    info = np.zeros(K.N_INFO)
    while True:
        K.ros23(rhs, y0, tb, lb, drive, cp, len(out_names), bc.rtol, bc.atol, bc.max_step, 10_000_000, rec, info)
        if int(info[K.I_STATUS]) != K.ST_REC_FULL or rec.shape[0] >= max_rows:
            break
        rec = np.zeros((rec.shape[0] * 4, rec.shape[1]))
    rows = rec[:int(info[K.I_ROWS])]
    frame = _frame(rows, out_names, keep + extra + ("fdot",))
    return FibreRun(frame, STATUS[int(info[K.I_STATUS])], {"steps": int(info[K.I_STEPS]),
                                                           "rejected": int(info[K.I_REJECTED]),
                                                           "rhs": int(info[K.I_RHS])})


def _frame(rows, out_names, keep) -> pd.DataFrame:
    """t, length, velocity, force and the named diagnostics."""
    data = {"t": rows[:, 0], "length": rows[:, 1], "velocity": rows[:, 2], "force": rows[:, 3]}
    for j, name in enumerate(out_names):
        if name in keep:
            data[name] = rows[:, K.RDIAG + j]
    return pd.DataFrame(data)


def bin_grid(lb, l0, g, bc, dx):
    """Material bin coordinates x0 (h) covering every position the support can reach on this path (+ margins)."""
    s_min = (float(np.min(lb)) - l0) * g - 25.0
    s_max = (float(np.max(lb)) - l0) * g + 2.0
    lo = math.floor((-bc.x_support - s_max - 10.0) / dx) * dx     # bins on multiples of dx
    hi = bc.x_support - s_min + 10.0
    nb = int(math.ceil((hi - lo) / dx)) + 1
    return lo, nb


def hold_split(tb, lb, dt, dt_hold, fine):
    """Breakpoints with each hold longer than `fine` split after `fine` s, and the step of every segment."""
    t, l, steps = [tb[0]], [lb[0]], []
    for a, b, la, lz in zip(tb[:-1], tb[1:], lb[:-1], lb[1:]):
        if la == lz and b - a > fine and dt_hold > dt:
            t.append(a + fine)
            l.append(la)
            steps.append(dt)
            steps.append(dt_hold)
        else:
            steps.append(dt)
        t.append(b)
        l.append(lz)
    return np.array(t), np.array(l), np.array(steps)


def _full(tb, lb, drive, cp, bc, dt, dx, dt_hold, memory_limit_gb=None) -> FibreRun:
    """Run the full-distribution kernel and frame its rows."""
    g = cp[B.BP_GAMMA]
    x_lo, nb = bin_grid(lb, lb[0], g, bc, dx)
    tb, lb, seg_dt = hold_split(tb, lb, dt, dt_hold, bc.hold_fine)
    rec_dt = max(bc.record_dt, dt)
    n_rows = int(sum((b - a) / min(rec_dt, h) + 4 for a, b, h in zip(tb[:-1], tb[1:], seg_dt))) + 8
    memory.require(memory.fibre_parts(("biophysical.dx", nb), ("biophysical.record_dt/biophysical.dt", n_rows),
                                      K.RDIAG + len(C.DM_OUT)), memory_limit_gb)   # before allocating
    n0 = np.zeros(nb)
    state0 = np.array([0.0, bc.drx0, lb[0] * g, lb[0] * g])
    rec = np.zeros((n_rows, K.RDIAG + len(C.DM_OUT)))
    info = np.zeros(K.N_INFO)
    n = K.full_run(tb, lb, drive, cp, n0, x_lo, dx, bc.x_support, bc.drop, seg_dt, rec_dt, state0, rec, info)
    rows = rec[:int(info[K.I_ROWS])]
    frame = _frame(rows, C.DM_OUT, ("Non", "DRX", "Q0", "Q1", "Q2", "Ntot", "L"))
    return FibreRun(frame, STATUS[int(info[K.I_STATUS])], {
        "steps": int(info[K.I_STEPS]), "max_non_minus_ntot": float(info[K.I_MAX_NON_NTOT]),
        "min_non_minus_q0": float(info[K.I_MIN_NON_Q0]), "window_max": int(info[K.I_WMAX]), "bins": nb,
        "x_lo": x_lo, "dx": dx, "n_final": n})


# ---------------------------------------------------------------------------------------------------
# protocols

def stretch_path(pc):
    """The stretch-shorten-stretch path (tb, lb) and the indices of the two stretch onsets and srs points."""
    t = [0.0, pc.tiso]
    l = [0.0, 0.0]
    marks = {}
    for k in (1, 2):
        marks[f"onset{k}"] = len(t) - 1
        t.append(t[-1] + pc.srs_length / pc.v)
        l.append(pc.srs_length)
        marks[f"srs{k}"] = len(t) - 1
        t.append(t[-2] + pc.amp / pc.v)
        l.append(pc.amp)
        if k == 1:
            t.append(t[-1] + pc.amp / pc.v)
            l.append(0.0)
            if pc.isi > 0:
                t.append(t[-1] + pc.isi)
                l.append(0.0)
    if pc.thold > 0:
        t.append(t[-1] + pc.thold)
        l.append(pc.amp)
    return np.array(t), np.array(l), marks


def value_at(frame: pd.DataFrame, t: float, col: str = "force") -> float:
    """The last recorded value at time t (breakpoints are recorded exactly; later rows win)."""
    idx = np.flatnonzero(np.abs(frame["t"].to_numpy() - t) <= 1e-12 * max(1.0, t))
    if idx.size == 0:
        return float(np.interp(t, frame["t"], frame[col]))
    return float(frame[col].to_numpy()[idx[-1]])


def first_step_stiffness(frame: pd.DataFrame, t: float) -> float:
    """Instantaneous stiffness (F0/L0): force rate over length rate at the first step after time t."""
    tt = frame["t"].to_numpy()
    idx = np.flatnonzero(np.abs(tt - t) <= 1e-12 * max(1.0, t))
    i = idx[-1]
    if "fdot" in frame and frame["velocity"].to_numpy()[i] != 0.0 and frame["fdot"].to_numpy()[i] != 0.0:
        return float(frame["fdot"].to_numpy()[i] / frame["velocity"].to_numpy()[i])
    f, l = frame["force"].to_numpy(), frame["length"].to_numpy()
    return float((f[i + 1] - f[i]) / (l[i + 1] - l[i]))


def stretch_report(ce: str, frame: pd.DataFrame, tb, marks, pc) -> dict:
    """The stretch protocol's JSON: isometric force, peak force, srs and srs_repeat (F0/L0), plus onsets."""
    out = {"ce": ce, "protocol": "stretch"}
    f_on1 = value_at(frame, tb[marks["onset1"]])
    out["isometric_force"] = f_on1
    out["peak_force"] = float(frame["force"].max())
    for k, key in ((1, "srs"), (2, "srs_repeat")):
        t_on, t_s = tb[marks[f"onset{k}"]], tb[marks[f"srs{k}"]]
        f_on = value_at(frame, t_on)
        out[key] = (value_at(frame, t_s) - f_on) / pc.srs_length
    for k in (1, 2):
        t_on = tb[marks[f"onset{k}"]]
        out[f"stiffness_onset{k}"] = first_step_stiffness(frame, t_on)
        out[f"force_onset{k}"] = value_at(frame, t_on)
        if "Q0" in frame:
            out[f"Q0_onset{k}"] = value_at(frame, t_on, "Q0")
    return out


def run_protocol(name: str, ce: str, fc: FibreConfig, bp=None):
    """Run protocol `name` for CE `ce`: (JSON-able report, trajectory DataFrame, status)."""
    check_ce(ce)
    if name not in PROTOCOLS:
        raise ConfigError(f"protocol: unknown protocol {name!r} (expected one of {', '.join(PROTOCOLS)})")
    pc = fc.protocol
    if name == "stretch":
        tb, lb, marks = stretch_path(pc)
        run = run_path(ce, fc, bp, tb, lb)
        return stretch_report(ce, run.trajectory, tb, marks, pc), run.trajectory, run.status
    xs, forces, frames, statuses = [], [], [], []
    if name == "isometric":
        cases = [((0.0, pc.tiso), (x, x), None) for x in pc.lengths]
        xs = list(pc.lengths)
    elif name == "fv":
        cases = [((0.0, pc.tiso, pc.tiso + pc.fv_time), (-v * pc.fv_time,) * 2 + (0.0,), None) for v in pc.velocities]
        xs = list(pc.velocities)
    else:
        if not ce.startswith("biophysical"):
            xs = list(pc.acts)
            cases = [((0.0, pc.tiso), (0.0, 0.0), (a, 1.0)) for a in pc.acts]
        else:
            xs = list(pc.pcas)
            cases = [((0.0, pc.tiso), (0.0, 0.0), (pc.act, B.calcium(p))) for p in pc.pcas]
    for i, (tb, lb, drive) in enumerate(cases):
        run = run_path(ce, fc, bp, tb, lb, drive)
        forces.append(float(run.trajectory["force"].iloc[-1]))
        frames.append(run.trajectory.assign(case=i))
        statuses.append(run.status)
    status = next((s for s in statuses if s != "ok"), "ok")
    return {"ce": ce, "protocol": name, "x": xs, "force": forces}, pd.concat(frames, ignore_index=True), status
