"""The two integrators, shared by every CE model: Heun (fixed step) and Dormand-Prince 5(4) (adaptive).

Contract (both): integrate y' = rhs(t, y, z, stim) from t = 0 until take-off, a guard or t_max;
after every *accepted* step call advance(t0, y0, t1, y1, z, z_new) and only then commit z_new, so a
CE model's exact between-step update is never applied for a rejected trial step. Never raise: every
stop is a status code (layout.ST_*). STIM is bang-bang (docs/model.md §6); the CE model never sees switch
times, only the stim vector of the stage.

Heun (docs/model.md §8): improved Euler on the grid t_n = n/N (N = 1/dt when that is an integer, so
decimal switch times are hit exactly). switch_mode 0 = "stage": STIM at each stage time with t > T
(the C-code lineage; first order in switch timing); 1 = "breakpoint": the grid also holds every
switch time and all stages of a step use the value at the step's start, the right-hand limit
(second order). Take-off: linear interpolation of F_y and of the state over the step (docs/model.md §9).
Heun's ranges (docs/model.md §8): an rhs may report in its scratch (body.WS_N_DY: a count, then [start, stop)
pairs of y indices) where the derivative it wrote can be non-zero; every entry of dy outside them must be 0, range j
of every call must lie in a block of y of its own (the blocks disjoint), and advance may change y1 only inside the
last call's ranges. Heun's passes (the two stage updates, the finiteness check, the take-off interpolation) then run
over Work.rng only: range j is the hull of range j of the previous step's calls (where that step changed y, and
where the derivative at this step's start is non-zero) and of this step's calls, widened after each call. Outside
rng the two state buffers agree (y1 starts as a copy of y) and k1 = k2 = 0, so every state there keeps its value
exactly as a pass over all states would leave it: the results are bit-identical. The first step checks every state
for finiteness (the initial ones included). A CE that reports nothing (count 0) has the one range [0, ny); DOPRI5
ignores the reports and passes over all states. The step loop is compiled twice from one source (a compile-time
flag): `heun` over all states, `heun_ranged` over the ranges, which the Simulator picks for CESetup.dy_ranges.

Dormand-Prince 5(4) (Dormand & Prince 1980; dense output of Hairer, Norsett & Wanner, Solving ODEs I,
§II.6): error per step controlled in the RMS norm with scale atol + rtol max(|y0|, |y1|); steps never
cross a switch time, and at each switch time the step controller restarts from the initial step h0
as at t = 0 (so a common shift of all switch times leaves a start at rest exactly invisible);
take-off and guard crossings are located on the 4th-order dense output to 1e-10 s
by the Illinois method on the event function. Its clock may be offset: with opts[O_T_OFF] = t_off > 0 the switch
times are given relative to t_off, the state is held (exactly at rest) until then, and every reported time
(trajectory rows, t_stop, motion onset) is absolute; the Simulator uses this for a start at rest (docs/model.md §8).
A stall (max_steps or h < h_min) ends as ST_STEP_CAP.

One driver (docs/model.md §8): the `run_*` helpers (start, commit, record, snapshot, finish) are shared by both methods, which
only add their step (scipy's OdeSolver.step / _step_impl split); the method is picked by name from METHODS.
Kernel call: kernel(rhs, advance, model = (sp, mp, cp, ip), y, z, t_switch, stim0, opts, iopts, rec, snap, info);
y and z hold the initial state on entry and the state at the stop on return; iopts ends with the indices of the
ODE states copied into the snapshot rows. A kernel allocates one `Work` of buffers and the rhs scratch and runs its
step loop (`heun_steps`, `dopri5_steps`), which, like every rhs, is compiled without reference counting
(model.jit.NO_REFCOUNT) and allocates nothing.
"""
import math
from typing import NamedTuple

import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.core.types import CompileResultWAP
from numba.extending import intrinsic, register_jitable

from ..model import numba_cache  # noqa: F401  (before any cached @njit; docs/model.md §8)
from .body import MAX_DY_RANGES, N_WS, WS_DY, WS_N_DY
from .layout import (
    ADVANCE_TYPE,
    IV,
    M2,
    N_SHARED,
    NM,
    NO_REFCOUNT,
    NW,
    RHS_TYPE,
    ST_LCEREL_OUT as _ST_LCEREL_OUT,
    ST_NON_FINITE as _ST_NON_FINITE,
    ST_OK as _ST_OK,
    ST_STEP_CAP as _ST_STEP_CAP,
    ST_T_MAX as _ST_T_MAX,
    W_COMVY,
    W_COMY,
    W_FY,
    W_LCEREL,
    Y_CE,
    Y_GAMMA,
    Y_PHI,
    Y_WORK,
    Layout,
    V,
)

# the stop statuses as np.int64, not int: a helper called with a literal int compiles once per value (§8.1)
ST_LCEREL_OUT, ST_NON_FINITE, ST_OK, ST_STEP_CAP, ST_T_MAX = (np.int64(s) for s in (
    _ST_LCEREL_OUT, _ST_NON_FINITE, _ST_OK, _ST_STEP_CAP, _ST_T_MAX))

# the integrators' vectors, each from one list of fields (docs/model.md §8)
OPTS = Layout("opts", [(f, 1) for f in ("dt", "t_max", "record_dt", "lcerel_min", "lcerel_max", "motion", "rtol", "atol",
                                        "h_min", "h0", "h_max", "t_off", "pi_beta")])
IOPTS = Layout("iopts", [(f, 1) for f in ("switch_mode", "takeoff", "max_steps", "max_rec", "snap_every", "max_snap",
                                          "stiff_block")])
INFO = Layout("info", [(f, 1) for f in ("status", "t_stop", "n_steps", "n_rejected", "n_rhs", "t_motion", "y_last",
                                        "n_rec", "comy", "comvy", "n_snap")])
(O_DT, O_T_MAX, O_RECORD_DT, O_LCEREL_MIN, O_LCEREL_MAX, O_MOTION, O_RTOL, O_ATOL, O_H_MIN, O_H0, O_H_MAX,
 O_T_OFF, O_PI_BETA) = (OPTS[f] for f, _ in OPTS.fields)
N_OPTS = OPTS.size
(IO_SWITCH_MODE, IO_TAKEOFF, IO_MAX_STEPS, IO_MAX_REC, IO_SNAP_EVERY, IO_MAX_SNAP,
 IO_STIFF_BLOCK) = (IOPTS[f] for f, _ in IOPTS.fields)
N_IOPTS = IOPTS.size                 # the snapshot indices follow
(I_STATUS, I_T_STOP, I_N_STEPS, I_N_REJECTED, I_N_RHS, I_T_MOTION, I_Y_LAST, I_N_REC, I_COMY, I_COMVY,
 I_N_SNAP) = (INFO[f] for f, _ in INFO.fields)
N_INFO = INFO.size
REC_COLS = 1 + N_SHARED + NW         # trajectory row: t, the shared states, w

EV_NONE, EV_TAKEOFF, EV_GUARD = 0, 1, 2
# the driver's own counters (Work.cnt) and clocks (Work.clk)
C_REC, C_SNAP, C_RHS, C_ACC, C_REJ, C_STATUS, C_EVENT = range(7)
K_T_MOTION, K_Y_LAST, K_T_STOP = range(3)

MODEL = types.Tuple((V, M2, V, IV))  # (sp, mp, cp, ip)


class Work(NamedTuple):
    """Every buffer of one integration, allocated once by the kernel entry (the step loops allocate nothing)."""

    y: object          # state at the step start, and a second state buffer (y1)
    y1: object
    z: object          # between-step state, and its update over a step
    z_new: object
    k: object          # 7 x ny stage derivatives (Heun uses rows 0 and 1)
    ys: object         # stage state, and a dense-output state
    ytmp: object
    cont: object       # 5 x ny dense-output rows
    w0: object         # diagnostics at the step start, at its end, and of trial stages
    w1: object
    wt: object
    stim: object
    jd: object         # the W step's matrix (docs/model.md §8): its diagonal (0 outside the CE block) and, per
    jc: object         # muscle, the CE row's phi (4) and own-gamma entries
    cnt: object        # the driver's counters (C_*) and clocks (K_*)
    clk: object
    rng: object        # Heun's index ranges of y, 2 x MAX_DY_RANGES x [start, stop): those a step updates, and
                       # those the rhs calls since the end of the step before reported (module docstring)


