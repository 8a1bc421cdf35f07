"""The CE models by name and their config options (numba-free: validating a config compiles no kernel).

`CE_TABLE` is the CE registry: each CE model (`model.muscle`) with the config section that holds its
options (or None) and its kernel module; `CE_OPTIONS` is its first column. A section is a frozen dataclass whose
`validate` checks its own fields; the huxley family (huxley, huxley-fast, huxley-dm) shares
`[huxley]` (docs/model.md §11).
"""
from __future__ import annotations

from dataclasses import dataclass

from .._checks import _choice, _integer, _positive
from ..errors import ConfigError
from .muscles import MUSCLES

# The CE registry, one line per CE model: name -> (the config section of its options or None, its kernel
# module in jumpopt.simulate). Adding a CE model is that module plus one line here (docs/model.md §10).
CE_TABLE: dict[str, tuple[str | None, str]] = {
    "hill": (None, "ce_hill"),
    "huxley": ("huxley", "ce_huxley"),
    "huxley-dm": ("huxley", "ce_huxley_dm"),
    "huxley-fast": ("huxley", "ce_huxley_fast"),
    "biophysical": ("biophysical", "ce_biophysical"),
    "biophysical-dm": ("biophysical", "ce_biophysical_dm"),
}

# CE model -> the config section of its options (None: it has none); read by config validation
CE_OPTIONS: dict[str, str | None] = {name: section for name, (section, _) in CE_TABLE.items()}


@dataclass(frozen=True)
class HuxleyConfig:
    """Two-state Huxley cross-bridge CE (docs/model.md §11.1; Huxley 1957): rates, scaling and the bin grid."""

    f1: float = 943.0                 # 1/s, attachment rate on [0, 1] h
    g1: float = 0.0                   # 1/s, detachment rate on [0, 1] h
    g2: float = 3023.0                # 1/s, detachment for x < 0: g2 (1 + x^2)
    g3: float = 1382.0                # 1/s, detachment for x > 1: g3 (1 + (x - 1)^2)
    eps: float = 0.05                 # h, half-width of the C1 smoothing at x = 0 and x = 1
    sf: float = 130.0                 # h per lce_opt: s/(2h), s = 2.6 um, h = 10 nm
    dx: float = 0.01                  # h, bin width
    prune: float = 1e-20              # bins outside the support with n below prune * max n are set to 0
    snapshot_muscle: str = "vas"      # muscle whose n(x) is stored beside the trajectory
    snapshot_every: int = 0           # steps between n(x) snapshots (0: none)
    # huxley-fast (docs/model.md §11.2): moving window, exact exponential bin update, algebraic lce
    fast_dx: float = 0.025            # h, bin width of the moving window
    fast_max_step: float = 6e-4       # s, largest integrator step (bins travel |u| h per step)
    fast_window: int = 4000           # bins, capacity of the window (more: status window_overflow)
    fast_drop: float = 1e-9           # bins outside the support below fast_drop * max n leave the window
    fast_corrector: int = 0           # extra passes of the bin update with the corrected end length
    fast_max_travel: float = 0.3      # h, bins travel at most this far per sub-step of the exact update
    # huxley-dm (Zahalak 1981 distribution moments, docs/model.md §11.3)
    dm_quadrature: int = 6            # Gauss-Legendre nodes per smoothing interval of the rates
    dm_balance_rate: float = 1000.0   # 1/s, drift correction of F_SE = F_CE + F_PE in the velocity constraint (0: none)

    def validate(self, p: str) -> None:
        """Check ranges."""
        for name in ("f1", "g2", "g3", "sf", "dx", "fast_dx", "fast_max_step", "fast_drop", "fast_max_travel"):
            _positive(f"{p}.{name}", getattr(self, name))
        if self.fast_window < 16:
            raise ConfigError(f"{p}.fast_window: expected an integer >= 16, got {self.fast_window!r}")
        if self.fast_corrector < 0:
            raise ConfigError(f"{p}.fast_corrector: expected a non-negative integer, got {self.fast_corrector!r}")
        for name in ("g1", "eps", "prune"):
            _positive(f"{p}.{name}", getattr(self, name), strict=False)
        if self.eps >= 0.5:
            raise ConfigError(f"{p}.eps: expected a number below 0.5 h, got {self.eps!r}")
        _choice(f"{p}.snapshot_muscle", self.snapshot_muscle, MUSCLES)
        if self.snapshot_every < 0:
            raise ConfigError(f"{p}.snapshot_every: expected a non-negative integer, got {self.snapshot_every!r}")
        _integer(f"{p}.dm_quadrature", self.dm_quadrature, 2, 64)
        _positive(f"{p}.dm_balance_rate", self.dm_balance_rate, strict=False)


