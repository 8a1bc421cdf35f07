"""Layouts shared by every CE kernel and integrator: the state vector y and the diagnostics vector w.

y: [phi 0-3 (rad), phid 4-7 (rad/s), gamma 8-13, CE work 14-19 (J), CE model states 20-...].
w (written by every rhs call): toe reaction, COM, joint moments and per-muscle quantities,
plus CE_EXTRA slots a CE model may name (e.g. the Huxley detachment rate).
"""
from numba import types

NM = 6                                         # muscles of the jump layout (a layout parameter; the fibre task has 1)
Y_PHI, Y_PHID, Y_GAMMA, Y_WORK, Y_CE = 0, 4, 8, 14, 20
N_SHARED = 20

W_FX, W_FY, W_COMX, W_COMY, W_COMVX, W_COMVY = range(6)
W_MOM = 6                                      # heel (toe joint), ankle, knee, hip (N m)
W_LCEREL, W_VCEREL, W_Q, W_FSE, W_FCE, W_FPE, W_LMTC, W_STIM = 10, 16, 22, 28, 34, 40, 46, 52
W_EXTRA = 58                                   # CE-model-specific, per muscle (up to 2 blocks of 6)
NW = 70
MUSCLE_BLOCKS = (("lcerel", W_LCEREL), ("vcerel", W_VCEREL), ("gamma", None), ("stim", W_STIM),
                 ("q", W_Q), ("fse", W_FSE), ("fce", W_FCE), ("fpe", W_FPE), ("lmtc", W_LMTC))

# status codes of a simulation (see result.Status)
ST_OK, ST_T_MAX, ST_LCEREL_OUT, ST_NON_FINITE, ST_STEP_CAP, ST_GRID_EXHAUSTED, ST_WINDOW_OVERFLOW, ST_DIVERGED = range(8)

f8, i8 = types.float64, types.int64
V = types.Array(f8, 1, "C")
M2 = types.Array(f8, 2, "C")
IV = types.Array(i8, 1, "C")
# rhs(t, y, z, stim, sp, mp, cp, ip, dy, w): writes every entry of dy = dy/dt, and w (diagnostics, see above)
RHS_SIG = types.void(f8, V, V, V, V, M2, V, IV, V, V)
# advance(t0, y0, t1, y1, z, z_new, stim, sp, mp, cp, ip) -> status: exact update of z over an accepted step
ADVANCE_SIG = i8(f8, V, f8, V, V, V, V, V, M2, V, IV)
RHS_TYPE = types.FunctionType(RHS_SIG)
ADVANCE_TYPE = types.FunctionType(ADVANCE_SIG)