N_IWORK = 7 + 2 * MAX_DY_RANGES * 2       # Work.cnt, Work.rng


@register_jitable
def work_floats(ny, nz, n_switch):
    """Floats of one integration's buffers (work_buffers): Work's float arrays and the rhs scratch (docs/model.md §8)."""
    return 17 * ny + 2 * nz + 3 * NW + NM * 5 + 3 + N_WS + n_switch


def work_buffers(ny, nz, n_switch):
    """The float and integer buffers a kernel's address form lays its Work out in (work_views; docs/model.md §8)."""
    return np.empty(work_floats(ny, nz, n_switch)), np.empty(N_IWORK, dtype=np.int64)


@njit(cache=True, inline="always")
def work_views(fbuf, ibuf, y_io, z_io, n_switch):
    """(Work, rhs scratch) as views of fbuf and ibuf: copies of the initial state, zeroed derivatives, diagnostics,
    counters and scratch, the rest unset (docs/model.md §8). Inlined: reference-counted only in a kernel that is."""
    ny, nz = y_io.size, z_io.size
    a = 2 * ny + 2 * nz
    b = a + 8 * ny + 3 * NW + NM * 5 + 3 + N_WS          # fbuf[a:b] is zeroed, the rest is only written before read
    for i in range(a, b):
        fbuf[i] = 0.0
    for i in range(ibuf.size):
        ibuf[i] = 0
    y, y1, z, z_new = fbuf[:ny], fbuf[ny:2 * ny], fbuf[2 * ny:2 * ny + nz], fbuf[2 * ny + nz:a]
    # y1 starts as a copy of y: Heun writes it only inside its ranges (module docstring)
    for i in range(ny):
        y[i] = y_io[i]
        y1[i] = y_io[i]
    for i in range(nz):
        z[i] = z_io[i]
        z_new[i] = z_io[i]
    k = fbuf[a:a + 7 * ny].reshape((7, ny))
    c = a + 7 * ny
    # rhs may leave CE-specific w slots unwritten: the diagnostics start at 0
    w0, w1, wt = fbuf[c:c + NW], fbuf[c + NW:c + 2 * NW], fbuf[c + 2 * NW:c + 3 * NW]
    c += 3 * NW
    jd, jc = fbuf[c:c + ny], fbuf[c + ny:c + ny + NM * 5].reshape((NM, 5))
    c += ny + NM * 5
    clk, ws = fbuf[c:c + 3], fbuf[c + 3:c + 3 + N_WS]
    ys, ytmp = fbuf[b:b + ny], fbuf[b + ny:b + 2 * ny]
    cont = fbuf[b + 2 * ny:b + 7 * ny].reshape((5, ny))
    stim = fbuf[b + 7 * ny:b + 7 * ny + n_switch]
    cnt, rng = ibuf[:7], ibuf[7:].reshape((2, MAX_DY_RANGES, 2))
    return Work(y, y1, z, z_new, k, ys, ytmp, cont, w0, w1, wt, stim, jd, jc, cnt, clk, rng), ws


@njit(cache=True, inline="always")
def new_work(model, y_io, z_io, n_switch):
    """(the step loops' model tuple (sp, mp, cp, ip, rhs scratch), Work) in new buffers (the INTEGRATOR_SIG kernels)."""
    wk, ws = work_views(np.empty(work_floats(y_io.size, z_io.size, n_switch)),
                        np.empty(N_IWORK, dtype=np.int64), y_io, z_io, n_switch)
    return (model[0], model[1], model[2], model[3], ws), wk


INTEGRATOR_SIG = types.int64(RHS_TYPE, ADVANCE_TYPE, MODEL, V, V, V, V, V, IV, M2, M2, V)


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def call_rhs(rhs, model, t, y, z, stim, dy, w):
    """rhs(t, y, z, stim) of the run's model tuple (sp, mp, cp, ip, ws): derivative into dy, diagnostics into w."""
    rhs(t, y, z, stim, model[0], model[1], model[2], model[3], dy, w, model[4])


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def call_advance(advance, model, t0, y0, t1, y1, z, z_new, stim):
    """The CE model's exact between-step update of z over the accepted step (t0, y0) -> (t1, y1)."""
    return advance(t0, y0, t1, y1, z, z_new, stim, model[0], model[1], model[2], model[3])


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def stims_stage(t, t_switch, stim0, out):
    """STIM at stage time t: 1 where t > T, else stim0 (docs/model.md §6)."""
    for m in range(t_switch.size):
        out[m] = 1.0 if t > t_switch[m] else stim0[m]


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def stims_from_step_start(t0, t_switch, stim0, out):
    """STIM for every stage of a step starting at t0: switched where t0 >= T (right-hand limit)."""
    for m in range(t_switch.size):
        out[m] = 1.0 if t0 >= t_switch[m] else stim0[m]


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def copy_into(dst, src):
    """dst[:] = src, element by element (a slice assignment would need the reference-counting runtime)."""
    for i in range(dst.size):
        dst[i] = src[i]


@njit(cache=True, fastmath={"reassoc"}, **NO_REFCOUNT)
def all_finite_sum(v):
    """True when every entry is finite: sum of 0 x v (NaN as soon as any entry is NaN or inf), vectorised.

    Reassociation lets the compiler vectorise the sum (a serial sum of 10^5 CE states costs more than the
    rest of a Heun step); it cannot change the answer, 0 or NaN.
    """
    s = 0.0
    for i in range(v.size):
        s += 0.0 * v[i]
    return s == 0.0


@njit(cache=True, fastmath={"reassoc"}, **NO_REFCOUNT)
def all_finite_ranges(v, rng, nr):
    """True when every entry of v inside the first nr index ranges of rng is finite (as all_finite_sum)."""
    s = 0.0
    for j in range(nr):
        for i in range(rng[j, 0], rng[j, 1]):
            s += 0.0 * v[i]
    return s == 0.0


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def all_finite(v):
    """True when every entry is finite."""
    for x in v:
        if not math.isfinite(x):
            return False
    return True


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def guard_margin(w, lo, hi):
    """Smallest distance of any lcerel inside (lo, hi); negative when a guard is crossed."""
    g = np.inf
    for m in range(NM):
        lc = w[W_LCEREL + m]
        g = min(g, lc - lo, hi - lc)
    return g


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def record_row(rec, k, t, y, w):
    """Store t, the shared states and w in row k of the trajectory buffer."""
    rec[k, 0] = t
    for i in range(N_SHARED):
        rec[k, 1 + i] = y[i]
    for i in range(NW):
        rec[k, 1 + N_SHARED + i] = w[i]


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def track_motion(t0, v0, t1, v1, thr, t_motion):
    """Onset of upward COM motion: the last upward crossing of vy = thr (linear in the step), -1 after a fall below."""
    if v1 <= thr:
        return -1.0
    if v0 <= thr and t_motion < 0.0:
        return t0 + (t1 - t0) * (thr - v0) / (v1 - v0)
    return t_motion


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def grid_time(n, inv_dt, dt):
    """Time of uniform grid point n: n/N when N = 1/dt is an integer (exact decimals), else n dt."""
    return n / inv_dt if inv_dt > 0.0 else n * dt


# -- Heun's index ranges: where the rhs calls reported a possibly non-zero derivative (module docstring) -----------

