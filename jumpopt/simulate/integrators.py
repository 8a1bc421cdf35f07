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

Dormand-Prince 5(4) (Dormand & Prince 1980; dense output of Hairer, Norsett & Wanner, Solving ODEs I,
§II.6): error per step controlled in the RMS norm with scale atol + rtol max(|y0|, |y1|); steps never
cross a switch time, and at each switch time the step controller restarts from the initial step h0
as at t = 0 (so a common shift of all switch times leaves a start at rest exactly invisible);
take-off and guard crossings are located on the 4th-order dense output to 1e-10 s
by the Illinois method on the event function. Its clock may be offset: with opts[O_T_OFF] = t_off > 0 the switch
times are given relative to t_off, the state is held (exactly at rest) until then, and every reported time
(trajectory rows, t_stop, motion onset) is absolute; the Simulator uses this for a start at rest (docs/model.md §8).
A stall (max_steps or h < h_min) ends as ST_STEP_CAP.
"""
import math

import numpy as np
from numba import njit, types

from .layout import (
    ADVANCE_TYPE,
    IV,
    M2,
    N_SHARED,
    NW,
    RHS_TYPE,
    ST_LCEREL_OUT,
    ST_NON_FINITE,
    ST_OK,
    ST_STEP_CAP,
    ST_T_MAX,
    W_COMVY,
    W_COMY,
    W_FY,
    W_LCEREL,
    V,
)

# option vectors
O_DT, O_T_MAX, O_RECORD_DT, O_LCEREL_MIN, O_LCEREL_MAX, O_MOTION, O_RTOL, O_ATOL, O_H_MIN, O_H0, O_G, O_H_MAX, O_T_OFF = range(13)
N_OPTS = 13
IO_SWITCH_MODE, IO_TAKEOFF, IO_MAX_STEPS, IO_MAX_REC, IO_SNAP_EVERY, IO_MAX_SNAP = range(6)
N_IOPTS = 6
# info vector (output)
(I_STATUS, I_T_STOP, I_N_STEPS, I_N_REJECTED, I_N_RHS, I_T_MOTION, I_Y_LAST, I_N_REC, I_TAKEOFF,
 I_COMY, I_COMVY, I_N_SNAP) = range(12)
N_INFO = 12
REC_COLS = 1 + N_SHARED + NW

EV_NONE, EV_TAKEOFF, EV_GUARD = 0, 1, 2

INTEGRATOR_SIG = types.int64(RHS_TYPE, ADVANCE_TYPE, V, V, V, V, V, M2, V, IV, V, IV, V, V, M2, V, IV, M2)


@njit(cache=True)
def stims_stage(t, t_switch, stim0, out):
    """STIM at stage time t: 1 where t > T, else stim0 (docs/model.md §6)."""
    for m in range(t_switch.size):
        out[m] = 1.0 if t > t_switch[m] else stim0[m]


@njit(cache=True)
def stims_from_step_start(t0, t_switch, stim0, out):
    """STIM for every stage of a step starting at t0: switched where t0 >= T (right-hand limit)."""
    for m in range(t_switch.size):
        out[m] = 1.0 if t0 >= t_switch[m] else stim0[m]


@njit(cache=True)
def all_finite(v):
    """True when every entry is finite."""
    for x in v:
        if not math.isfinite(x):
            return False
    return True


@njit(cache=True)
def guard_margin(w, lo, hi):
    """Smallest distance of any lcerel inside (lo, hi); negative when a guard is crossed."""
    g = np.inf
    for m in range(6):
        lc = w[W_LCEREL + m]
        g = min(g, lc - lo, hi - lc)
    return g


@njit(cache=True)
def record_row(rec, k, t, y, w):
    """Store t, the shared states and w in row k of the trajectory buffer."""
    rec[k, 0] = t
    rec[k, 1:1 + N_SHARED] = y[:N_SHARED]
    rec[k, 1 + N_SHARED:] = w


@njit(cache=True)
def take_snapshot(snap, k, t, y, snap_idx):
    """Store t and the selected states y[snap_idx] in row k of the snapshot buffer."""
    snap[k, 0] = t
    for j in range(snap_idx.size):
        snap[k, 1 + j] = y[snap_idx[j]]


@njit(cache=True)
def track_motion(t0, v0, t1, v1, thr, t_motion):
    """Onset of upward COM motion: the last upward crossing of vy = thr (linear in the step), -1 after a fall below."""
    if v1 <= thr:
        return -1.0
    if v0 <= thr and t_motion < 0.0:
        return t0 + (t1 - t0) * (thr - v0) / (v1 - v0)
    return t_motion


@njit(cache=True)
def grid_time(n, inv_dt, dt):
    """Time of uniform grid point n: n/N when N = 1/dt is an integer (exact decimals), else n dt."""
    return n / inv_dt if inv_dt > 0.0 else n * dt


@njit(INTEGRATOR_SIG, cache=True)
def heun(rhs, advance, y0, z0, t_switch, stim0, sp, mp, cp, ip, opts, iopts, y_out, z_out, rec, info, snap_idx, snap):
    """Integrate with Heun's method (see module docstring); returns the status code."""
    dt, t_max = opts[O_DT], opts[O_T_MAX]
    nd = 1.0 / dt
    inv_dt = round(nd) if abs(nd - round(nd)) < 1e-9 * nd else 0.0
    breakpoint_mode = iopts[IO_SWITCH_MODE] == 1
    takeoff = iopts[IO_TAKEOFF] == 1
    lo, hi = opts[O_LCEREL_MIN], opts[O_LCEREL_MAX]
    rec_dt, max_rec = opts[O_RECORD_DT], iopts[IO_MAX_REC]
    ny = y0.size
    y = y0.copy()
    z = z0.copy()
    z_new = z0.copy()
    k1 = np.zeros(ny)
    k2 = np.zeros(ny)
    y1 = np.empty(ny)
    w0 = np.zeros(NW)      # rhs may leave CE-specific slots unwritten
    w1 = np.zeros(NW)
    stim = np.empty(6)
    t = 0.0
    n = 0
    n_rhs = 0
    n_rec = 0
    if breakpoint_mode:
        stims_from_step_start(0.0, t_switch, stim0, stim)
    else:
        stims_stage(0.0, t_switch, stim0, stim)
    rhs(t, y, z, stim, sp, mp, cp, ip, k1, w0)
    n_rhs += 1
    if rec_dt > 0.0 and max_rec > 0:
        record_row(rec, 0, 0.0, y, w0)
        n_rec = 1
    snap_every, max_snap = iopts[IO_SNAP_EVERY], iopts[IO_MAX_SNAP]
    n_snap = 0
    if snap_every > 0 and max_snap > 0:
        take_snapshot(snap, 0, 0.0, y, snap_idx)
        n_snap = 1
    n_taken = 0
    t_motion = -1.0
    status = ST_OK
    event = EV_NONE
    t_stop = 0.0
    frac = 0.0
    if takeoff and w0[W_FY] <= 0.0:
        event = EV_TAKEOFF
    y_last = w0[W_COMY]
    while event == EV_NONE:
        t_next = grid_time(n + 1, inv_dt, dt)
        on_grid = True
        if breakpoint_mode:
            for m in range(6):
                if t < t_switch[m] < t_next:
                    t_next = t_switch[m]
                    on_grid = False
        if t_next > t_max:
            t_next = t_max
            on_grid = False
        h = t_next - t
        if not breakpoint_mode:
            stims_stage(t_next, t_switch, stim0, stim)
        for i in range(ny):
            y1[i] = y[i] + h * k1[i]
        rhs(t_next, y1, z, stim, sp, mp, cp, ip, k2, w1)
        bad = 0.0
        for i in range(ny):
            y1[i] = y[i] + 0.5 * h * (k1[i] + k2[i])
            bad += 0.0 * y1[i]          # NaN as soon as any entry is NaN or inf
        # derivative at the new point, with the STIM of the next step's first stage
        if breakpoint_mode:
            stims_from_step_start(t_next, t_switch, stim0, stim)
        rhs(t_next, y1, z, stim, sp, mp, cp, ip, k2, w1)
        n_rhs += 2
        if not (bad == 0.0 and all_finite(w1)):
            status = ST_NON_FINITE
            t_stop = t
            break
        t_end = t_next
        if takeoff and w1[W_FY] <= 0.0:
            event = EV_TAKEOFF
            frac = w0[W_FY] / (w0[W_FY] - w1[W_FY])
            for i in range(ny):
                y1[i] = y[i] + frac * (y1[i] - y[i])
            t_end = t + frac * h
            rhs(t_end, y1, z, stim, sp, mp, cp, ip, k2, w1)
        st = advance(t, y, t_end, y1, z, z_new, stim, sp, mp, cp, ip)
        if st != ST_OK:
            status = st
            t_stop = t
            break
        z, z_new = z_new, z
        t_motion = track_motion(t, w0[W_COMVY], t_end, w1[W_COMVY], opts[O_MOTION], t_motion)
        y_last = w1[W_COMY]
        if event == EV_TAKEOFF:
            t_stop = t_end
            y[:] = y1
            w0[:] = w1
            break
        if guard_margin(w1, lo, hi) < 0.0:
            status = ST_LCEREL_OUT
            event = EV_GUARD
            t_stop = t_next
            y[:] = y1
            w0[:] = w1
            break
        if on_grid:
            n += 1
        n_taken += 1
        t = t_next
        y, y1 = y1, y          # swap buffers instead of copying (the CE states can be 10^5 long)
        w0[:] = w1
        k1, k2 = k2, k1
        if snap_every > 0 and n_snap < max_snap and n_taken % snap_every == 0:
            take_snapshot(snap, n_snap, t, y, snap_idx)
            n_snap += 1
        if rec_dt > 0.0 and n_rec < max_rec and t >= n_rec * rec_dt - 1e-12 * rec_dt:
            record_row(rec, n_rec, t, y, w0)
            n_rec += 1
        if t >= t_max - 1e-12:
            status = ST_T_MAX
            t_stop = t
            break
    if rec_dt > 0.0 and 0 < n_rec < max_rec and t_stop > rec[n_rec - 1, 0]:
        record_row(rec, n_rec, t_stop, y, w0)
        n_rec += 1
    y_out[:] = y
    z_out[:] = z
    info[I_STATUS] = status
    info[I_T_STOP] = t_stop
    info[I_N_STEPS] = n
    info[I_N_REJECTED] = 0
    info[I_N_RHS] = n_rhs
    info[I_T_MOTION] = t_motion
    info[I_Y_LAST] = y_last
    info[I_N_REC] = n_rec
    info[I_TAKEOFF] = 1.0 if event == EV_TAKEOFF else 0.0
    info[I_COMY] = w0[W_COMY]
    info[I_COMVY] = w0[W_COMVY]
    info[I_N_SNAP] = n_snap
    return status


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


