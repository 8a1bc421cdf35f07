"""The pendulum task's config: its own schema (TOML -> frozen dataclasses), separate from the jump's (docs/model.md §15.9)."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..config import THICK_VARIANTS, _choice, _positive, load_task_config
from ..errors import ConfigError

PENDULUM_CE_MODELS = ("hill", "biophysical-dm")
CONDITIONS = ("regular", "premovement")
COUPLER_MODES = ("consistent", "tutorial")
START_MODES = ("equilibrium", "fse0")


@dataclass(frozen=True)
class PendulumProtocol:
    """Hold, second phase (pre-movement or more hold) and release; s, Hz, l_MT0 fractions (docs/model.md §15.8)."""

    hold: float = 5.0                 # s, isometric hold at theta0 (all muscles)
    second: float = 5.0               # s, second phase: pre-movement or more isometric (muscles with amplitude)
    release: float = 5.0              # s, free swing
    frequency: float = 5.0            # Hz, pre-movement l_MT oscillation
    amplitudes: tuple[float, ...] = (0.0, 0.0, 0.1, 0.2, 0.0)   # AMP per muscle (bifemlh ... med_gas)
    start: str = "equilibrium"        # hold start: each muscle's isometric equilibrium, or fse = fse0 (docs/model.md §15.8)
    fse0: float = 0.0                 # initial tendon force (Fmax) of the hold when start = "fse0"

    def validate(self, p: str) -> None:
        """Check ranges."""
        for name in ("hold", "release", "frequency"):
            _positive(f"{p}.{name}", getattr(self, name))
        _positive(f"{p}.second", self.second, strict=False)
        _positive(f"{p}.fse0", self.fse0, strict=False)
        _choice(f"{p}.start", self.start, START_MODES)
        if len(self.amplitudes) != 5 or any(a < 0 for a in self.amplitudes):
            raise ConfigError(f"{p}.amplitudes: expected 5 non-negative numbers (bifemlh, bifemsh, rect_fem, "
                              f"vas_int, med_gas), got {list(self.amplitudes)!r}")


@dataclass(frozen=True)
class PendulumBiophysical:
    """The biophysical-dm whole muscle (docs/model.md §15.6)."""

    params: str = "jf"                # rate set: "jf", "nojf" (shipped fits) or a parameter TOML (relative path)
    ks: float = 100.0                 # XB/h, series stiffness k_S of the length constraint
    thick: str = "non-conserving"     # thick filament variant (the tutorial's)

    def validate(self, p: str) -> None:
        """Check choices and ranges."""
        _positive(f"{p}.ks", self.ks)
        _choice(f"{p}.thick", self.thick, THICK_VARIANTS)


@dataclass(frozen=True)
class PendulumHill:
    """The Hill CE (docs/model.md §15.5)."""

    vmax: float = 10.0                # lMo/s, maximum shortening velocity (the leg model's value)

    def validate(self, p: str) -> None:
        """Check ranges."""
        _positive(f"{p}.vmax", self.vmax)


@dataclass(frozen=True)
class PendulumNumerics:
    """Rosenbrock (ode23s) tolerances and largest steps (docs/model.md §15.7)."""

    rtol: float = 1e-6                # relative tolerance (FSE changes by < 1e-5 deg at 1e-8)
    atol: float = 1e-8
    max_step: float = 1e-3            # s, release and pre-movement
    max_step_hold: float = 0.05       # s, isometric holds

    def validate(self, p: str) -> None:
        """Check ranges."""
        for name in ("rtol", "atol", "max_step", "max_step_hold"):
            _positive(f"{p}.{name}", getattr(self, name))


@dataclass(frozen=True)
class PendulumConfig:
    """jumpopt pendulum: activation, start angle, CE, protocol and numerics."""

    name: str = "pendulum"
    ce: str = "hill"                  # hill or biophysical-dm (--ce overrides)
    activation: float = 0.02          # constant activation of every muscle (hold, second phase, release)
    theta0: float = 0.0               # rad, knee angle at the hold and the release (0 = full extension)
    couplers: str = "consistent"      # "consistent" kinematics, or the tutorial's theta = 0 coupler offset
    protocol: PendulumProtocol = field(default_factory=PendulumProtocol)
    biophysical: PendulumBiophysical = field(default_factory=PendulumBiophysical)
    hill: PendulumHill = field(default_factory=PendulumHill)
    numerics: PendulumNumerics = field(default_factory=PendulumNumerics)
    base_dir: str = field(default=".", metadata={"internal": True})

    def validate(self, p: str = "") -> None:
        """Validate every section."""
        _choice("ce", self.ce, PENDULUM_CE_MODELS)
        _choice("couplers", self.couplers, COUPLER_MODES)
        if not 0.0 < self.activation <= 1.0:
            raise ConfigError(f"activation: expected a number in (0, 1], got {self.activation!r}")
        if not -2.0944 <= self.theta0 <= 0.17453:
            raise ConfigError(f"theta0: expected a knee angle in [-2.0944, 0.17453] rad, got {self.theta0!r}")
        self.protocol.validate("protocol")
        self.biophysical.validate("biophysical")
        self.hill.validate("hill")
        self.numerics.validate("numerics")


def load_pendulum_config(path: str | Path | None = None, overrides: dict | None = None) -> PendulumConfig:
    """A PendulumConfig from a TOML file (None: defaults) with dotted overrides; errors name the file and key."""
    return load_task_config(PendulumConfig, "pendulum-test", path, overrides)
