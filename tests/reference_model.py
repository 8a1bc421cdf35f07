"""An independent plain-NumPy implementation of the squat-jump push-off, integrated with SciPy.

This is the reference against which the jumpopt integrators are tested. It is written directly from
`docs/model.md` (§2 skeleton in the 4x4 mass-matrix form and heel contact, §3 MTC geometry, §4 SEE/PEE/CE,
§5 activation, §6 stimulation, §9 take-off, guards and height) and does NOT
import any of jumpopt's physics (jumpopt.model.*, jumpopt.simulate.*). From jumpopt it takes only the
config (model flags, activation constants, integrator guards), the raw parameter-set tables and -- in
`initial_state` -- the equilibrium start, which is tested elsewhere.

State vector (26): phi1..4, phid1..4, gamma1..6, lcerel1..6, W1..6 (CE work, J; dW/dt = F_CE * (-v_CE)).
Muscle order sol gas vas rec glu ham; segment order feet, shanks, thighs, HAT.

Integration: `solve_ivp` (DOP853, rtol = atol = 1e-12 by default) split at the sorted switch times inside
(0, t_max), so that STIM is constant on each piece (STIM = stim0 for t <= T, 1 for t > T: on the piece
that starts at T the muscle is on). Terminal events: take-off (F_y falls through 0, direction -1) and the
lcerel guards (lcerel - lo, hi - lcerel, direction -1). When DOP853 fails or needs too many RHS calls
(a stall, near the f_L floor, docs/model.md §4), the whole run is redone with Radau (rtol 1e-10).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

N_STATE = 26
I_PHI, I_PHID, I_GAM, I_LCE, I_W = 0, 4, 8, 14, 20
MUSCLES = ("sol", "gas", "vas", "rec", "glu", "ham")


class _Stall(Exception):
    """Raised inside the RHS when a solve exceeds its budget of RHS calls or wall time."""


@dataclass
class RefModel:
    """All numbers the RHS needs, as plain floats / small arrays (SI units)."""

    # skeleton
    l: np.ndarray
    d: np.ndarray
    m: np.ndarray
    I: np.ndarray
    g: float
    A: np.ndarray          # a_ik (4x4): l_k for k < i, d_i for k = i, 0 for k > i
    mA: np.ndarray         # sum_i m_i a_ij a_ik (4x4)
    ma: np.ndarray         # sum_i m_i a_ij (4)
    M_total: float
    heel_on: bool
    heel_angle: float
    heel_k: float
    heel_c: float
    muscles_on: bool
    # muscles
    fmax: np.ndarray
    lce_opt: np.ndarray
    lse0: np.ndarray
    kse: np.ndarray
    kpe: np.ndarray
    lpe0: np.ndarray       # PEE slack length, m
    pee_on: bool
    a0: np.ndarray         # (3, 6) ankle, knee, hip
    a1: np.ndarray
    a2: np.ndarray
    width: float
    arel: float
    brel: float
    slopfac: float
    fasympt: float
    sloplin: float
    quartic: bool
    fl_floor: float
    fv2019: bool
    # activation
    lemaire: bool
    tau_act: float
    tau_deact: float
    k_act: float
    n_act: float
    q_min: float
    rm: float
    c_hatze: float
    q0_hatze: float
    rldak: float
    ints: float
    getal: float
    exphat: float


def build_model(config) -> RefModel:
    """The reference model's numbers from a jumpopt config and its raw parameter-set tables."""
    from jumpopt.config import load_parameter_set

    p = load_parameter_set(config)
    mc, ac = config.model, config.activation
    seg, mus = p["segments"], p["muscles"]
    l = np.array(seg["length"], float)
    d = np.array(seg["com_from_distal"], float)
    m = np.array(seg["mass"], float)
    I = np.array(seg["inertia"], float)
    A = np.zeros((4, 4))
    for i in range(4):
        for k in range(i):
            A[i, k] = l[k]
        A[i, i] = d[i]
    mA = np.einsum("i,ij,ik->jk", m, A, A)
    ma = m @ A
    fmax = np.array(mus["fmax"], float)
    lce_opt = np.array(mus["lce_opt"], float)
    lse0 = np.array(mus["lse_slack"], float)
    w = float(mus["width"])
    kse = fmax / (float(mus["see_strain_at_fmax"]) * lse0) ** 2
    slack_rel = float(mus["pee_slack_rel"])
    kpe = float(mus["pee_force_at_width"]) * fmax / ((1.0 + w - slack_rel) * lce_opt) ** 2
    joints = ("ankle", "knee", "hip")
    a0 = np.array([mus["mtc_a0"][j] for j in joints], float)
    a1 = np.array([mus["mtc_a1"][j] for j in joints], float)
    a2 = np.array([mus["mtc_a2"][j] for j in joints], float)
    quartic = mc.force_length == "quartic"
    fl_floor = mc.fl_floor if mc.fl_floor is not None else (1e-6 if quartic else 1e-5)
    hz = p["hatze"]
    return RefModel(
        l=l, d=d, m=m, I=I, g=float(mc.gravity), A=A, mA=mA, ma=ma, M_total=float(m.sum()),
        heel_on=bool(mc.heel_contact), heel_angle=float(seg["heel_angle"]),
        heel_k=float(mc.heel_stiffness if mc.heel_stiffness is not None else seg["heel_stiffness"]),
        heel_c=float(mc.heel_damping), muscles_on=bool(mc.muscle_forces),
        fmax=fmax, lce_opt=lce_opt, lse0=lse0, kse=kse, kpe=kpe, lpe0=slack_rel * lce_opt,
        pee_on=bool(mc.pee), a0=a0, a1=a1, a2=a2, width=w, arel=float(mus["arel"]), brel=float(mus["brel"]),
        slopfac=float(mus["slopfac"]), fasympt=float(mus["fasympt"]), sloplin=float(mus["sloplin"]),
        quartic=quartic, fl_floor=float(fl_floor), fv2019=mc.force_velocity == "2019",
        lemaire=mc.activation == "lemaire", tau_act=float(ac.tau_act), tau_deact=float(ac.tau_deact),
        k_act=float(ac.k), n_act=float(ac.n), q_min=float(ac.q_min),
        rm=float(hz["rm"]), c_hatze=float(hz["c"]), q0_hatze=float(hz["q0"]), rldak=float(hz["rldak"]),
        ints=float(hz["ints"]), getal=float(ac.getal if ac.getal is not None else hz["getal"]),
        exphat=float(ac.exphat if ac.exphat is not None else hz["exphat"]),
    )