@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def ranges_start(ws, ny, rng, acc):
    """Both range sets from the first rhs call's report; returns their count (1, [0, ny), when the CE reports none)."""
    nr = int(ws[WS_N_DY])
    if nr == 0:
        rng[0, 0], rng[0, 1] = 0, ny
        return 1
    for j in range(nr):
        rng[j, 0] = acc[j, 0] = int(ws[WS_DY + 2 * j])
        rng[j, 1] = acc[j, 1] = int(ws[WS_DY + 2 * j + 1])
    return nr


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def ranges_widen(ws, rng, acc, nr):
    """Widen both range sets to cover the last rhs call's report (range j: the hull of every call's range j)."""
    for j in range(nr):
        a, b = int(ws[WS_DY + 2 * j]), int(ws[WS_DY + 2 * j + 1])
        rng[j, 0] = min(rng[j, 0], a)
        rng[j, 1] = max(rng[j, 1], b)
        acc[j, 0] = min(acc[j, 0], a)
        acc[j, 1] = max(acc[j, 1], b)


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def ranges_next(ws, rng, acc, nr):
    """At an accepted step's end: the next step updates what this step's calls reported; accumulate from the last."""
    for j in range(nr):
        rng[j, 0], rng[j, 1] = acc[j, 0], acc[j, 1]
        acc[j, 0], acc[j, 1] = int(ws[WS_DY + 2 * j]), int(ws[WS_DY + 2 * j + 1])


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def euler_stage(y1, y, h, k1, rng, nr, ranged):
    """y1 = y + h k1 inside the ranges (over every state without them)."""
    if ranged:
        for j in range(nr):
            for i in range(max(rng[j, 0], 0), rng[j, 1]):
                y1[i] = y[i] + h * k1[i]
    else:
        for i in range(y.size):
            y1[i] = y[i] + h * k1[i]


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def heun_stage(y1, y, h, k1, k2, rng, nr, ranged):
    """y1 = y + h/2 (k1 + k2) inside the ranges (over every state without them)."""
    if ranged:
        for j in range(nr):
            for i in range(max(rng[j, 0], 0), rng[j, 1]):
                y1[i] = y[i] + 0.5 * h * (k1[i] + k2[i])
    else:
        for i in range(y.size):
            y1[i] = y[i] + 0.5 * h * (k1[i] + k2[i])


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def interpolate_stage(y1, y, frac, rng, nr, ranged):
    """y1 = y + frac (y1 - y) inside the ranges (over every state without them)."""
    if ranged:
        for j in range(nr):
            for i in range(max(rng[j, 0], 0), rng[j, 1]):
                y1[i] = y[i] + frac * (y1[i] - y[i])
    else:
        for i in range(y.size):
            y1[i] = y[i] + frac * (y1[i] - y[i])


# -- the shared driver: start, record, snapshot, commit, finish ---------------------------------------------------

@njit(cache=True, **NO_REFCOUNT)
def run_start(rhs, model, y, z, stim, opts, iopts, rec, snap, k1, w0, cnt, clk):
    """First derivative and diagnostics at t = 0, row 0 (and the held rows of a start at rest), snapshot 0."""
    call_rhs(rhs, model, 0.0, y, z, stim, k1, w0)
    cnt[C_RHS] = 1
    rec_dt, max_rec, t_off = opts[O_RECORD_DT], iopts[IO_MAX_REC], opts[O_T_OFF]
    if rec_dt > 0.0 and max_rec > 0:
        record_row(rec, np.int64(0), 0.0, y, w0)   # np.int64: as in the loops, not the literal 0
        cnt[C_REC] = 1
        # a start at rest held until t_off: its rows (absolute time k rec_dt < t_off) are the start itself
        while cnt[C_REC] < max_rec and cnt[C_REC] * rec_dt < t_off - 1e-9 * rec_dt:
            record_row(rec, cnt[C_REC], cnt[C_REC] * rec_dt, y, w0)
            cnt[C_REC] += 1
    if iopts[IO_SNAP_EVERY] > 0 and iopts[IO_MAX_SNAP] > 0:
        take_snapshot(snap, np.int64(0), 0.0, y, iopts)   # np.int64: one compile, not one for the literal 0
        cnt[C_SNAP] = 1
    clk[K_T_MOTION] = -1.0
    clk[K_Y_LAST] = w0[W_COMY]
    if iopts[IO_TAKEOFF] == 1 and w0[W_FY] <= 0.0:
        cnt[C_EVENT] = EV_TAKEOFF


@njit(cache=True, **NO_REFCOUNT)
def take_snapshot(snap, k, t, y, iopts):
    """Store t and the selected states (the indices after the fixed integer options) in row k of the snapshots."""
    snap[k, 0] = t
    for j in range(iopts.size - N_IOPTS):
        snap[k, 1 + j] = y[iopts[N_IOPTS + j]]


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def run_snapshot(snap, t, y, iopts, n_steps, cnt):
    """A snapshot row every snap_every accepted steps (while there is room)."""
    every = iopts[IO_SNAP_EVERY]
    if every > 0 and cnt[C_SNAP] < iopts[IO_MAX_SNAP] and n_steps % every == 0:
        take_snapshot(snap, cnt[C_SNAP], t, y, iopts)
        cnt[C_SNAP] += 1


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def run_commit(advance, model, t0, y0, t1, y1, z, z_new, stim, w0, w1, opts, cnt, clk):
    """Commit an accepted step: the CE's exact update of z (into z_new), motion onset and COM height.

    Returns False (and sets the status) when the CE update failed; the caller then swaps z and z_new only on True.
    """
    st = call_advance(advance, model, t0, y0, t1, y1, z, z_new, stim)
    if st != ST_OK:
        cnt[C_STATUS] = st
        clk[K_T_STOP] = t0
        return False
    clk[K_T_MOTION] = track_motion(t0, w0[W_COMVY], t1, w1[W_COMVY], opts[O_MOTION], clk[K_T_MOTION])
    clk[K_Y_LAST] = w1[W_COMY]
    return True


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def run_stop(status, t_stop, cnt, clk):
    """End the integration with a status at t_stop."""
    cnt[C_STATUS] = status
    clk[K_T_STOP] = t_stop


@njit(cache=True, **NO_REFCOUNT)
def run_finish(y, z, y_out, z_out, w0, opts, iopts, rec, cnt, clk, info):
    """The last trajectory row, the final state into y_out/z_out and the info vector; returns the status."""
    t_off = opts[O_T_OFF]
    n_rec = cnt[C_REC]
    t_stop = clk[K_T_STOP]
    if opts[O_RECORD_DT] > 0.0 and 0 < n_rec < iopts[IO_MAX_REC] and t_stop + t_off > rec[n_rec - 1, 0]:
        record_row(rec, n_rec, t_stop + t_off, y, w0)
        n_rec += 1
    copy_into(y_out, y)
    copy_into(z_out, z)
    t_motion = clk[K_T_MOTION]
    info[I_STATUS] = cnt[C_STATUS]
    info[I_T_STOP] = t_stop + t_off
    info[I_N_STEPS] = cnt[C_ACC]
    info[I_N_REJECTED] = cnt[C_REJ]
    info[I_N_RHS] = cnt[C_RHS]
    info[I_T_MOTION] = t_motion + t_off if t_motion >= 0.0 else t_motion
    info[I_Y_LAST] = clk[K_Y_LAST]
    info[I_N_REC] = n_rec
    info[I_COMY] = w0[W_COMY]
    info[I_COMVY] = w0[W_COMVY]
    info[I_N_SNAP] = cnt[C_SNAP]
    return cnt[C_STATUS]