@njit(cache=True)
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


@njit(cache=True)
def dense_eval(cont, theta, out):
    """State at fraction theta of the step from the dense-output rows."""
    s = 1.0 - theta
    for i in range(out.size):
        out[i] = cont[0, i] + theta * (cont[1, i] + s * (cont[2, i] + theta * (cont[3, i] + s * cont[4, i])))


@njit(cache=True)
def event_value(kind, rhs, t, y, z, stim, sp, mp, cp, ip, dy, w, lo, hi):
    """Event function at (t, y): F_y for take-off, the lcerel guard margin for guards."""
    rhs(t, y, z, stim, sp, mp, cp, ip, dy, w)
    return w[W_FY] if kind == EV_TAKEOFF else guard_margin(w, lo, hi)


@njit(cache=True)
def locate_event(kind, rhs, t0, h, g0, g1, cont, z, stim, sp, mp, cp, ip, ytmp, dy, w, lo, hi):
    """Illinois root of the event function on the dense output in (t0, t0 + h]; returns theta (|dt| < 1e-10 s)."""
    a, b = 0.0, 1.0
    ga, gb = g0, g1
    side = 0
    theta = 1.0
    for _ in range(200):
        theta = b - gb * (b - a) / (gb - ga) if gb != ga else 0.5 * (a + b)
        if not (a < theta < b):
            theta = 0.5 * (a + b)
        dense_eval(cont, theta, ytmp)
        gt = event_value(kind, rhs, t0 + theta * h, ytmp, z, stim, sp, mp, cp, ip, dy, w, lo, hi)
        if gt > 0.0:
            a, ga = theta, gt
            if side == 1:
                gb *= 0.5
            side = 1
        else:
            b, gb = theta, gt
            if side == -1:
                ga *= 0.5
            side = -1
        if (b - a) * h < 1e-10:
            break
    return b


