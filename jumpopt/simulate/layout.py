"""Layouts of the kernel arrays, each generated from one list of fields: the state y, the diagnostics w, and
the integrators' option, integer-option and info vectors (docs/model.md §10).

y: [phi (4, rad), phid (4, rad/s), gamma (per muscle), CE work (per muscle, J), CE model states ...].
w (written by every rhs call): toe reaction, COM, joint moments and per-muscle quantities, plus the
per-muscle `extra` blocks a CE model may name (e.g. the Huxley detachment rate).
A layout takes the number of muscles as a parameter (`jump_layouts(nm)`); the module constants below are the
jump's (NM = 6) and are what the Numba kernels compile against. Studies and tests reach fields through the
accessors (`Y.get(y, "phi")`, `W.get(w, "fce", m)`), not through offsets.
"""
from __future__ import annotations

from numba import types

from ..model.jit import NO_REFCOUNT  # noqa: F401  (re-exported: the kernels' option, docs/model.md §8)


class Layout:
    """Named fields of a flat array: (name, size) in order; `size` may be 1 (a scalar field) or a block."""

    def __init__(self, name: str, fields):
        self.name = name
        self.fields = tuple((f, int(n)) for f, n in fields)
        self.offset: dict[str, int] = {}
        self.width: dict[str, int] = {}
        k = 0
        for f, n in self.fields:
            if f in self.offset:
                raise ValueError(f"layout {name}: field {f!r} twice")
            self.offset[f], self.width[f] = k, n
            k += n
        self.size = k

    def __getitem__(self, field: str) -> int:
        return self.offset[field]

    def __len__(self) -> int:
        return self.size

    def slice(self, field: str) -> slice:
        """The index range of a field."""
        return slice(self.offset[field], self.offset[field] + self.width[field])

    def get(self, a, field: str, i: int | None = None):
        """Field of array a (its last axis): the block, or its entry i (a scalar field: its value)."""
        if i is None:
            return a[..., self.offset[field]] if self.width[field] == 1 else a[..., self.slice(field)]
        if not 0 <= i < self.width[field]:
            raise IndexError(f"layout {self.name}: {field}[{i}] outside 0..{self.width[field] - 1}")
        return a[..., self.offset[field] + i]

    def put(self, a, field: str, value) -> None:
        """Write a field of array a."""
        a[..., self.slice(field)] = value


# per-muscle blocks of w, in order (the trajectory columns name_<muscle>); gamma is a y block
W_MUSCLE_FIELDS = ("lcerel", "vcerel", "q", "fse", "fce", "fpe", "lmtc", "stim")
N_EXTRA = 2                                     # per-muscle blocks a CE model may name (extra0, extra1)


def jump_layouts(nm: int) -> tuple[Layout, Layout]:
    """(y, w) layouts of a jump with nm muscles (docs/model.md §10)."""
    y = Layout("y", [("phi", 4), ("phid", 4), ("gamma", nm), ("work", nm)])
    w = Layout("w", [("fx", 1), ("fy", 1), ("comx", 1), ("comy", 1), ("comvx", 1), ("comvy", 1), ("mom", 4)]
               + [(f, nm) for f in W_MUSCLE_FIELDS] + [(f"extra{k}", nm) for k in range(N_EXTRA)])
    return y, w


NM = 6                                          # muscles of the jump layout (the fibre task has 1, the pendulum 5)
Y, W = jump_layouts(NM)
Y_PHI, Y_PHID, Y_GAMMA, Y_WORK = Y["phi"], Y["phid"], Y["gamma"], Y["work"]
N_SHARED = Y.size                               # shared states; the CE model's states follow
Y_CE = N_SHARED
W_FX, W_FY, W_COMX, W_COMY, W_COMVX, W_COMVY = (W[f] for f in ("fx", "fy", "comx", "comy", "comvx", "comvy"))
W_MOM = W["mom"]                                # heel (toe joint), ankle, knee, hip (N m)
W_LCEREL, W_VCEREL, W_Q, W_FSE, W_FCE, W_FPE, W_LMTC, W_STIM = (W[f] for f in W_MUSCLE_FIELDS)
W_EXTRA = W["extra0"]                           # CE-model-specific, per muscle (N_EXTRA blocks of NM)
NW = W.size
MUSCLE_BLOCKS = (("lcerel", W_LCEREL), ("vcerel", W_VCEREL), ("gamma", None), ("stim", W_STIM),
                 ("q", W_Q), ("fse", W_FSE), ("fce", W_FCE), ("fpe", W_FPE), ("lmtc", W_LMTC))

# status codes of a simulation (see result.Status; docs/model.md §9)
ST_OK, ST_T_MAX, ST_LCEREL_OUT, ST_NON_FINITE, ST_STEP_CAP, ST_GRID_EXHAUSTED, ST_WINDOW_OVERFLOW, ST_DIVERGED = range(8)

f8, i8 = types.float64, types.int64
V = types.Array(f8, 1, "C")
M2 = types.Array(f8, 2, "C")
IV = types.Array(i8, 1, "C")
# rhs(t, y, z, stim, sp, mp, cp, ip, dy, w, ws): writes dy = dy/dt and w (diagnostics, see above); ws is the
# caller's scratch of body.N_WS floats (the rhs allocates nothing). Every entry of dy is written, unless the rhs
# reports in ws (body.WS_N_DY) the index ranges outside which dy is 0 (integrators module docstring)
RHS_SIG = types.void(f8, V, V, V, V, M2, V, IV, V, V, V)
# advance(t0, y0, t1, y1, z, z_new, stim, sp, mp, cp, ip) -> status: exact update of z over an accepted step
ADVANCE_SIG = i8(f8, V, f8, V, V, V, V, V, M2, V, IV)
RHS_TYPE = types.FunctionType(RHS_SIG)
ADVANCE_TYPE = types.FunctionType(ADVANCE_SIG)