@njit(cache=True, inline="always")       # once per kernel, inside it (docs/model.md §8)
def heun_steps(rhs, advance, model, wk, y_io, z_io, t_switch, stim0, opts, iopts, rec, snap, info, ranged):
    """Heun's step loop on the buffers wk (allocates nothing); with ranged (a compile-time constant: two kernels) over
    the ranges the rhs reports ([0, ny) when it reports none)."""
    dt, t_max = opts[O_DT], opts[O_T_MAX]
    nd = 1.0 / dt
    inv_dt = round(nd) if abs(nd - round(nd)) < 1e-9 * nd else 0.0
    breakpoint_mode = iopts[IO_SWITCH_MODE] == 1
    takeoff = iopts[IO_TAKEOFF] == 1
    lo, hi = opts[O_LCEREL_MIN], opts[O_LCEREL_MAX]
    rec_dt, max_rec = opts[O_RECORD_DT], iopts[IO_MAX_REC]
    ny = y_io.size
    y, y1, z, z_new, k1, k2 = wk.y, wk.y1, wk.z, wk.z_new, wk.k[0], wk.k[1]
    w0, w1, stim, cnt, clk, rng, acc = wk.w0, wk.w1, wk.stim, wk.cnt, wk.clk, wk.rng[0], wk.rng[1]
    ws = model[4]
    t = 0.0
    n = 0
    if breakpoint_mode:
        stims_from_step_start(0.0, t_switch, stim0, stim)
    else:
        stims_stage(0.0, t_switch, stim0, stim)
    run_start(rhs, model, y, z, stim, opts, iopts, rec, snap, k1, w0, cnt, clk)
    nr = ranges_start(ws, ny, rng, acc)
    reports = ws[WS_N_DY] > 0.0
    n_taken = 0
    while cnt[C_EVENT] == EV_NONE:
        t_next = grid_time(n + 1, inv_dt, dt)
        on_grid = True
        if breakpoint_mode:
            for m in range(t_switch.size):
                if t < t_switch[m] < t_next:
                    t_next = t_switch[m]
                    on_grid = False
        if t_next > t_max:
            t_next = t_max
            on_grid = False
        h = t_next - t
        if not breakpoint_mode:
            stims_stage(t_next, t_switch, stim0, stim)
        # every pass runs over the ranges rng only: outside them y1 = y already and k1 = k2 = 0 (module docstring)
        euler_stage(y1, y, h, k1, rng, nr, ranged)
        call_rhs(rhs, model, t_next, y1, z, stim, k2, w1)
        if ranged and reports:
            ranges_widen(ws, rng, acc, nr)
        heun_stage(y1, y, h, k1, k2, rng, nr, ranged)
        # derivative at the new point, with the STIM of the next step's first stage
        if breakpoint_mode:
            stims_from_step_start(t_next, t_switch, stim0, stim)
        call_rhs(rhs, model, t_next, y1, z, stim, k2, w1)
        if ranged and reports:
            ranges_widen(ws, rng, acc, nr)
        cnt[C_RHS] += 2
        # the first step checks every state (the initial ones included), later steps only those that can change
        finite = all_finite_ranges(y1, rng, nr) if ranged and n_taken > 0 else all_finite_sum(y1)
        if not (finite and all_finite(w1)):
            run_stop(ST_NON_FINITE, t, cnt, clk)
            break
        t_end = t_next
        if takeoff and w1[W_FY] <= 0.0:
            cnt[C_EVENT] = EV_TAKEOFF
            frac = w0[W_FY] / (w0[W_FY] - w1[W_FY])
            interpolate_stage(y1, y, frac, rng, nr, ranged)
            t_end = t + frac * h
            call_rhs(rhs, model, t_end, y1, z, stim, k2, w1)
        if not run_commit(advance, model, t, y, t_end, y1, z, z_new, stim, w0, w1, opts, cnt, clk):
            break
        z, z_new = z_new, z
        if cnt[C_EVENT] == EV_TAKEOFF:
            run_stop(ST_OK, t_end, cnt, clk)
            copy_into(y, y1)
            copy_into(w0, w1)
            break
        if guard_margin(w1, lo, hi) < 0.0:
            run_stop(ST_LCEREL_OUT, t_next, cnt, clk)
            cnt[C_EVENT] = EV_GUARD
            copy_into(y, y1)
            copy_into(w0, w1)
            break
        if on_grid:
            n += 1
        n_taken += 1
        t = t_next
        y, y1 = y1, y          # swap buffers instead of copying (the CE states can be 10^5 long)
        copy_into(w0, w1)
        k1, k2 = k2, k1
        if ranged and reports:
            ranges_next(ws, rng, acc, nr)
        run_snapshot(snap, t, y, iopts, n_taken, cnt)
        if rec_dt > 0.0 and cnt[C_REC] < max_rec and t >= cnt[C_REC] * rec_dt - 1e-12 * rec_dt:
            record_row(rec, cnt[C_REC], t, y, w0)
            cnt[C_REC] += 1
        if t >= t_max - 1e-12:
            run_stop(ST_T_MAX, t, cnt, clk)
            break
    cnt[C_ACC] = n
    return run_finish(y, z, y_io, z_io, w0, opts, iopts, rec, cnt, clk, info)


@njit(cache=True)               # compiled for INTEGRATOR_SIG on first use (Method.compiled)
def heun(rhs, advance, model, y_io, z_io, t_switch, stim0, opts, iopts, rec, snap, info):
    """Integrate with Heun's method over all states (see module docstring); returns the status code."""
    m, wk = new_work(model, y_io, z_io, t_switch.size)
    return heun_steps(rhs, advance, m, wk, y_io, z_io, t_switch, stim0, opts, iopts, rec, snap, info, np.bool_(False))


@njit(cache=True)               # compiled for INTEGRATOR_SIG on first use (Method.compiled)
def heun_ranged(rhs, advance, model, y_io, z_io, t_switch, stim0, opts, iopts, rec, snap, info):
    """Integrate with Heun's method over the ranges the rhs reports (see module docstring); returns the status code."""
    m, wk = new_work(model, y_io, z_io, t_switch.size)
    return heun_steps(rhs, advance, m, wk, y_io, z_io, t_switch, stim0, opts, iopts, rec, snap, info, np.bool_(True))


# Dormand-Prince 5(4) tableau
C2, C3, C4, C5 = 1 / 5, 3 / 10, 4 / 5, 8 / 9
A21 = 1 / 5
A31, A32 = 3 / 40, 9 / 40
A41, A42, A43 = 44 / 45, -56 / 15, 32 / 9
A51, A52, A53, A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
A61, A62, A63, A64, A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
B1, B3, B4, B5, B6 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84
E1, E3, E4, E5, E6, E7 = 71 / 57600, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40
D1, D3, D4, D5 = -12715105075 / 11282082432, 87487479700 / 32700410799, -10690763975 / 1880347072, 701980252875 / 199316789632
D6, D7 = -1453857185 / 822651844, 69997945 / 29380423


@njit(cache=True, **NO_REFCOUNT)
def dense_coefficients(y0, y1, h, k1, k3, k4, k5, k6, k7, cont):
    """Rows of the 4th-order DOPRI5 continuous extension (Hairer's contd5) for the step y0 -> y1."""
    for i in range(y0.size):
        d = y1[i] - y0[i]
        r3 = h * k1[i] - d
        cont[0, i] = y0[i]
        cont[1, i] = d
        cont[2, i] = r3
        cont[3, i] = d - h * k7[i] - r3
        cont[4, i] = h * (D1 * k1[i] + D3 * k3[i] + D4 * k4[i] + D5 * k5[i] + D6 * k6[i] + D7 * k7[i])


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def dense_eval(cont, theta, out):
    """State at fraction theta of the step from the dense-output rows."""
    s = 1.0 - theta
    for i in range(out.size):
        out[i] = cont[0, i] + theta * (cont[1, i] + s * (cont[2, i] + theta * (cont[3, i] + s * cont[4, i])))


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def event_value(kind, rhs, model, t, y, z, stim, dy, w, opts):
    """Event function at (t, y): F_y for take-off, the lcerel guard margin for guards."""
    call_rhs(rhs, model, t, y, z, stim, dy, w)
    return w[W_FY] if kind == EV_TAKEOFF else guard_margin(w, opts[O_LCEREL_MIN], opts[O_LCEREL_MAX])


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def illinois_theta(a, b, ga, gb):
    """The next trial point of the Illinois method in (a, b): the secant root, or the midpoint when it falls outside."""
    theta = b - gb * (b - a) / (gb - ga) if gb != ga else 0.5 * (a + b)
    return theta if a < theta < b else 0.5 * (a + b)


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def illinois_bracket(theta, gt, a, b, ga, gb, side):
    """The Illinois method's new bracket (a, b, g(a), g(b), side) after the event function's value gt at theta."""
    if gt > 0.0:
        if side == 1:
            gb *= 0.5
        return theta, b, gt, gb, 1
    if side == -1:
        ga *= 0.5
    return a, theta, ga, gt, -1