# ------------------------------------------------------------------------------------------------
# model pieces (each a direct transcription of one docs/model.md section)


def relative_angles(phi):
    """(ankle, knee, hip) relative joint angles, docs/model.md §2."""
    return np.array([phi[1] - phi[0], phi[2] - phi[1], phi[3] - phi[2]])


def mtc_geometry(mdl: RefModel, phi):
    """MTC lengths (6) and moment arms r_jm (3 joints x 6), docs/model.md §3."""
    pr = relative_angles(phi)[:, None]
    L = (mdl.a0 + mdl.a1 * pr + mdl.a2 * pr * pr).sum(axis=0)
    r = mdl.a1 + 2.0 * mdl.a2 * pr
    return L, r


def force_length(mdl: RefModel, lcerel):
    """Isometric CE force-length f_L, docs/model.md §4 (quartic or parabola, with floor)."""
    u = (lcerel - 1.0) / mdl.width
    f = 1.0 - (u ** 4 if mdl.quartic else u * u)
    return np.maximum(f, mdl.fl_floor)


def active_state(mdl: RefModel, gamma, lcerel):
    """q from gamma, docs/model.md §5 (Hatze, length dependent) or docs/model.md §5 (Lemaire)."""
    if mdl.lemaire:
        gn = np.maximum(gamma, 0.0) ** mdl.n_act
        kn = mdl.k_act ** mdl.n_act
        return np.maximum(mdl.q_min, (1.0 + kn) * gn / (gn + kn))
    rho = mdl.getal * (mdl.rldak ** mdl.ints - 1.0) / ((mdl.rldak / lcerel) ** mdl.ints - 1.0)
    z = np.maximum(rho * gamma, 0.0) ** mdl.exphat
    return (mdl.q0_hatze + z) / (1.0 + z)


def gamma_dot(mdl: RefModel, gamma, stim):
    """dgamma/dt, docs/model.md §5."""
    if mdl.lemaire:
        tau = np.where(stim >= gamma, mdl.tau_act, mdl.tau_deact)
        return (stim - gamma) / tau
    return mdl.rm * (mdl.c_hatze * stim - gamma)


