"""The simulation façade: one entry point over CE models and integrators, with a written contract.

`Simulator(config)` builds the model arrays, the initial state and the CE model's setup once;
`Simulator.run(switch_times)` integrates one push-off and returns a `SimResult`. It never raises for
any finite switch-time vector: every failure is a `Status`. `simulate(config, switch_times, **overrides)`
is the one-call form.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..config import Config, load_config, with_overrides
from ..equilibrium import initial_state, is_static
from ..errors import ConfigError
from ..model.params import MP_STIM0, MP_SWITCH, SP_G, build_model_arrays
from . import integrators as I, layout as L
from .registry import get_ce_model
from .result import SimResult, Status, new_result, trajectory_frame

__all__ = ["Simulator", "simulate", "SimResult", "Status"]

# short names accepted by simulate(**overrides) besides dotted keys ("integrator.dt")
ALIASES = {"integrator": "integrator.method", "method": "integrator.method", "dt": "integrator.dt",
           "switch_mode": "integrator.switch_mode", "rtol": "integrator.rtol", "atol": "integrator.atol",
           "record_dt": "integrator.record_dt", "muscle": "model.muscle", "max_steps": "integrator.max_steps",
           "takeoff_detection": "integrator.takeoff_detection"}


class Simulator:
    """A compiled, initialised model of one config; `run` simulates one switch-time vector."""

    def __init__(self, config: Config):
        self.config = config
        self.arrays = build_model_arrays(config)
        self.init = initial_state(config, self.arrays)
        self.ce = get_ce_model(config.model.muscle)
        self.setup = self.ce.setup(config, self.arrays, self.init)
        ic = config.integrator
        self.method = I.METHODS[ic.method]
        self.kernel = self.method.kernel_for(self.setup.dy_ranges)     # run through its address form (§8)
        self.rhs = I.first_class(self.ce.rhs, L.RHS_SIG)
        self.advance = I.first_class(self.ce.advance, L.ADVANCE_SIG)
        self.entry = None       # the kernel's compiled entry point, once the first run has checked the argument types
        y0 = np.zeros(L.N_SHARED + self.setup.y_ce.size)
        y0[L.Y_PHI:L.Y_PHI + 4] = self.init.phi
        y0[L.Y_PHID:L.Y_PHID + 4] = self.init.phid
        y0[L.Y_GAMMA:L.Y_GAMMA + 6] = self.init.gamma
        y0[L.N_SHARED:] = self.setup.y_ce
        self.y0 = y0
        # the kernel's working buffers (its Work and the rhs scratch), reused by every run: the kernel initialises them (§8)
        self.fbuf, self.ibuf = I.work_buffers(y0.size, self.setup.z.size, L.NM)   # one switch time per muscle
        self.mp = self.arrays.mp.copy()
        self.mp[:, MP_STIM0] = self.init.stim0
        # the fixed integer options, then the indices of the snapshot states
        self.iopts = np.zeros(I.N_IOPTS + self.setup.snap_idx.size, dtype=np.int64)
        self.iopts[I.N_IOPTS:] = self.setup.snap_idx
        self.iopts[I.IO_SWITCH_MODE] = 1 if (ic.switch_mode == "breakpoint" or self.method.always_breakpoint) else 0
        self.iopts[I.IO_TAKEOFF] = int(ic.takeoff_detection)
        self.iopts[I.IO_MAX_STEPS] = ic.max_steps
        self.iopts[I.IO_SNAP_EVERY] = self.setup.snap_every
        self.iopts[I.IO_STIFF_BLOCK] = L.NM if (ic.stiff_phase and config.model.muscle == "hill") else 0  # §8
        self.hold_rest = not self.method.fixed_step and ic.hold_rest and is_static(config)
        self.record_dt = ic.record_dt
        if self.method.fixed_step and ic.record_dt > 0:
            self.record_dt = max(1, round(ic.record_dt / ic.dt)) * ic.dt   # rows land on steps
        self.opts = self._options(0.0, False)
        self.model = (self.arrays.sp, self.mp, self.setup.cp, self.arrays.ip)
        # per-run constants and the outputs a run without recording never writes (trajectory, snapshots), built once
        self.t_after = float(ic.t_after_last_switch)
        self.rec0 = np.zeros((1, I.REC_COLS))
        self.snap0 = np.zeros((1, 1 + self.setup.snap_idx.size))
        self.g = self.arrays.sp[SP_G]
        self.standing_height = self.arrays.standing_height

    def _options(self, t_max: float, record: bool, t_off: float = 0.0) -> np.ndarray:
        """The float option vector of the integrators."""
        ic = self.config.integrator
        opts = np.zeros(I.N_OPTS)
        opts[I.O_DT] = ic.dt
        opts[I.O_T_MAX] = t_max
        opts[I.O_RECORD_DT] = self.record_dt if record else 0.0
        opts[I.O_LCEREL_MIN] = ic.lcerel_min
        opts[I.O_LCEREL_MAX] = ic.lcerel_max
        opts[I.O_MOTION] = ic.motion_threshold
        opts[I.O_RTOL] = ic.rtol
        opts[I.O_ATOL] = ic.atol
        opts[I.O_H_MIN] = ic.h_min
        opts[I.O_H_MAX] = self.setup.max_step
        opts[I.O_H0] = min(ic.h0, self.setup.max_step)
        opts[I.O_T_OFF] = t_off
        opts[I.O_PI_BETA] = ic.pi_beta
        return opts

    def run(self, switch_times=None, record: bool = True) -> SimResult:
        """Simulate one push-off for six switch times (s; None = the config's pattern)."""
        T = np.array(self.config.stimulation.switch_times if switch_times is None else switch_times, float)
        # the per-run Python works on floats, not numpy scalars (docs/model.md §8: the Python around a kernel call)
        Tl = T.tolist() if T.shape == (6,) else None
        if Tl is None or not all(map(math.isfinite, Tl)):
            raise ConfigError(f"switch_times: expected 6 finite numbers (s), got {T.tolist()}")
        t_max = max(max(Tl), 0.0) + self.t_after
        record = record and self.record_dt > 0
        n_rec = int(t_max / self.record_dt) + 3 if record else 0
        rec = np.zeros((n_rec, I.REC_COLS)) if record else self.rec0
        self.iopts[I.IO_MAX_REC] = n_rec
        self.mp[:, MP_SWITCH] = T
        y_out = self.y0.copy()                # the initial state in, the state at the stop out
        z_out = self.setup.z.copy()
        info = np.zeros(I.N_INFO)
        n_snap = 0
        if record and self.setup.snap_every > 0:
            steps = t_max / (self.config.integrator.dt if self.method.fixed_step else 1e-4)
            n_snap = int(steps / self.setup.snap_every) + 2
        self.iopts[I.IO_MAX_SNAP] = n_snap
        snap = np.zeros((n_snap, 1 + self.setup.snap_idx.size)) if n_snap else self.snap0
        t_off, T_kernel = rest_clock(Tl) if self.hold_rest else (0.0, T)
        opts = self.opts.copy()
        opts[I.O_T_MAX] = t_max - t_off
        opts[I.O_RECORD_DT] = self.record_dt if record else 0.0
        opts[I.O_T_OFF] = t_off
        if self.entry is None:
            # the dispatcher of the kernel's address form checks the argument types once (a TypeError for anything
            # but ADDRESS_SIG; rhs and advance are resolved for their signatures by first_class); every later run
            # builds the same types, so it calls the compiled entry point, skipping the per-call type resolution
            # (about 50 us per run); the addresses spare the unboxing of rhs and advance (9 us, §8)
            I.address_kernel(self.kernel)(self.rhs.address, self.advance.address, self.model, y_out, z_out, T_kernel,
                                          self.init.stim0, opts, self.iopts, rec, snap, info, self.fbuf, self.ibuf)
            self.entry = I.address_entry(self.kernel)
        else:
            self.entry(self.rhs.address, self.advance.address, self.model, y_out, z_out, T_kernel, self.init.stim0,
                       opts, self.iopts, rec, snap, info, self.fbuf, self.ibuf)
        result = self._result(Tl, info, y_out, z_out, rec if record else None)
        if n_snap and self.ce.snapshots is not None:
            result = dataclasses.replace(result, snapshots=self.ce.snapshots(snap[:int(info[I.I_N_SNAP])], self.setup))
        return result

    def _result(self, T, info, y, z, rec) -> SimResult:
        """Assemble the SimResult from the kernel's outputs (docs/model.md §9); T: the six switch times (floats)."""
        v = info.tolist()
        status = STATUS[int(v[I.I_STATUS])]
        t_stop = v[I.I_T_STOP]
        if status == Status.OK:
            height = v[I.I_COMY] + max(v[I.I_COMVY], 0.0) ** 2 / (2.0 * self.g)
        elif status == Status.NON_FINITE:
            height = v[I.I_Y_LAST]
        else:
            height = v[I.I_COMY]
        if not math.isfinite(height):
            height = v[I.I_Y_LAST] if math.isfinite(v[I.I_Y_LAST]) else 0.0
        t_motion = v[I.I_T_MOTION]
        # y and z are this run's own output arrays: the state holds them and views of them, no copies
        state = {"phi": y[L.Y_PHI:L.Y_PHI + 4], "phid": y[L.Y_PHID:L.Y_PHID + 4],
                 "gamma": y[L.Y_GAMMA:L.Y_GAMMA + 6], "y": y, "z": z}
        extras = self.ce.summarize(y, z, self.setup) if self.ce.summarize else {}
        traj = None
        if rec is not None:
            traj = trajectory_frame(rec[:int(v[I.I_N_REC])], self.setup.extra_columns)
        # positional, in SimResult's field order (result.new_result)
        return new_result(height, height - self.standing_height, t_stop, max(t_stop - max(0.0, min(T)), 0.0),
                          t_stop - t_motion if t_motion >= 0 else 0.0, tuple(y[L.Y_WORK:L.Y_WORK + 6].tolist()),
                          status, t_stop, state, int(v[I.I_N_STEPS]), int(v[I.I_N_REJECTED]), int(v[I.I_N_RHS]),
                          tuple(T), extras, traj, None)


STATUS = {int(s): s for s in Status}   # status code -> Status (a dict look-up instead of the enum's call)


REST_CLOCK_QUANTUM = 2.0 ** -40   # s (9.1e-13 s): grid of the switch times relative to the first (docs/model.md §8)


def rest_clock(T) -> tuple[float, np.ndarray]:
    """(t_off, T - t_off on the REST_CLOCK_QUANTUM grid): the clock of a start at rest held until its first switch."""
    # the grid makes a common shift of all switch times give bit-identical relative times (docs/model.md §8); on
    # Python floats, the same numbers as np.round((T - t_off) / q) * q (round half to even, signed zeros, |x| >= 2^52
    # already integral), without numpy's per-call overhead
    T = [float(t) for t in T]
    t_off = max(min(T), 0.0)
    rel = []
    for t in T:
        x = (t - t_off) / REST_CLOCK_QUANTUM
        n = math.copysign(float(round(x)), x) if abs(x) < 4503599627370496.0 else x
        rel.append(n * REST_CLOCK_QUANTUM)
    return t_off, np.array(rel)


def resolve_overrides(overrides: dict) -> dict:
    """Map short override names (dt, integrator, ...) to dotted config keys."""
    out = {}
    for key, value in overrides.items():
        if "." not in key and key not in ALIASES:
            raise ConfigError(f"{key}: unknown override (use a dotted key such as 'integrator.dt', or one of "
                              f"{', '.join(ALIASES)})")
        out[ALIASES.get(key, key)] = value
    return out


def simulate(config, switch_times=None, *, record: bool = True, **overrides) -> SimResult:
    """Simulate one squat jump: config (Config or TOML path), six switch times in s (None = config's)."""
    if not isinstance(config, Config):
        config = load_config(config)
    if overrides:
        config = with_overrides(config, resolve_overrides(overrides))
    return Simulator(config).run(switch_times, record=record)