@njit(cache=True, **NO_REFCOUNT)
def locate_event(kind, rhs, model, t0, h, g0, g1, cont, z, stim, ytmp, dy, w, opts):
    """Illinois root of the event function on the dense output in (t0, t0 + h]; returns theta (|dt| < 1e-10 s)."""
    a, b = 0.0, 1.0
    ga, gb = g0, g1
    side = np.int64(0)         # not the literal 0, which its first typing pass compiles illinois_bracket for
    theta = 1.0
    for _ in range(200):
        theta = illinois_theta(a, b, ga, gb)
        dense_eval(cont, theta, ytmp)
        gt = event_value(kind, rhs, model, t0 + theta * h, ytmp, z, stim, dy, w, opts)
        a, b, ga, gb, side = illinois_bracket(theta, gt, a, b, ga, gb, side)
        if (b - a) * h < 1e-10:
            break
    return b


@njit(cache=True, **NO_REFCOUNT)
def dopri5_stages(rhs, model, t, h, t1, y, z, stim, k, ys, y1, wt, w1):
    """One Dormand-Prince 5(4) trial step from (t, y), k[0] = y'(t): stages k[1..6] (k is 7 x ny), y1 and w1 at t1."""
    ny = y.size
    k1, k2, k3, k4, k5, k6, k7 = k[0], k[1], k[2], k[3], k[4], k[5], k[6]
    for i in range(ny):
        ys[i] = y[i] + h * A21 * k1[i]
    call_rhs(rhs, model, t + C2 * h, ys, z, stim, k2, wt)
    for i in range(ny):
        ys[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i])
    call_rhs(rhs, model, t + C3 * h, ys, z, stim, k3, wt)
    for i in range(ny):
        ys[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i])
    call_rhs(rhs, model, t + C4 * h, ys, z, stim, k4, wt)
    for i in range(ny):
        ys[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i])
    call_rhs(rhs, model, t + C5 * h, ys, z, stim, k5, wt)
    for i in range(ny):
        ys[i] = y[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i])
    call_rhs(rhs, model, t1, ys, z, stim, k6, wt)
    for i in range(ny):
        y1[i] = y[i] + h * (B1 * k1[i] + B3 * k3[i] + B4 * k4[i] + B5 * k5[i] + B6 * k6[i])
    call_rhs(rhs, model, t1, y1, z, stim, k7, w1)


@njit(cache=True, **NO_REFCOUNT)
def dopri5_error(h, y, y1, ys, k, rtol, atol):
    """(RMS error norm of the embedded 4th-order estimate, scale atol + rtol max(|y0|, |y1|), h|lambda|) (§8).

    One pass over the states: the error norm and DOPRI5's stiffness estimate h |k7 - k6| / |y1 - y6| from its last two
    stages (Hairer's dopri5; ys holds the 6th stage state), each summed in the order of a pass of its own.
    """
    err = 0.0
    num = 0.0
    den = 0.0
    ny = y.size
    for i in range(ny):
        e = h * (E1 * k[0, i] + E3 * k[2, i] + E4 * k[3, i] + E5 * k[4, i] + E6 * k[5, i] + E7 * k[6, i])
        sc = atol + rtol * max(abs(y[i]), abs(y1[i]))
        err += (e / sc) ** 2
        num += (k[6, i] - k[5, i]) ** 2
        den += (y1[i] - ys[i]) ** 2
    return math.sqrt(err / ny), (h * math.sqrt(num / den) if den > 0.0 else 0.0)



# ROS34PW2 (Rang & Angermann 2005, BIT 45:761): a 4-stage Rosenbrock-W method of order 3 (embedded order 2) whose
# order conditions hold for any matrix W = I - h gamma J; L-stable and stiffly accurate (docs/model.md §8)
RG = 4.3586652150845900e-01
RA21 = 8.7173304301691801e-01
RA31, RA32 = 8.4457060015369423e-01, -1.1299064236484185e-01     # a41 = a42 = 0, a43 = 1
RG21 = -8.7173304301691801e-01
RG31, RG32 = -9.0338057013044082e-01, 5.4180672388095326e-02
RG41, RG42, RG43 = 2.4212380706095346e-01, -1.2232505839045147e+00, 5.4526025533510214e-01
RB1, RB2, RB3, RB4 = 2.4212380706095346e-01, -1.2232505839045147e+00, 1.5452602553351020e+00, 4.3586652150845900e-01
RE1, RE2, RE3, RE4 = (RB1 - 3.7810903145819369e-01, RB2 + 9.6042292212423178e-02, RB3 - 0.5,
                      RB4 - 2.1793326075422950e-01)        # b - b_hat
RC2, RC3 = RA21, RA31 + RA32
STIFF_ENTER = 3          # accepted DOPRI5 steps with h|lambda| > 3.25 before the W step is tried (Hairer's dopri5)
STIFF_RESET = 6          # non-stiff accepted steps that reset that count
STIFF_HLAMBDA = 3.25     # DOPRI5's stability boundary on the negative real axis (~3.3)
STIFF_ON = 2.0           # ... and taken when h max|J_ii| of the CE block then reaches this (the stiffness is the block's)
JAC_DELTA = 1e-11        # relative finite-difference increment of the CE rows of the Jacobian
JAC_EVERY = 6            # accepted W steps per Jacobian: a W-method keeps its order with any W (docs/model.md §8)
JAC_SECANT = 1e-7        # relative half-width of the secants around the state (stiff_jacobian)