def fv_velocity(mdl: RefModel, fcerel, q, fl, lcerel):
    """vcerel (lce_opt/s) from the CE force by inverting the Hill F-v relation, docs/model.md §4."""
    x = fcerel / q
    if mdl.fv2019:
        vfact = np.ones_like(q)
        ap = mdl.arel * fl
    else:
        vfact = np.minimum(1.0, q / 0.3)
        ap = np.where(lcerel <= 1.0, mdl.arel, mdl.arel * fl)
    v = np.empty_like(x)
    conc = x <= fl
    v[conc] = (vfact * mdl.brel * (x - fl) / (x + ap))[conc]
    ecc = ~conc
    if np.any(ecc):
        x, fl, ap, vfact = x[ecc], fl[ecc], ap[ecc], vfact[ecc]
        p2 = -mdl.fasympt * fl
        p1 = -vfact * mdl.brel * (fl + p2) ** 2 / (mdl.slopfac * (fl + ap))
        p3 = -p1 / (fl + p2)
        vs = vfact * mdl.sloplin
        xstar = -np.sqrt(-p1 / vs) - p2
        on_hyp = x <= xstar
        hyp = p1 / np.where(on_hyp, x + p2, -1.0) + p3      # x + p2 <= -sqrt(-p1/vs) < 0 on the hyperbola
        lin = vs * (x + p2) + p3 + 2.0 * np.sqrt(-p1 * vs)
        v[ecc] = np.where(on_hyp, hyp, lin)
    return v


def muscle_forces(mdl: RefModel, phi, lcerel):
    """SEE force, PEE force, CE force (N) and MTC lengths, moment arms, docs/model.md §4."""
    L, r = mtc_geometry(mdl, phi)
    lce = lcerel * mdl.lce_opt
    dse = L - lce - mdl.lse0
    fse = np.where(dse > 0.0, mdl.kse * dse * dse, 0.0)
    if mdl.pee_on:
        dpe = lce - mdl.lpe0
        fpe = np.where(dpe > 0.0, mdl.kpe * dpe * dpe, 0.0)
    else:
        fpe = np.zeros(6)
    fce = np.maximum(fse - fpe, 0.0)
    return fse, fpe, fce, L, r


def joint_moments(mdl: RefModel, phi, phid, fse, r):
    """(M_1 heel, M_ankle, M_knee, M_hip) in N m, docs/model.md §3 and the heel spring of docs/model.md §2."""
    Mj = np.zeros(4)
    if mdl.muscles_on:
        Mj[1:] = -(r * fse).sum(axis=1)
    if mdl.heel_on and phi[0] > mdl.heel_angle:
        Mj[0] = -mdl.heel_k * (phi[0] - mdl.heel_angle) - mdl.heel_c * phid[0]
    return Mj


def skeleton_accel(mdl: RefModel, phi, phid, Mj):
    """phi-double-dot from M(phi) phidd = c + Q_g + Q_M (docs/model.md §2), toe hinged at the origin."""
    dphi = phi[:, None] - phi[None, :]           # phi_j - phi_k
    Mmat = mdl.mA * np.cos(dphi) + np.diag(mdl.I)
    c = (mdl.mA * np.sin(-dphi) * (phid * phid)[None, :]).sum(axis=1)   # sin(phi_k - phi_j)
    Qg = -mdl.g * np.cos(phi) * mdl.ma
    QM = Mj - np.append(Mj[1:], 0.0)
    return np.linalg.solve(Mmat, c + Qg + QM)


def com_kinematics(mdl: RefModel, phi, phid, phidd=None):
    """Whole-body COM (x, y), its velocity (vx, vy) and, with phidd, its acceleration (ax, ay); docs/model.md §2."""
    cs, sn = np.cos(phi), np.sin(phi)
    w = mdl.ma / mdl.M_total                    # sum_i m_i a_ik / M
    pos = np.array([w @ cs, w @ sn])
    vel = np.array([-(w @ (sn * phid)), w @ (cs * phid)])
    if phidd is None:
        return pos, vel
    acc = np.array([w @ (-sn * phidd - cs * phid ** 2), w @ (cs * phidd - sn * phid ** 2)])
    return pos, vel, acc


