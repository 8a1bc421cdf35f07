"""The result contract of a simulation and the trajectory columns."""
from __future__ import annotations

import enum
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING

import numpy as np

from ..config import MUSCLES
from . import layout as L

if TYPE_CHECKING:
    import pandas as pd


class Status(enum.IntEnum):
    """Why a simulation stopped; anything but OK is a failure (docs/model.md §9)."""

    OK = L.ST_OK                       # took off
    T_MAX = L.ST_T_MAX                 # no take-off before t_max
    LCEREL_OUT = L.ST_LCEREL_OUT       # some lcerel left (lcerel_min, lcerel_max)
    NON_FINITE = L.ST_NON_FINITE       # a state or force became NaN/inf
    STEP_CAP = L.ST_STEP_CAP           # adaptive integrator stalled (max_steps or h < h_min)
    GRID_EXHAUSTED = L.ST_GRID_EXHAUSTED    # cross-bridge bins left their grid
    WINDOW_OVERFLOW = L.ST_WINDOW_OVERFLOW  # cross-bridge window above its maximum
    DIVERGED = L.ST_DIVERGED           # an explicit solver lost force balance (unstable step)

    def __str__(self) -> str:
        return self.name.lower()


SCALAR_FIELDS = ("height", "height_above_standing", "takeoff_time", "pushoff_from_switch",
                 "pushoff_from_motion", "status", "t_stop", "n_steps", "n_rejected", "n_rhs")


@dataclass(frozen=True)
class SimResult:
    """One simulated push-off. SI units; `height` is never NaN (failures: COM height at the stop, docs/model.md §9).

    takeoff_time is the take-off time for status OK and the stop time otherwise; pushoff_from_switch =
    stop - max(0, min T); pushoff_from_motion = stop - onset of upward COM motion (0 without onset);
    ce_work is the CE work per muscle (J) from t = 0 to the stop (docs/model.md §9).
    """

    height: float
    height_above_standing: float
    takeoff_time: float
    pushoff_from_switch: float
    pushoff_from_motion: float
    ce_work: tuple
    status: Status
    t_stop: float
    state: dict                        # phi, phid, gamma, lcerel (when a state), ce_work at the stop
    n_steps: int
    n_rejected: int
    n_rhs: int
    switch_times: tuple
    extras: dict = field(default_factory=dict)
    trajectory: pd.DataFrame | None = field(default=None, repr=False)
    snapshots: pd.DataFrame | None = field(default=None, repr=False)   # CE distribution snapshots, if any

    @property
    def ok(self) -> bool:
        """True when the jump took off."""
        return self.status == Status.OK

    def scalars(self) -> dict:
        """The scalar fields (status as its name), JSON-ready."""
        out = {k: getattr(self, k) for k in SCALAR_FIELDS}
        out["status"] = str(self.status)
        out["ce_work"] = list(self.ce_work)
        out["switch_times"] = list(self.switch_times)
        out.update({k: list(v) for k, v in relative_switch_times(self.switch_times, self.takeoff_time).items()})
        for k, v in self.extras.items():
            out[k] = list(v) if isinstance(v, (tuple, list, np.ndarray)) else v
        return out


RESULT_FIELDS = tuple(f.name for f in fields(SimResult))


def new_result(*values) -> SimResult:
    """A SimResult from its field values in order, without the frozen dataclass's per-field __setattr__ (§8)."""
    assert len(values) == len(RESULT_FIELDS)
    r = object.__new__(SimResult)
    r.__dict__.update(zip(RESULT_FIELDS, values))
    return r


def relative_switch_times(switch_times, takeoff_time: float) -> dict:
    """Per muscle (s): switch_times_from_first (T - min T) and switch_times_before_takeoff (take-off - T)."""
    T = [float(t) for t in switch_times]
    return {"switch_times_from_first": tuple(t - min(T) for t in T),
            "switch_times_before_takeoff": tuple(float(takeoff_time) - t for t in T)}


def trajectory_frame(rec: np.ndarray, extra_columns=()) -> pd.DataFrame:
    """The recorded rows as the documented DataFrame (t, phi1-4, phid1-4, per-muscle blocks, ...)."""
    y = rec[:, 1:1 + L.N_SHARED]
    w = rec[:, 1 + L.N_SHARED:]
    cols = {"t": rec[:, 0]}
    for k in range(4):
        cols[f"phi{k + 1}"] = y[:, L.Y_PHI + k]
    for k in range(4):
        cols[f"phid{k + 1}"] = y[:, L.Y_PHID + k]
    for name, off in L.MUSCLE_BLOCKS:
        for m, mus in enumerate(MUSCLES):
            cols[f"{name}_{mus}"] = y[:, L.Y_GAMMA + m] if off is None else w[:, off + m]
    for name, off in extra_columns:
        for m, mus in enumerate(MUSCLES):
            cols[f"{name}_{mus}"] = w[:, off + m]
    for k, joint in enumerate(("ank", "kne", "hip")):
        cols[f"moment_{joint}"] = w[:, L.W_MOM + 1 + k]
    cols["moment_heel"] = w[:, L.W_MOM]
    cols["com_x"] = w[:, L.W_COMX]
    cols["com_y"] = w[:, L.W_COMY]
    cols["com_vy"] = w[:, L.W_COMVY]
    cols["grf_x"] = w[:, L.W_FX]
    cols["grf_y"] = w[:, L.W_FY]
    import pandas as pd  # here, not at import: an optimiser's jumps record nothing
    return pd.DataFrame(cols)