@njit(cache=True, **NO_REFCOUNT)
def stiff_jacobian(rhs, model, t, y, z, stim, f0, fp, yp, jd, jc, wt, n_block):
    """The CE rows of the Jacobian (8 rhs): diagonal d f_c/d y_c into jd, columns phi (4) and own gamma into jc (§8).

    The CE states of the block depend on the skeleton through phi and on their own muscle's gamma and CE state only
    (the Hill CE), so one rhs with all CE states perturbed gives the diagonal, one with all gammas the gamma entries,
    and one per segment angle the phi columns. Two more, all CE states moved by -+JAC_SECANT, give the secant slopes
    around the state: where one is steeper than the local slope (a CE beside a near-discontinuity of its F-v
    relation, §8), the CE's row is scaled to it (the ratio of its entries, which sets how the CE follows phi, kept).
    The W step's order holds for any matrix; jd is clipped to <= 0.
    """
    for i in range(jd.size):
        jd[i] = 0.0
    for c in range(5):                          # phi_0..phi_3, then all gammas at once
        copy_into(yp, y)
        if c < 4:
            yp[Y_PHI + c] = y[Y_PHI + c] + JAC_DELTA * max(abs(y[Y_PHI + c]), 1.0)
        else:
            for m in range(n_block):
                yp[Y_GAMMA + m] = y[Y_GAMMA + m] + JAC_DELTA * max(abs(y[Y_GAMMA + m]), 1.0)
        call_rhs(rhs, model, t, yp, z, stim, fp, wt)
        for m in range(n_block):
            j = Y_PHI + c if c < 4 else Y_GAMMA + m
            jc[m, c] = (fp[Y_CE + m] - f0[Y_CE + m]) / (yp[j] - y[j])
    copy_into(yp, y)
    for m in range(n_block):
        yp[Y_CE + m] = y[Y_CE + m] + JAC_DELTA * max(abs(y[Y_CE + m]), 1.0)
    call_rhs(rhs, model, t, yp, z, stim, fp, wt)
    for m in range(n_block):
        i = Y_CE + m
        jd[i] = (fp[i] - f0[i]) / (yp[i] - y[i])
    for side in range(2):
        for m in range(n_block):
            i = Y_CE + m
            d = JAC_SECANT * max(abs(y[i]), 1.0)
            yp[i] = y[i] + (d if side == 0 else -d)
        call_rhs(rhs, model, t, yp, z, stim, fp, wt)
        for m in range(n_block):
            i = Y_CE + m
            sec = (fp[i] - f0[i]) / (yp[i] - y[i])
            if jd[i] < 0.0 and sec < jd[i]:
                r = sec / jd[i]
                jd[i] = sec
                for c in range(5):
                    jc[m, c] *= r
    hmax = 0.0
    for m in range(n_block):
        i = Y_CE + m
        jd[i] = min(jd[i], 0.0)
        hmax = max(hmax, -jd[i])
    return hmax


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def w_stage(h, fs, y_u, K, jd, jc, n_block, ny):
    """Stage increment K = (I - h gamma A)^-1 (h fs + h A u), A = the CE rows (jc, jd): explicit outside the CE block.

    y_u holds u_i = sum_j gamma_ij K_j; W is lower block triangular.
    """
    for i in range(ny):
        K[i] = h * fs[i]
    hg = h * RG
    for m in range(n_block):
        i = Y_CE + m
        a_k = hg * (jc[m, 4] * K[Y_GAMMA + m]) + h * (jc[m, 4] * y_u[Y_GAMMA + m] + jd[i] * y_u[i])
        for c in range(4):
            a_k += hg * jc[m, c] * K[Y_PHI + c] + h * jc[m, c] * y_u[Y_PHI + c]
        K[i] = (h * fs[i] + a_k) / (1.0 - hg * jd[i])


@njit(cache=True, **NO_REFCOUNT)
def rosw_step(rhs, model, t, h, t1, y, z, stim, k, jd, jc, n_block, ys, yout, wt):
    """One ROS34PW2 step from (t, y), k[0] = y'(t), W = I - h gamma A with A the CE rows: k[1..4], yout at t1 (§8).

    W is lower block triangular (identity on the other states), so each solve is explicit per muscle; k[5] holds
    the stage derivative and yout the sums u_i = sum_j gamma_ij K_j until the last stage.
    """
    ny = y.size
    f0, K1, K2, K3, K4, fs = k[0], k[1], k[2], k[3], k[4], k[5]
    for i in range(ny):
        yout[i] = 0.0
    w_stage(h, f0, yout, K1, jd, jc, n_block, ny)
    for i in range(ny):
        ys[i] = y[i] + RA21 * K1[i]
        yout[i] = RG21 * K1[i]
    call_rhs(rhs, model, t + RC2 * h, ys, z, stim, fs, wt)
    w_stage(h, fs, yout, K2, jd, jc, n_block, ny)
    for i in range(ny):
        ys[i] = y[i] + RA31 * K1[i] + RA32 * K2[i]
        yout[i] = RG31 * K1[i] + RG32 * K2[i]
    call_rhs(rhs, model, t + RC3 * h, ys, z, stim, fs, wt)
    w_stage(h, fs, yout, K3, jd, jc, n_block, ny)
    for i in range(ny):
        ys[i] = y[i] + K3[i]
        yout[i] = RG41 * K1[i] + RG42 * K2[i] + RG43 * K3[i]
    call_rhs(rhs, model, t1, ys, z, stim, fs, wt)
    w_stage(h, fs, yout, K4, jd, jc, n_block, ny)
    for i in range(ny):
        yout[i] = y[i] + RB1 * K1[i] + RB2 * K2[i] + RB3 * K3[i] + RB4 * K4[i]


@njit(cache=True, forceinline=True, **NO_REFCOUNT)
def rosw_e(k, i):
    """State i of the embedded error estimate sum_j (b_j - b_hat_j) K_j of rosw_step."""
    return RE1 * k[1, i] + RE2 * k[2, i] + RE3 * k[3, i] + RE4 * k[4, i]


@njit(cache=True, **NO_REFCOUNT)
def rosw_error(y, y1, k, h, jd, jc, n_block, rtol, atol):
    """RMS norm of W^-1 (embedded error estimate of rosw_step) over the states but the CE work (§8).

    W^-1 = (I - h gamma A)^-1 filters the estimate (Shampine 1982; Hairer & Wanner II §IV.8 (8.20)): explicit per
    muscle, as in w_stage, and the identity outside the CE block. The CE work states are quadratures (nothing depends
    on them) and stay out of the W step's error test, as quadratures may in CVODES; scale atol + rtol max(|y0|, |y1|).
    """
    err = 0.0
    ny = y.size
    hg = h * RG
    for i in range(ny):
        if Y_WORK <= i < Y_WORK + NM:
            continue
        e = rosw_e(k, i)
        if Y_CE <= i < Y_CE + n_block:
            m = i - Y_CE
            a_e = jc[m, 4] * rosw_e(k, Y_GAMMA + m)
            for c in range(4):
                a_e += jc[m, c] * rosw_e(k, Y_PHI + c)
            e = (e + hg * a_e) / (1.0 - hg * jd[i])
        sc = atol + rtol * max(abs(y[i]), abs(y1[i]))
        err += (e / sc) ** 2
    return math.sqrt(err / (ny - NM))


@njit(cache=True)
def rosw_trial(rhs, model, t, h, y, z, stim, k, jd, jc, n_block, ys, y1, wt, rtol, atol):
    """One W step from (t, y), y'(t) first (k[0]): y1 at t + h, returns its error norm; the W step's test entry (§8)."""
    call_rhs(rhs, model, t, y, z, stim, k[0], wt)
    rosw_step(rhs, model, t, h, t + h, y, z, stim, k, jd, jc, n_block, ys, y1, wt)
    return rosw_error(y, y1, k, h, jd, jc, n_block, rtol, atol)


@njit(cache=True, **NO_REFCOUNT)
def locate_event_w(kind, rhs, model, t0, h, g0, g1, y, z, stim, k, jd, jc, n_block, ys, ytmp, w, opts):
    """Illinois root in (t0, t0 + h] of the event function on W steps of length theta h from (t0, y) (§8, §9).

    No interpolant: each trial is the W step itself, so the event state has the method's accuracy (|dt| < 1e-10 s).
    """
    a, b = 0.0, 1.0
    ga, gb = g0, g1
    side = np.int64(0)         # not the literal 0, which its first typing pass compiles illinois_bracket for
    theta = 1.0
    for _ in range(200):
        theta = illinois_theta(a, b, ga, gb)
        rosw_step(rhs, model, t0, theta * h, t0 + theta * h, y, z, stim, k, jd, jc, n_block, ys, ytmp, w)
        gt = event_value(kind, rhs, model, t0 + theta * h, ytmp, z, stim, k[5], w, opts)
        a, b, ga, gb, side = illinois_bracket(theta, gt, a, b, ga, gb, side)
        if (b - a) * h < 1e-10:
            break
    return b