def evaluate(mdl: RefModel, y, stim):
    """Everything at one state: dict with ydot, F_y (toe vertical force), forces, moments, COM."""
    phi, phid = y[I_PHI:I_PHI + 4], y[I_PHID:I_PHID + 4]
    gam, lcerel = y[I_GAM:I_GAM + 6], y[I_LCE:I_LCE + 6]
    fse, fpe, fce, L, r = muscle_forces(mdl, phi, lcerel)
    Mj = joint_moments(mdl, phi, phid, fse, r)
    phidd = skeleton_accel(mdl, phi, phid, Mj)
    q = active_state(mdl, gam, lcerel)
    fl = force_length(mdl, lcerel)
    vcerel = fv_velocity(mdl, fce / mdl.fmax, q, fl, lcerel)
    ydot = np.empty(N_STATE)
    ydot[I_PHI:I_PHI + 4] = phid
    ydot[I_PHID:I_PHID + 4] = phidd
    ydot[I_GAM:I_GAM + 6] = gamma_dot(mdl, gam, stim)
    ydot[I_LCE:I_LCE + 6] = vcerel
    ydot[I_W:I_W + 6] = fce * (-vcerel * mdl.lce_opt)
    pos, vel, acc = com_kinematics(mdl, phi, phid, phidd)
    Fy = mdl.M_total * (acc[1] + mdl.g)
    return dict(ydot=ydot, Fy=Fy, Fx=mdl.M_total * acc[0], fse=fse, fpe=fpe, fce=fce, lmtc=L, moments=Mj,
                q=q, vcerel=vcerel, com=pos, com_v=vel, phidd=phidd)


# ------------------------------------------------------------------------------------------------
# initial state and the integration


def initial_state(config):
    """(y0, stim0) from jumpopt's equilibrium start (tested elsewhere); CE work starts at 0."""
    from jumpopt.simulate import Simulator

    init = Simulator(config).init
    y0 = np.zeros(N_STATE)
    y0[I_PHI:I_PHI + 4] = init.phi
    y0[I_PHID:I_PHID + 4] = init.phid
    y0[I_GAM:I_GAM + 6] = init.gamma
    y0[I_LCE:I_LCE + 6] = init.lcerel
    return y0, np.array(init.stim0, float)


def height_of(mdl: RefModel, y):
    """Peak COM height from a take-off state, docs/model.md §9 (g = the config's gravity)."""
    pos, vel = com_kinematics(mdl, y[I_PHI:I_PHI + 4], y[I_PHID:I_PHID + 4])
    return float(pos[1] + max(vel[1], 0.0) ** 2 / (2.0 * mdl.g))


class PiecewiseSolution:
    """Dense output over the concatenated solve_ivp pieces; sol(t) -> state (26,) or (26, n)."""

    def __init__(self, pieces):
        self.pieces = pieces           # list of (t0, t1, OdeSolution)

    def __call__(self, t):
        t = np.atleast_1d(np.asarray(t, float))
        out = np.empty((N_STATE, t.size))
        for j, tj in enumerate(t):
            for k, (t0, t1, s) in enumerate(self.pieces):
                if tj <= t1 or k == len(self.pieces) - 1:
                    out[:, j] = s(min(max(tj, t0), t1))
                    break
        return out[:, 0] if out.shape[1] == 1 else out

    @property
    def t_end(self):
        return self.pieces[-1][1]


def _solve(mdl, y0, stim0, T, t_max, lo, hi, method, rtol, atol, max_nfev, max_seconds):
    """One integration over all pieces; raises _Stall when the budget is exceeded."""
    T = np.asarray(T, float)
    cuts = sorted({float(t) for t in T if 0.0 < t < t_max})
    edges = [0.0] + cuts + [t_max]
    counter = {"n": 0}
    t_start = time.perf_counter()

    def make_rhs(stim):
        def rhs(t, y):
            counter["n"] += 1
            if counter["n"] % 2000 == 0 and (counter["n"] > max_nfev or time.perf_counter() - t_start > max_seconds):
                raise _Stall
            return evaluate(mdl, y, stim)["ydot"]
        return rhs

    def make_events(stim):
        def takeoff(t, y):
            return evaluate(mdl, y, stim)["Fy"]
        takeoff.terminal, takeoff.direction = True, -1
        evs = [takeoff]
        for mi in range(6):
            def low(t, y, mi=mi):
                return y[I_LCE + mi] - lo
            def high(t, y, mi=mi):
                return hi - y[I_LCE + mi]
            for f in (low, high):
                f.terminal, f.direction = True, -1
                evs.append(f)
        return evs

    y = np.array(y0, float)
    pieces = []
    status, t_stop = "t_max", t_max
    for a, b in zip(edges[:-1], edges[1:]):
        stim = np.where(T <= a, 1.0, stim0)          # on the piece starting at a, t > T iff T <= a
        sol = solve_ivp(make_rhs(stim), (a, b), y, method=method, rtol=rtol, atol=atol,
                        dense_output=True, events=make_events(stim))
        if sol.status < 0:
            raise _Stall(sol.message)
        pieces.append((a, float(sol.t[-1]), sol.sol))
        y = sol.y[:, -1].copy()
        if sol.status == 1:                            # a terminal event
            hit = [k for k, te in enumerate(sol.t_events) if len(te)]
            k = hit[0]
            t_stop = float(sol.t_events[k][0])
            y = sol.y_events[k][0].copy()
            status = "ok" if k == 0 else "lcerel_out"
            break
        if not np.all(np.isfinite(y)):
            status, t_stop = "non_finite", float(sol.t[-1])
            break
    return dict(status=status, t_stop=t_stop, y=y, sol=PiecewiseSolution(pieces), nfev=counter["n"],
                stim0=stim0, method=method)