@dataclass(frozen=True)
class JumpBiophysicalConfig:
    """The biophysical CEs in the jump (docs/model.md §14): parameter file, calcium, the fitted rates, numerics."""

    params: str = "tutorial"          # biophysical parameter set: "tutorial" or a TOML file (relative to the config)
    ca: float = 31.6227766016838      # uM, constant calcium (pCa 4.5: saturating; the drive is act = q, §14.1)
    f: float = 88.91                  # 1/s, attachment-rate integral (the tutorial's; configs carry the fitted value)
    w: float = 1.0 / 6.0              # h, SD of the attachment Gaussian
    k11: float = 29.24                # 1/s, detachment branch k11 exp(-k12 x)
    k12: float = 2.0                  # 1/h
    k21: float = 13.92                # 1/s, detachment branch k21 exp(k22 x)
    k22: float = 1.258                # 1/h
    thick: str = "non-conserving"     # thick filament variant (docs/model.md §13.4)
    thin: str = "dynamic"             # thin filament: "dynamic" (the ODE) or "quasi-steady" (DM only; §14.2)
    balance_rate: float = 1000.0      # 1/s, drift correction of F_SE = F_CE + F_PE in the velocity constraint
    snapshot_every: int = 0           # steps between snapshots of N_on, Q0, DRX of every muscle (0: none)
    # the full distribution (biophysical; docs/model.md §14.3)
    x_support: float = 1.5            # h, |x| beyond which beta is treated as 0 (at least 9 w is used)
    jump_dx: float = 0.05             # h, bin width of the full model in the jump
    jump_max_step: float = 1e-4       # s, largest integrator step of the full model
    jump_window: int = 4000           # bins, capacity of each muscle's window (more: status window_overflow)
    jump_drop: float = 1e-12          # bins outside the support below jump_drop * max n leave the window
    jump_corrector: int = 1           # extra passes of the step update with the corrected end values
    jump_max_travel: float = 0.3      # h, bins travel at most this far per sub-step of the exact update

    def validate(self, p: str) -> None:
        """Check ranges."""
        for name in ("ca", "f", "w", "k11", "k21"):
            _positive(f"{p}.{name}", getattr(self, name))
        for name in ("k12", "k22", "balance_rate"):
            _positive(f"{p}.{name}", getattr(self, name), strict=False)
        _choice(f"{p}.thick", self.thick, ("non-conserving", "conserving"))
        _choice(f"{p}.thin", self.thin, ("dynamic", "quasi-steady"))
        _integer(f"{p}.snapshot_every", self.snapshot_every, 0)
        for name in ("x_support", "jump_dx", "jump_max_step", "jump_max_travel"):
            _positive(f"{p}.{name}", getattr(self, name))
        _positive(f"{p}.jump_drop", self.jump_drop, strict=False)
        _integer(f"{p}.jump_window", self.jump_window, 64)
        _integer(f"{p}.jump_corrector", self.jump_corrector, 0, 10)
        if not self.params:
            raise ConfigError(f"{p}.params: expected 'tutorial' or a parameter file, got an empty string")