@njit(cache=True, inline="always")       # once per kernel, inside it (docs/model.md §8)
def dopri5_steps(rhs, advance, model, wk, y_io, z_io, t_switch, stim0, opts, iopts, rec, snap, info):
    """The Dormand-Prince step loop on the buffers wk, with the stiff-phase W step (docs/model.md §8; allocates nothing)."""
    t_max, rtol, atol = opts[O_T_MAX], opts[O_RTOL], opts[O_ATOL]
    rec_dt, max_rec = opts[O_RECORD_DT], iopts[IO_MAX_REC]
    takeoff = iopts[IO_TAKEOFF] == 1
    max_steps = iopts[IO_MAX_STEPS]
    n_block = iopts[IO_STIFF_BLOCK]
    t_off = opts[O_T_OFF]
    y, y1, z, z_new, k, ys, ytmp, cont = wk.y, wk.y1, wk.z, wk.z_new, wk.k, wk.ys, wk.ytmp, wk.cont
    w0, w1, wt, stim, cnt, clk, jd, jc = wk.w0, wk.w1, wk.wt, wk.stim, wk.cnt, wk.clk, wk.jd, wk.jc
    t = 0.0
    stims_from_step_start(t, t_switch, stim0, stim)
    run_start(rhs, model, y, z, stim, opts, iopts, rec, snap, k[0], w0, cnt, clk)
    h = opts[O_H0]
    err = 0.0
    h_lambda = 0.0                    # DOPRI5's stiffness estimate h|lambda| of the last trial step
    beta = opts[O_PI_BETA]
    expo = 0.2 - 0.75 * beta          # PI control (Hairer, Norsett & Wanner II §IV.2; beta = 0: I control)
    err_old = 1e-4
    stiff = False                     # the step is the W step (a stiff phase), else DOPRI5
    jd_max = 0.0                      # max |J_ii| of jd at the step start (jd valid while stiff)
    n_stiff = 0                       # DOPRI5's stiffness counters (Hairer's iasti, nonsti)
    n_nonstiff = 0
    n_acc_w = 0                       # accepted steps: the W step's Jacobian is re-formed every JAC_EVERY of them
    while cnt[C_EVENT] == EV_NONE:
        if cnt[C_ACC] + cnt[C_REJ] >= max_steps or h < opts[O_H_MIN]:
            run_stop(ST_STEP_CAP, t, cnt, clk)
            break
        h = min(h, opts[O_H_MAX])
        # never step across a switch time or t_max
        t_lim = t_max
        for m in range(t_switch.size):
            if t < t_switch[m] < t_lim:
                t_lim = t_switch[m]
        at_limit = t + h >= t_lim - 1e-14
        if at_limit:
            h = t_lim - t
        t1 = t_lim if at_limit else t + h
        if stiff:
            rosw_step(rhs, model, t, h, t1, y, z, stim, k, jd, jc, n_block, ys, y1, wt)
            cnt[C_RHS] += 3
            err = rosw_error(y, y1, k, h, jd, jc, n_block, rtol, atol)
            if math.isfinite(err) and err <= 1.0:
                call_rhs(rhs, model, t1, y1, z, stim, k[6], w1)     # y'(t1): the next step's k[0]
                cnt[C_RHS] += 1
        else:
            dopri5_stages(rhs, model, t, h, t1, y, z, stim, k, ys, y1, wt, w1)
            cnt[C_RHS] += 6
            err, h_lambda = dopri5_error(h, y, y1, ys, k, rtol, atol)
        if not (math.isfinite(err) and all_finite_sum(w1)):
            cnt[C_REJ] += 1
            h *= 0.25
            continue
        if err > 1.0:
            cnt[C_REJ] += 1
            h *= max(0.2, 0.9 * err ** (-1.0 / 3.0)) if stiff else max(0.2, 0.9 * err ** -expo)
            continue
        cnt[C_ACC] += 1
        if n_block > 0 and not stiff:
            if h_lambda > STIFF_HLAMBDA:
                n_stiff += 1
                n_nonstiff = 0
            else:
                n_nonstiff += 1
                if n_nonstiff >= STIFF_RESET:
                    n_stiff = 0
        # events: take-off (F_y falls to 0) and the lcerel guards, the earliest in the step
        # (the kind as np.int64: a literal argument would compile each locator once per kind, §8.1)
        theta_ev = 2.0
        event = EV_NONE
        gm1 = guard_margin(w1, opts[O_LCEREL_MIN], opts[O_LCEREL_MAX])     # the step start's margin only for a crossing
        # the dense output only for a step with an event or a trajectory row in it (§8: the same rows, fewer steps)
        if not stiff and ((takeoff and w1[W_FY] <= 0.0) or gm1 < 0.0 or
                          (rec_dt > 0.0 and cnt[C_REC] < max_rec and cnt[C_REC] * rec_dt - t_off <= t1)):
            dense_coefficients(y, y1, h, k[0], k[2], k[3], k[4], k[5], k[6], cont)
        if stiff:
            if takeoff and w1[W_FY] <= 0.0:
                theta_ev = locate_event_w(np.int64(EV_TAKEOFF), rhs, model, t, h, w0[W_FY], w1[W_FY], y, z, stim, k, jd, jc,
                                          n_block, ys, ytmp, wt, opts)
                event = EV_TAKEOFF
            if gm1 < 0.0:
                gm0 = guard_margin(w0, opts[O_LCEREL_MIN], opts[O_LCEREL_MAX])
                th = locate_event_w(np.int64(EV_GUARD), rhs, model, t, h, gm0, gm1, y, z, stim, k, jd, jc, n_block, ys, ytmp, wt,
                                    opts)
                if th < theta_ev:
                    theta_ev = th
                    event = EV_GUARD
        else:
            if takeoff and w1[W_FY] <= 0.0:
                theta_ev = locate_event(np.int64(EV_TAKEOFF), rhs, model, t, h, w0[W_FY], w1[W_FY], cont, z, stim, ytmp, k[1],
                                        wt, opts)
                event = EV_TAKEOFF
            if gm1 < 0.0:
                gm0 = guard_margin(w0, opts[O_LCEREL_MIN], opts[O_LCEREL_MAX])
                th = locate_event(np.int64(EV_GUARD), rhs, model, t, h, gm0, gm1, cont, z, stim, ytmp, k[1], wt, opts)
                if th < theta_ev:
                    theta_ev = th
                    event = EV_GUARD
        t_end = t1 if event == EV_NONE else t + theta_ev * h
        # trajectory rows on the uniform grid inside this step (W step: the W step of that length)
        while rec_dt > 0.0 and cnt[C_REC] < max_rec and cnt[C_REC] * rec_dt - t_off <= t_end:
            tr = cnt[C_REC] * rec_dt - t_off
            if stiff:
                rosw_step(rhs, model, t, tr - t, tr, y, z, stim, k, jd, jc, n_block, ys, ytmp, wt)
            else:
                dense_eval(cont, (tr - t) / h, ytmp)
            call_rhs(rhs, model, tr, ytmp, z, stim, k[1], wt)
            record_row(rec, cnt[C_REC], tr + t_off, ytmp, wt)
            cnt[C_REC] += 1
        if event != EV_NONE:
            if stiff:
                rosw_step(rhs, model, t, theta_ev * h, t_end, y, z, stim, k, jd, jc, n_block, ys, y1, wt)
            else:
                dense_eval(cont, theta_ev, y1)
            call_rhs(rhs, model, t_end, y1, z, stim, k[1], w1)
        if not run_commit(advance, model, t, y, t_end, y1, z, z_new, stim, w0, w1, opts, cnt, clk):
            break
        z, z_new = z_new, z
        if event != EV_NONE:
            copy_into(y, y1)
            copy_into(w0, w1)
            run_stop(ST_LCEREL_OUT if event == EV_GUARD else ST_OK, t_end, cnt, clk)
            cnt[C_EVENT] = event
            break
        t = t1
        y, y1 = y1, y          # swap the state buffers (every trial step writes all of y1)
        copy_into(w0, w1)
        run_snapshot(snap, t, y, iopts, cnt[C_ACC], cnt)
        if at_limit:
            # a switch time (or t_max): new STIM, derivative recomputed (no FSAL across a switch)
            if t >= t_max - 1e-14:
                run_stop(ST_T_MAX, t, cnt, clk)
                break
            stims_from_step_start(t, t_switch, stim0, stim)
            call_rhs(rhs, model, t, y, z, stim, k[0], w0)
            cnt[C_RHS] += 1
            # the step controller restarts as at t = 0 (DOPRI5, h0): the steps after a switch depend only on the
            # state there, not on the steps before it (a common shift of all switch times is then invisible)
            h = opts[O_H0]
            err_old = 1e-4
            stiff = False
            n_stiff = 0
            n_nonstiff = 0
            continue
        copy_into(k[0], k[6])
        if stiff:
            h *= min(5.0, max(0.2, 0.9 * err ** (-1.0 / 3.0))) if err > 0.0 else 5.0
        else:
            h *= min(5.0, max(0.2, 0.9 * err ** -expo * err_old ** beta)) if err > 0.0 else 5.0
            err_old = max(err, 1e-4)
        n_acc_w += 1
        if n_block > 0 and ((stiff and n_acc_w % JAC_EVERY == 0) or (not stiff and n_stiff >= STIFF_ENTER)):
            # a stiff phase (docs/model.md §8): the W step while h max|J_ii| of the CE block is beyond DOPRI5's reach
            jd_max = stiff_jacobian(rhs, model, t, y, z, stim, k[0], k[5], ytmp, jd, jc, wt, n_block)
            cnt[C_RHS] += 8
            # once taken, the W step stays until the next switch time: beside the F_CE = 0 kink and the F-v jump on
            # the f_L floor one Jacobian is no measure of the stiffness (§8)
            was = stiff
            stiff = was or h * jd_max >= STIFF_ON
            n_stiff = 0
            if stiff != was:
                err_old = 1e-4
    return run_finish(y, z, y_io, z_io, w0, opts, iopts, rec, cnt, clk, info)