def reference_jump(config, switch_times, rtol=1e-12, atol=1e-12, method="DOP853", max_nfev=300_000,
                   max_seconds=60.0):
    """Integrate one push-off with SciPy; dict(takeoff_time, height, status, t_stop, sol, ...).

    takeoff_time is the take-off time for status 'ok' and the stop time otherwise. height is
    y_com + max(vy, 0)^2/(2g) at take-off, y_com at other stops (docs/model.md §9). `sol(t)` is the
    dense state (26,) over [0, t_stop]. Falls back to Radau (rtol = atol = 1e-10) when `method` fails
    or exceeds max_nfev RHS calls / max_seconds.
    """
    mdl = build_model(config)
    y0, stim0 = initial_state(config)
    ic = config.integrator
    T = np.asarray(switch_times, float)
    t_max = max(float(T.max()), 0.0) + ic.t_after_last_switch
    try:
        out = _solve(mdl, y0, stim0, T, t_max, ic.lcerel_min, ic.lcerel_max, method, rtol, atol,
                     max_nfev, max_seconds)
    except _Stall:
        try:
            out = _solve(mdl, y0, stim0, T, t_max, ic.lcerel_min, ic.lcerel_max, "Radau", 1e-10, 1e-10,
                         max_nfev, 5 * max_seconds)
        except _Stall as exc:
            raise RuntimeError(f"reference_jump: {method} and Radau both stalled for T = {T.tolist()}") from exc
    y = out["y"]
    if out["status"] == "ok":
        height = height_of(mdl, y)
    else:
        height = float(com_kinematics(mdl, y[I_PHI:I_PHI + 4], y[I_PHID:I_PHID + 4])[0][1])
    out.update(takeoff_time=out["t_stop"], height=height, model=mdl, switch_times=tuple(T))
    return out


_CACHE: dict = {}


def cached_reference(config, switch_times, **kw):
    """reference_jump memoised on (config, switch times, options) for the test session."""
    key = (config, tuple(float(t) for t in switch_times), tuple(sorted(kw.items())))
    if key not in _CACHE:
        _CACHE[key] = reference_jump(config, switch_times, **kw)
    return _CACHE[key]


def trajectory(ref, t):
    """Reference diagnostics at times t (within [0, t_stop]): dict of arrays (phi, fse, fpe, moments, ...)."""
    mdl, T, stim0 = ref["model"], np.asarray(ref["switch_times"]), ref["stim0"]
    t = np.atleast_1d(np.asarray(t, float))
    Y = ref["sol"](t).reshape(N_STATE, -1)
    rows = []
    for j, tj in enumerate(t):
        stim = np.where(tj > T, 1.0, stim0)
        rows.append(evaluate(mdl, Y[:, j], stim))
    return {"t": t, "y": Y, **{k: np.array([r[k] for r in rows]) for k in ("Fy", "fse", "fpe", "moments", "com")}}


# ------------------------------------------------------------------------------------------------
# test harness: jumpopt runs through its public API only (no physics imported), memoised per session

_SIMS: dict = {}
_RUNS: dict = {}


def jumpopt_sim(config, overrides=None):
    """A jumpopt Simulator for config with dotted-key overrides, built once per session."""
    from jumpopt.config import with_overrides
    from jumpopt.simulate import Simulator

    key = (config, tuple(sorted((overrides or {}).items())))
    if key not in _SIMS:
        _SIMS[key] = Simulator(with_overrides(config, dict(overrides or {})))
    return _SIMS[key]


def jumpopt_run(config, switch_times, overrides=None, record=False):
    """A memoised jumpopt run (SimResult) of switch_times under config + overrides."""
    key = (config, tuple(sorted((overrides or {}).items())), tuple(float(t) for t in switch_times), record)
    if key not in _RUNS:
        _RUNS[key] = jumpopt_sim(config, overrides).run(np.asarray(switch_times, float), record=record)
    return _RUNS[key]