@njit(INTEGRATOR_SIG, cache=True)
def dopri5(rhs, advance, y0, z0, t_switch, stim0, sp, mp, cp, ip, opts, iopts, y_out, z_out, rec, info, snap_idx, snap):
    """Integrate with adaptive Dormand-Prince 5(4) (see module docstring); returns the status code."""
    t_max, rtol, atol = opts[O_T_MAX], opts[O_RTOL], opts[O_ATOL]
    lo, hi = opts[O_LCEREL_MIN], opts[O_LCEREL_MAX]
    rec_dt, max_rec = opts[O_RECORD_DT], iopts[IO_MAX_REC]
    takeoff = iopts[IO_TAKEOFF] == 1
    max_steps = iopts[IO_MAX_STEPS]
    ny = y0.size
    y = y0.copy()
    z = z0.copy()
    z_new = z0.copy()
    k1, k2, k3, k4 = np.zeros(ny), np.zeros(ny), np.zeros(ny), np.zeros(ny)
    k5, k6, k7 = np.zeros(ny), np.zeros(ny), np.zeros(ny)
    ys, y1, ytmp = np.empty(ny), np.empty(ny), np.empty(ny)
    cont = np.empty((5, ny))
    w0, w1, wt = np.zeros(NW), np.zeros(NW), np.zeros(NW)
    stim = np.empty(6)
    t = 0.0
    stims_from_step_start(t, t_switch, stim0, stim)
    rhs(t, y, z, stim, sp, mp, cp, ip, k1, w0)
    n_rhs = 1
    n_rec = 0
    t_off = opts[O_T_OFF]
    if rec_dt > 0.0 and max_rec > 0:
        record_row(rec, 0, 0.0, y, w0)
        n_rec = 1
        # a start at rest held until t_off: its rows (absolute time k rec_dt < t_off) are the start itself
        while n_rec < max_rec and n_rec * rec_dt < t_off - 1e-9 * rec_dt:
            record_row(rec, n_rec, n_rec * rec_dt, y, w0)
            n_rec += 1
    snap_every, max_snap = iopts[IO_SNAP_EVERY], iopts[IO_MAX_SNAP]
    n_snap = 0
    if snap_every > 0 and max_snap > 0:
        take_snapshot(snap, 0, 0.0, y, snap_idx)
        n_snap = 1
    h = opts[O_H0]
    n_acc = 0
    n_rej = 0
    status = ST_OK
    event = EV_NONE
    t_stop = 0.0
    t_motion = -1.0
    y_last = w0[W_COMY]
    if takeoff and w0[W_FY] <= 0.0:
        event = EV_TAKEOFF
    while event == EV_NONE:
        if n_acc + n_rej >= max_steps or h < opts[O_H_MIN]:
            status = ST_STEP_CAP
            t_stop = t
            break
        h = min(h, opts[O_H_MAX])
        # never step across a switch time or t_max
        t_lim = t_max
        for m in range(6):
            if t < t_switch[m] < t_lim:
                t_lim = t_switch[m]
        at_limit = t + h >= t_lim - 1e-14
        if at_limit:
            h = t_lim - t
        t1 = t_lim if at_limit else t + h
        for i in range(ny):
            ys[i] = y[i] + h * A21 * k1[i]
        rhs(t + C2 * h, ys, z, stim, sp, mp, cp, ip, k2, wt)
        for i in range(ny):
            ys[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i])
        rhs(t + C3 * h, ys, z, stim, sp, mp, cp, ip, k3, wt)
        for i in range(ny):
            ys[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i])
        rhs(t + C4 * h, ys, z, stim, sp, mp, cp, ip, k4, wt)
        for i in range(ny):
            ys[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i])
        rhs(t + C5 * h, ys, z, stim, sp, mp, cp, ip, k5, wt)
        for i in range(ny):
            ys[i] = y[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i])
        rhs(t1, ys, z, stim, sp, mp, cp, ip, k6, wt)
        for i in range(ny):
            y1[i] = y[i] + h * (B1 * k1[i] + B3 * k3[i] + B4 * k4[i] + B5 * k5[i] + B6 * k6[i])
        rhs(t1, y1, z, stim, sp, mp, cp, ip, k7, w1)
        n_rhs += 6
        err = 0.0
        for i in range(ny):
            e = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i])
            sc = atol + rtol * max(abs(y[i]), abs(y1[i]))
            err += (e / sc) ** 2
        err = math.sqrt(err / ny)
        if not (math.isfinite(err) and all_finite(w1)):
            n_rej += 1
            h *= 0.25
            continue
        if err > 1.0:
            n_rej += 1
            h *= max(0.2, 0.9 * err ** -0.2)
            continue
        n_acc += 1
        dense_coefficients(y, y1, h, k1, k3, k4, k5, k6, k7, cont)
        # events: take-off (F_y falls to 0) and the lcerel guards, the earliest in the step
        theta_ev = 2.0
        if takeoff and w1[W_FY] <= 0.0:
            theta_ev = locate_event(EV_TAKEOFF, rhs, t, h, w0[W_FY], w1[W_FY], cont, z, stim, sp, mp, cp, ip,
                                    ytmp, k2, wt, lo, hi)
            event = EV_TAKEOFF
        gm1 = guard_margin(w1, lo, hi)
        if gm1 < 0.0:
            th = locate_event(EV_GUARD, rhs, t, h, guard_margin(w0, lo, hi), gm1, cont, z, stim, sp, mp, cp, ip,
                              ytmp, k2, wt, lo, hi)
            if th < theta_ev:
                theta_ev = th
                event = EV_GUARD
        t_end = t1 if event == EV_NONE else t + theta_ev * h
        # trajectory rows on the uniform grid inside this step
        while rec_dt > 0.0 and n_rec < max_rec and n_rec * rec_dt - t_off <= t_end:
            tr = n_rec * rec_dt - t_off
            dense_eval(cont, (tr - t) / h, ytmp)
            rhs(tr, ytmp, z, stim, sp, mp, cp, ip, k2, wt)
            record_row(rec, n_rec, tr + t_off, ytmp, wt)
            n_rec += 1
        if event != EV_NONE:
            dense_eval(cont, theta_ev, y1)
            rhs(t_end, y1, z, stim, sp, mp, cp, ip, k2, w1)
        st = advance(t, y, t_end, y1, z, z_new, stim, sp, mp, cp, ip)
        if st != ST_OK:
            status = st
            t_stop = t
            break
        z, z_new = z_new, z
        t_motion = track_motion(t, w0[W_COMVY], t_end, w1[W_COMVY], opts[O_MOTION], t_motion)
        y_last = w1[W_COMY]
        if event != EV_NONE:
            y[:] = y1
            w0[:] = w1
            t_stop = t_end
            if event == EV_GUARD:
                status = ST_LCEREL_OUT
            break
        t = t1
        y[:] = y1
        w0[:] = w1
        if snap_every > 0 and n_snap < max_snap and n_acc % snap_every == 0:
            take_snapshot(snap, n_snap, t, y, snap_idx)
            n_snap += 1
        if at_limit:
            # a switch time (or t_max): new STIM, derivative recomputed (no FSAL across a switch)
            if t >= t_max - 1e-14:
                status = ST_T_MAX
                t_stop = t
                break
            stims_from_step_start(t, t_switch, stim0, stim)
            rhs(t, y, z, stim, sp, mp, cp, ip, k1, w0)
            n_rhs += 1
            # the step controller restarts as at t = 0: the steps after a switch depend only on the state
            # there, not on the steps before it (a common shift of all switch times is then invisible)
            h = opts[O_H0]
            continue
        else:
            k1[:] = k7
        h *= min(5.0, max(0.2, 0.9 * err ** -0.2)) if err > 0.0 else 5.0
    if rec_dt > 0.0 and n_rec < max_rec and n_rec > 0 and t_stop + t_off > rec[n_rec - 1, 0]:
        record_row(rec, n_rec, t_stop + t_off, y, w0)
        n_rec += 1
    y_out[:] = y
    z_out[:] = z
    info[I_STATUS] = status
    info[I_T_STOP] = t_stop + t_off
    info[I_N_STEPS] = n_acc
    info[I_N_REJECTED] = n_rej
    info[I_N_RHS] = n_rhs
    info[I_T_MOTION] = t_motion + t_off if t_motion >= 0.0 else t_motion
    info[I_Y_LAST] = y_last
    info[I_N_REC] = n_rec
    info[I_TAKEOFF] = 1.0 if event == EV_TAKEOFF else 0.0
    info[I_COMY] = w0[W_COMY]
    info[I_COMVY] = w0[W_COMVY]
    info[I_N_SNAP] = n_snap
    return status