@njit(cache=True)               # compiled for INTEGRATOR_SIG on first use (Method.compiled)
def dopri5(rhs, advance, model, y_io, z_io, t_switch, stim0, opts, iopts, rec, snap, info):
    """Integrate with adaptive Dormand-Prince 5(4) (see module docstring); returns the status code."""
    m, wk = new_work(model, y_io, z_io, t_switch.size)
    return dopri5_steps(rhs, advance, m, wk, y_io, z_io, t_switch, stim0, opts, iopts, rec, snap, info)


def first_class(fn, sig):
    """The compiled function fn (a Numba dispatcher) for sig as a first-class function value, resolved once.

    A dispatcher passed to a kernel is resolved to its compiled address on every call (a compile-result lookup
    and type hashing in Python); the resolved value skips that (docs/model.md §8).
    """
    return CompileResultWAP(fn.get_compile_result(sig))


def function_at(fnty):
    """An intrinsic: the first-class function value of type fnty whose C wrapper is at address addr (an int64, §8).

    The value a first-class function argument unboxes to (C wrapper address; no Python object, no Numba-convention
    address, so calls go through the C wrapper as they do for a CompileResultWAP argument), built without the
    unboxing's Python calls (two imports, two signature unpicklings and two address look-ups per argument).
    """
    @intrinsic
    def at(typingctx, addr):
        def codegen(context, builder, sig, args):
            vp = context.get_value_type(types.voidptr)
            f = cgutils.create_struct_proxy(fnty)(context, builder)
            f.c_addr = builder.inttoptr(args[0], vp)
            f.py_addr = cgutils.get_null_value(vp)
            f.jit_addr = cgutils.get_null_value(vp)
            return f._getvalue()
        return fnty(types.int64), codegen
    return at


rhs_at = function_at(RHS_TYPE)
advance_at = function_at(ADVANCE_TYPE)
# a kernel with rhs and advance given as the addresses of their C wrappers (first_class(...).address) and its Work in
# the caller's buffers (work_buffers): what the Simulator calls, the first run through the type-checking dispatcher (§8)
ADDRESS_SIG = types.int64(types.int64, types.int64, *INTEGRATOR_SIG.args[2:], V, IV)


@njit(cache=True, **NO_REFCOUNT)
def heun_at(rhs, advance, model, y_io, z_io, t_switch, stim0, opts, iopts, rec, snap, info, fbuf, ibuf):
    """heun with rhs and advance at the addresses of their C wrappers, its Work in fbuf and ibuf (ADDRESS_SIG, §8)."""
    wk, ws = work_views(fbuf, ibuf, y_io, z_io, t_switch.size)
    return heun_steps(rhs_at(rhs), advance_at(advance), (model[0], model[1], model[2], model[3], ws), wk, y_io, z_io,
                      t_switch, stim0, opts, iopts, rec, snap, info, np.bool_(False))


@njit(cache=True, **NO_REFCOUNT)
def heun_ranged_at(rhs, advance, model, y_io, z_io, t_switch, stim0, opts, iopts, rec, snap, info, fbuf, ibuf):
    """heun_ranged with rhs and advance at the addresses of their C wrappers, its Work in fbuf and ibuf (§8)."""
    wk, ws = work_views(fbuf, ibuf, y_io, z_io, t_switch.size)
    return heun_steps(rhs_at(rhs), advance_at(advance), (model[0], model[1], model[2], model[3], ws), wk, y_io, z_io,
                      t_switch, stim0, opts, iopts, rec, snap, info, np.bool_(True))


@njit(cache=True, **NO_REFCOUNT)
def dopri5_at(rhs, advance, model, y_io, z_io, t_switch, stim0, opts, iopts, rec, snap, info, fbuf, ibuf):
    """dopri5 with rhs and advance at the addresses of their C wrappers, its Work in fbuf and ibuf (ADDRESS_SIG, §8)."""
    wk, ws = work_views(fbuf, ibuf, y_io, z_io, t_switch.size)
    return dopri5_steps(rhs_at(rhs), advance_at(advance), (model[0], model[1], model[2], model[3], ws), wk, y_io, z_io,
                        t_switch, stim0, opts, iopts, rec, snap, info)


ADDRESS_KERNELS = {"heun": heun_at, "heun_ranged": heun_ranged_at, "dopri5": dopri5_at}


def address_kernel(kernel):
    """The address form of kernel (heun, heun_ranged or dopri5) compiled for ADDRESS_SIG only (cache-loaded; §8)."""
    at = ADDRESS_KERNELS[kernel.py_func.__name__]
    if not at.overloads:
        at.compile(ADDRESS_SIG.args)
        at.disable_compile()                   # any other argument types are an error, not a new compile
    return at


def address_entry(kernel):
    """The compiled entry point (ADDRESS_SIG) of the address form of kernel (heun, heun_ranged or dopri5; §8)."""
    return address_kernel(kernel).overloads[ADDRESS_SIG.args].entry_point


class Method(NamedTuple):
    """An integration method of the registry: its kernel and how it sets the Simulator's options."""

    kernel: object                   # the kernel's dispatcher (INTEGRATOR_SIG)
    fixed_step: bool                 # True: steps on the dt grid (record_dt is rounded to it)
    always_breakpoint: bool          # True: the STIM of a step is that of its start (switch_mode ignored)
    ranged_kernel: object = None     # the kernel for a CE whose rhs reports its derivative's ranges (None: kernel)

    def kernel_for(self, ranged: bool = False):
        """The kernel (the ranged one for a CE with CESetup.dy_ranges), not compiled: the Simulator runs its address
        form (address_kernel), so the INTEGRATOR_SIG kernel compiles only when called itself (docs/model.md §8)."""
        return self.ranged_kernel if ranged and self.ranged_kernel is not None else self.kernel

    def compiled(self, ranged: bool = False):
        """The kernel (the ranged one for a CE with CESetup.dy_ranges) compiled for INTEGRATOR_SIG only, loaded
        from the Numba cache when it is there.

        Lazy, so that importing jumpopt.simulate loads no kernel and a run loads only the one it uses.
        """
        kernel = self.kernel_for(ranged)
        if not kernel.overloads:
            kernel.compile(INTEGRATOR_SIG.args)
            kernel.disable_compile()               # any other argument types are an error, not a new compile
        return kernel


# the integration methods by `integrator.method` (docs/model.md §8)
METHODS = {"heun": Method(heun, True, False, heun_ranged), "adaptive": Method(dopri5, False, True)}
