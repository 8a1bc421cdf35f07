"""Experiment configs: TOML -> frozen dataclasses, strict validation, a resolved copy and its hash.

One schema for the whole project. A section is a frozen dataclass; its fields carry the defaults;
the loader walks the type hints, so adding a field (or a section) is one line. Unknown keys,
wrong types and out-of-range values raise `ConfigError` with one line naming the key.
Units are SI throughout (s, m, N, rad); the only exception are documented `*_deg` fields (none yet).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path

from ._checks import _choice, _integer, _length, _positive, _probability
from .errors import ConfigError
from .model.ce_options import CE_OPTIONS, HuxleyConfig, JumpBiophysicalConfig
from .model.muscles import MUSCLES
from .model.parameter_sets import DATA_DIR, PARAMETER_SETS, load_parameter_set, parameter_set_path

__all__ = ["Config", "load_config", "from_dict", "with_overrides", "parse_value", "to_dict", "resolved_toml",
           "config_hash", "science_dict", "loads_resolved", "MUSCLES", "P1", "DATA_DIR", "PARAMETER_SETS",
           "load_parameter_set", "parameter_set_path", "HuxleyConfig", "JumpBiophysicalConfig"]

# The Hill config's default pattern P1 (docs/model.md §6, Nelder-Mead optimum of the Hatze variant), s.
P1 = (0.0556, 0.0500, 0.0, 0.0285, 0.0, 0.0184)


@dataclass(frozen=True)
class ModelConfig:
    """Which model: parameter set, CE model and the variants of each element."""

    parameter_set: str = "A"          # "A", "B" or a path to a parameter TOML (relative to the config)
    muscle: str = "hill"              # CE model: a key of jumpopt.model.ce_options.CE_OPTIONS
    activation: str = "lemaire"       # "lemaire" (Lemaire 2016 / Curtin) or "hatze" (Hatze, 1993 lineage)
    force_length: str = "quartic"     # "quartic" (Lemaire 2016) or "parabolic" (van Soest & Bobbert 1993)
    force_velocity: str = "2019"      # "2019" (van Soest et al. 2019) or "1993" (with vfact)
    fl_floor: float | None = None     # lower clamp of f_L; None: 1e-6 (quartic), 1e-5 (parabolic)
    pee: bool = True                  # parallel elastic element on
    heel_contact: bool = True         # heel-floor contact as the toe-joint upper limit in push-off
    heel_stiffness: float | None = None  # N m/rad; None: the parameter set's (3000)
    heel_damping: float = 0.0         # N m s/rad, acts only while the heel spring is compressed
    gravity: float = 9.81             # m/s^2
    muscle_forces: bool = True        # False removes all muscle moments (passive-fall tests)
    com_distance: tuple[float, ...] | None = None  # m, COM distances d1..d4; None: the set's (docs/model.md §1)

    def validate(self, p: str) -> None:
        """Check choices and ranges."""
        _choice(f"{p}.activation", self.activation, ("lemaire", "hatze"))
        _choice(f"{p}.force_length", self.force_length, ("quartic", "parabolic"))
        _choice(f"{p}.force_velocity", self.force_velocity, ("2019", "1993"))
        _choice(f"{p}.muscle", self.muscle, tuple(CE_OPTIONS))
        if self.fl_floor is not None:
            _positive(f"{p}.fl_floor", self.fl_floor)
        if self.heel_stiffness is not None:
            _positive(f"{p}.heel_stiffness", self.heel_stiffness, strict=False)
        _positive(f"{p}.heel_damping", self.heel_damping, strict=False)
        _positive(f"{p}.gravity", self.gravity)
        _length(f"{p}.com_distance", self.com_distance, 4)
        for i, d in enumerate(self.com_distance or ()):
            _positive(f"{p}.com_distance[{i}]", d)


@dataclass(frozen=True)
class ActivationConfig:
    """Activation constants: the Lemaire form and Hatze overrides (docs/model.md §5)."""

    tau_act: float = 0.080            # s, Lemaire activation time constant
    tau_deact: float = 0.100          # s, Lemaire deactivation time constant
    k: float = 0.35                   # Lemaire q(gamma) half-saturation
    n: float = 2.0                    # Lemaire q(gamma) exponent
    q_min: float = 0.005              # floor of q in the Lemaire form (Lemaire's code: 1e-10)
    getal: float | None = None        # Hatze l/mol; None: the parameter set's
    exphat: float | None = None       # Hatze exponent nu; None: the parameter set's

    def validate(self, p: str) -> None:
        """Check ranges."""
        for name in ("tau_act", "tau_deact", "k", "n", "q_min"):
            _positive(f"{p}.{name}", getattr(self, name))
        if self.q_min >= 1:
            raise ConfigError(f"{p}.q_min: expected a number below 1, got {self.q_min!r}")
        for name in ("getal", "exphat"):
            if getattr(self, name) is not None:
                _positive(f"{p}.{name}", getattr(self, name))


@dataclass(frozen=True)
class InitialStateConfig:
    """The start: static equilibrium (docs/model.md §7) or an explicit state used exactly as given."""

    mode: str = "equilibrium"         # "equilibrium" or "explicit"
    biarticular_force: float = 100.0  # N, SEE force of gas, rec, ham in the 2019 load-sharing rule
    com_over_toe: bool = True         # solve phi_1 so the COM is over the toe: a start at rest (§7); false keeps
                                      # phi_1 of the posture (the "phi0-kept" start, NOT static: -1.69 N m at the toe)
    phi: tuple[float, ...] | None = None     # rad; equilibrium: None = the set's squat posture
    phid: tuple[float, ...] | None = None    # rad/s (explicit only; default 0)
    lcerel: tuple[float, ...] | None = None  # explicit only
    gamma: tuple[float, ...] | None = None   # explicit only (Lemaire: [0,1]; Hatze: mol/l)
    stim0: tuple[float, ...] | None = None   # explicit only

    def validate(self, p: str) -> None:
        """Check mode and vector lengths; explicit mode needs every vector."""
        _choice(f"{p}.mode", self.mode, ("equilibrium", "explicit"))
        _positive(f"{p}.biarticular_force", self.biarticular_force)
        for name, n in (("phi", 4), ("phid", 4), ("lcerel", 6), ("gamma", 6), ("stim0", 6)):
            _length(f"{p}.{name}", getattr(self, name), n)
        if self.mode == "explicit":
            for name in ("phi", "lcerel", "gamma", "stim0"):
                if getattr(self, name) is None:
                    raise ConfigError(f"{p}.{name}: required when mode = 'explicit'")
        elif any(getattr(self, n) is not None for n in ("phid", "lcerel", "gamma", "stim0")):
            raise ConfigError(f"{p}: phid, lcerel, gamma and stim0 are only used with mode = 'explicit'")


@dataclass(frozen=True)
class StimulationConfig:
    """Bang-bang stimulation (docs/model.md §6): muscle m switches from stim0 to 1 at switch_times[m]."""

    switch_times: tuple[float, ...] = P1   # s, order sol gas vas rec glu ham

    def validate(self, p: str) -> None:
        """Six finite times."""
        _length(f"{p}.switch_times", self.switch_times, 6)
        if not all(math.isfinite(t) for t in self.switch_times):
            raise ConfigError(f"{p}.switch_times: expected finite numbers")


@dataclass(frozen=True)
class IntegratorConfig:
    """Integrator and stop rules (docs/model.md §8)."""

    method: str = "adaptive"          # "adaptive" (Dormand-Prince 5(4)) or "heun"
    dt: float = 1e-5                  # s, Heun step
    switch_mode: str = "breakpoint"   # Heun: "stage" (STIM at stage times, t > T) or "breakpoint"
    rtol: float = 1e-8                # adaptive: relative tolerance (1e-7 is the loosest within 1e-6 m of scipy)
    atol: float = 1e-8                # adaptive: absolute tolerance
    max_steps: int = 20_000           # adaptive: accepted+rejected step cap -> status step_cap
    h_min: float = 1e-12              # s, adaptive: smallest step before status step_cap
    record_dt: float = 1e-3           # s, trajectory sampling (0: no trajectory)
    t_after_last_switch: float = 0.6  # s, t_max = max(switch_times, 0) + this
    lcerel_min: float = 0.3           # guard: stop when any lcerel leaves (min, max)
    lcerel_max: float = 1.8
    takeoff_detection: bool = True    # test-only switch: False integrates to t_max
    motion_threshold: float = 0.01    # m/s, COM upward speed that starts pushoff_from_motion
    hold_rest: bool = True            # adaptive, start at rest (docs/model.md §7): held exactly until the first switch
    h0: float = 1e-5                  # s, adaptive: first step at t = 0 and after every switch time (docs/model.md §8)
    pi_beta: float = 0.0              # adaptive: PI step control exponent (0: I control; 0.04 fails the 1e-6 rad trajectory gate)
    stiff_phase: bool = True          # adaptive, Hill CE: a Rosenbrock-W step in stiff phases (docs/model.md §8)

    def validate(self, p: str) -> None:
        """Check choices and ranges."""
        _choice(f"{p}.method", self.method, ("adaptive", "heun"))
        _choice(f"{p}.switch_mode", self.switch_mode, ("stage", "breakpoint"))
        for name in ("dt", "rtol", "atol", "h_min", "h0", "t_after_last_switch", "motion_threshold"):
            _positive(f"{p}.{name}", getattr(self, name))
        _positive(f"{p}.record_dt", self.record_dt, strict=False)
        if self.max_steps < 1:
            raise ConfigError(f"{p}.max_steps: expected a positive integer, got {self.max_steps!r}")
        if not 0 < self.lcerel_min < 1 < self.lcerel_max:
            raise ConfigError(f"{p}.lcerel_min/lcerel_max: expected 0 < lcerel_min < 1 < lcerel_max")
        if self.dt > 1e-2:
            raise ConfigError(f"{p}.dt: expected at most 0.01 s, got {self.dt!r}")
        if not isinstance(self.stiff_phase, bool):
            raise ConfigError(f"{p}.stiff_phase: expected true or false, got {self.stiff_phase!r}")
        if not 0.0 <= self.pi_beta <= 0.1:
            raise ConfigError(f"{p}.pi_beta: expected a number in [0, 0.1], got {self.pi_beta!r}")


@dataclass(frozen=True)
class GAConfig:
    """The genetic algorithm's own settings (docs/model.md §12; defaults from tests/test_ga.py); seed, bounds, budget: [optimizer].

    Budgets: 0 means no limit; with method "ga" at least one of ga.max_generations, optimizer.max_evaluations,
    ga.stall_generations must be set. Simulations served from the memo (cache hits) do not count.
    The keys seed, max_evaluations, t_lo, t_hi, t_lo_muscles, t_hi_muscles of older configs are read as
    [optimizer] keys (LEGACY_GA_KEYS).
    """

    bits: int = 16                    # bits per gene (1..32)
    population: int = 100             # individuals per generation (>= 2)
    coding: str = "gray"              # "gray" (default, see jumpopt/ga/algorithm.py) or "binary" (docs/model.md §12)
    n_elite: int = 5                  # genomes copied unchanged into the next generation (< population)
    tournament_size: int = 2          # entrants per tournament, drawn with replacement
    crossover: str = "uniform"        # "uniform" (p = 0.5 per bit), "one_point" or "two_point"
    crossover_rate: float = 0.8       # probability that a pair of parents is crossed (else cloned)
    mutation_rate: float | None = None  # per-bit flip probability; None: 1 / (6 bits)
    max_generations: int = 1000       # stop after this many generations (0: no limit)
    stall_generations: int = 200      # stop when the best gained < stall_tol over this many (0: off)
    stall_tol: float = 1e-5           # m, see stall_generations

    def validate(self, p: str) -> None:
        """Check ranges and choices (the stopping rules are checked with [optimizer] in Config.validate)."""
        from .ga import CODINGS, CROSSOVERS  # late import, like the CE registry
        _integer(f"{p}.bits", self.bits, 1, 32)
        _integer(f"{p}.population", self.population, 2)
        _choice(f"{p}.coding", self.coding, CODINGS)
        _integer(f"{p}.n_elite", self.n_elite, 0, self.population - 1)
        _integer(f"{p}.tournament_size", self.tournament_size, 1)
        _choice(f"{p}.crossover", self.crossover, CROSSOVERS)
        _probability(f"{p}.crossover_rate", self.crossover_rate)
        if self.mutation_rate is not None:
            _probability(f"{p}.mutation_rate", self.mutation_rate)
        for name in ("max_generations", "stall_generations"):
            _integer(f"{p}.{name}", getattr(self, name), 0)
        _positive(f"{p}.stall_tol", self.stall_tol, strict=False)


OPTIMIZERS = ("ga", "cma")
# keys that older configs had in [ga] and that are now [optimizer] keys (read there, migrated on load)
LEGACY_GA_KEYS = ("seed", "max_evaluations", "t_lo", "t_hi", "t_lo_muscles", "t_hi_muscles")


@dataclass(frozen=True)
class OptimizerConfig:
    """Which optimiser searches the six switch times, with its seed, simulation budget and bounds (docs/model.md §12.2)."""

    method: str = "ga"                # "ga" (the 16-bit GA, [ga]) or "cma" (CMA-ES of the cma package, [cma])
    seed: int = 0                     # seed of the run's random streams
    max_evaluations: int = 0          # never run more simulations than this (0: no limit; cache hits are free)
    t_lo: float = 0.0                 # s, lower bound of every switch time
    t_hi: float = 0.5                 # s, upper bound of every switch time
    t_lo_muscles: tuple[float, ...] | None = None  # s, six lower bounds (sol .. ham); replace t_lo
    t_hi_muscles: tuple[float, ...] | None = None  # s, six upper bounds (sol .. ham); replace t_hi

    def bounds(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """The six lower and six upper switch-time bounds (s)."""
        lo = self.t_lo_muscles if self.t_lo_muscles is not None else (self.t_lo,) * len(MUSCLES)
        hi = self.t_hi_muscles if self.t_hi_muscles is not None else (self.t_hi,) * len(MUSCLES)
        return tuple(lo), tuple(hi)

    def validate(self, p: str) -> None:
        """Check the method, seed, budget and bounds."""
        _choice(f"{p}.method", self.method, OPTIMIZERS)
        _integer(f"{p}.seed", self.seed, 0)
        _integer(f"{p}.max_evaluations", self.max_evaluations, 0)
        for name in ("t_lo", "t_hi"):
            if not math.isfinite(getattr(self, name)):
                raise ConfigError(f"{p}.{name}: expected a finite number, got {getattr(self, name)!r}")
        for name in ("t_lo_muscles", "t_hi_muscles"):
            _length(f"{p}.{name}", getattr(self, name), len(MUSCLES))
            if getattr(self, name) is not None and not all(math.isfinite(t) for t in getattr(self, name)):
                raise ConfigError(f"{p}.{name}: expected finite numbers")
        lo, hi = self.bounds()
        for m, a, b in zip(MUSCLES, lo, hi):
            if not a < b:
                names = ("t_lo" if self.t_lo_muscles is None else "t_lo_muscles",
                         "t_hi" if self.t_hi_muscles is None else "t_hi_muscles")
                raise ConfigError(f"{p}.{names[0]}/{names[1]}: expected t_lo < t_hi, got {a!r} >= {b!r} ({m})")


@dataclass(frozen=True)
class CMAConfig:
    """CMA-ES (Hansen & Ostermeier 2001; the cma package, ask/tell) over the six switch times (docs/model.md §12.2)."""

    sigma0: float = 0.1               # s, initial step size of every (re)start
    popsize: int = 0                  # candidates per generation; 0: the package default 4 + 3 ln 6 -> 9
    incpopsize: float = 1.0           # popsize factor at each restart (2: IPOP-CMA-ES; 1: the same popsize)
    tolfun: float = 1e-6              # m, restart when the recent heights span less (the package's tolfun)
    tolx: float = 1e-7                # s, restart when the steps are this small (the package's tolx)
    max_generations: int = 0          # stop after this many generations over all restarts (0: no limit)
    mean_range: float = 0.5           # (re)start means drawn in t_lo + [0, mean_range] (t_hi - t_lo) (docs/model.md §12.2)

    def validate(self, p: str) -> None:
        """Check ranges."""
        if not 0 < self.mean_range <= 1:
            raise ConfigError(f"{p}.mean_range: expected a number in (0, 1], got {self.mean_range!r}")
        for name in ("sigma0", "tolfun", "tolx"):
            _positive(f"{p}.{name}", getattr(self, name))
        if not (math.isfinite(self.incpopsize) and self.incpopsize >= 1):
            raise ConfigError(f"{p}.incpopsize: expected a number >= 1, got {self.incpopsize!r}")
        if self.popsize != 0:
            _integer(f"{p}.popsize", self.popsize, 2)
        _integer(f"{p}.max_generations", self.max_generations, 0)


EXECUTORS = ("serial", "process", "dask")


@dataclass(frozen=True)
class RunConfig:
    """Where and how a run executes. Execution only: left out of the config hash (see `science_dict`)."""

    name: str = ""                    # run directory name under runs_dir; "": the config's name
    runs_dir: str = "runs"            # folder of run directories (relative to the working directory)
    executor: str = "process"         # "serial", "process" (a local process pool) or "dask"
    workers: int = 0                  # processes or Dask workers to start; 0: os.cpu_count()
    scheduler: str = ""               # Dask scheduler address (e.g. "tcp://host:8786"); "": a LocalCluster
    connect_timeout: float = 10.0     # s, to reach the Dask scheduler
    chunksize: int = 0                # simulations per task; 0: one per claim (process), guided (dask, serial: one task)
    retries: int = 3                  # resubmissions of a generation's lost tasks after a worker dies
    checkpoint_seconds: float = 1.0   # s between commits (summary, checkpoint, best.json); 0: every generation
    progress: bool = True             # tqdm progress bar on stderr
    memory_limit_gb: float | None = None  # GiB the config may need (jumpopt.memory); None: half the machine's

    def validate(self, p: str) -> None:
        """Check the name, the executor and the counts."""
        if self.name and (self.name in (".", "..") or any(c in self.name for c in "/\\\0")):
            raise ConfigError(f"{p}.name: expected a plain directory name, got {self.name!r}")
        if not self.runs_dir:
            raise ConfigError(f"{p}.runs_dir: expected a folder, got an empty string")
        _choice(f"{p}.executor", self.executor, EXECUTORS)
        _integer(f"{p}.workers", self.workers, 0)
        _positive(f"{p}.connect_timeout", self.connect_timeout)
        _integer(f"{p}.chunksize", self.chunksize, 0)
        _integer(f"{p}.retries", self.retries, 0)
        if not (isinstance(self.checkpoint_seconds, (int, float)) and math.isfinite(self.checkpoint_seconds)
                and self.checkpoint_seconds >= 0):
            raise ConfigError(f"{p}.checkpoint_seconds: expected a number >= 0, got {self.checkpoint_seconds!r}")
        if self.memory_limit_gb is not None:
            _positive(f"{p}.memory_limit_gb", self.memory_limit_gb)
        if self.scheduler and self.executor != "dask":
            raise ConfigError(f"{p}.scheduler: only used with run.executor = 'dask', not {self.executor!r}")


@dataclass(frozen=True)
class Config:
    """A whole experiment: model, start, stimulation, integrator, CE options, optimiser, GA, CMA-ES and run sections."""

    name: str = "jump"
    description: str = ""
    model: ModelConfig = field(default_factory=ModelConfig)
    activation: ActivationConfig = field(default_factory=ActivationConfig)
    initial_state: InitialStateConfig = field(default_factory=InitialStateConfig)
    stimulation: StimulationConfig = field(default_factory=StimulationConfig)
    integrator: IntegratorConfig = field(default_factory=IntegratorConfig)
    huxley: HuxleyConfig = field(default_factory=HuxleyConfig)
    biophysical: JumpBiophysicalConfig = field(default_factory=JumpBiophysicalConfig)
    optimizer: OptimizerConfig = field(default_factory=OptimizerConfig)
    ga: GAConfig = field(default_factory=GAConfig)
    cma: CMAConfig = field(default_factory=CMAConfig)
    run: RunConfig = field(default_factory=RunConfig)
    base_dir: str = field(default=".", metadata={"internal": True})  # folder the config came from

    def validate(self, p: str = "") -> None:
        """Validate every section."""
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if dataclasses.is_dataclass(value):
                value.validate(f.name)
        parameter_set_path(self)  # raises when the set is unknown or missing
        o = self.optimizer
        if o.method == "ga" and not (self.ga.max_generations or o.max_evaluations or self.ga.stall_generations):
            raise ConfigError("ga.max_generations/optimizer.max_evaluations/ga.stall_generations: "
                              "expected at least one stopping rule (all are 0)")
        if o.method == "cma" and not (o.max_evaluations or self.cma.max_generations):
            raise ConfigError("optimizer.max_evaluations/cma.max_generations: expected at least one stopping rule "
                              "(both are 0)")
        from .memory import check  # late import, like the GA's choices: memory.py reads these sections
        check(self)               # before anything is allocated: the memory the sizes imply


# ---------------------------------------------------------------------------------------------
# generic loading


def _type_name(tp) -> str:
    """A readable name of a field type for error messages."""
    names = {float: "a number", int: "an integer", bool: "true or false", str: "a string"}
    origin = typing.get_origin(tp)
    if origin in (types.UnionType, typing.Union):
        return " or ".join(_type_name(a) for a in typing.get_args(tp) if a is not type(None))
    if origin is tuple:
        return "a list of numbers"
    return names.get(tp, str(tp))


def _convert(path: str, value, tp):
    """Check value against the type hint tp and return it converted (lists -> tuples)."""
    origin = typing.get_origin(tp)
    if origin in (types.UnionType, typing.Union):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return _convert(path, value, args[0])
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path}: expected {_type_name(tp)}, got {value!r}")
        return tuple(_convert(f"{path}[{i}]", v, float) for i, v in enumerate(value))
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{path}: expected a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {value!r}")
        return value
    raise TypeError(tp)


def _build(cls, data: dict, path: str):
    """Build dataclass cls from a dict, rejecting unknown keys and wrong types."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if not f.metadata.get("internal")}
    kwargs = {}
    for key, value in data.items():
        where = f"{path}.{key}" if path else key
        if key not in fields:
            raise ConfigError(f"{where}: unknown key (expected one of {', '.join(fields)})")
        tp = hints[key]
        if dataclasses.is_dataclass(tp):
            if not isinstance(value, dict):
                raise ConfigError(f"{where}: expected a [{where}] table")
            kwargs[key] = _build(tp, value, where)
        else:
            kwargs[key] = _convert(where, value, tp)
    return cls(**kwargs)


def migrate_legacy(data: dict) -> dict:
    """Move the LEGACY_GA_KEYS of an older [ga] section to [optimizer] (an error when both give one)."""
    ga = data.get("ga")
    if not isinstance(ga, dict) or not any(k in ga for k in LEGACY_GA_KEYS):
        return data
    data = {**data, "ga": dict(ga)}
    opt = data["optimizer"] = dict(data.get("optimizer") or {}) if isinstance(data.get("optimizer", {}), dict) \
        else data["optimizer"]
    if not isinstance(opt, dict):
        return data
    for key in LEGACY_GA_KEYS:
        if key in data["ga"]:
            if key in opt:
                raise ConfigError(f"ga.{key}: also given as optimizer.{key}; keep only optimizer.{key}")
            opt[key] = data["ga"].pop(key)
    return data


# the top-level keys of the pendulum test's config (`pendulum.config.PendulumConfig`, whose package compiles its
# kernels when imported; tests/test_config.py checks that the two agree)
PENDULUM_KEYS = frozenset({"name", "ce", "activation", "theta0", "couplers", "protocol", "biophysical", "hill",
                           "numerics"})


def _task_keys() -> dict:
    """Each task's top-level config keys and the command that reads its files: {task: (keys, command)}."""
    def keys(cls):
        return frozenset(f.name for f in dataclasses.fields(cls) if not f.metadata.get("internal"))
    return {"jump": (keys(Config), "jumpopt simulate / optimize"), "pendulum-test": (PENDULUM_KEYS, "jumpopt pendulum"),
            "fibre": (keys(FibreConfig), "jumpopt fibre")}


def check_task(data: dict, task: str) -> None:
    """Raise a ConfigError naming the task when the TOML dict is another task's config, not a `task` config.

    A dict is another task's when some top-level key is unknown to `task` and every key is known to the other
    task (e.g. a pendulum-test file, with `theta0` and `[protocol]`, given to `jumpopt optimize`).
    """
    tasks = _task_keys()
    keys, known = set(data), tasks[task][0]
    if keys <= known:
        return
    for name, (other, command) in tasks.items():
        if name != task and keys <= other:
            raise ConfigError(f"a {name} config, not a {task} config ({', '.join(sorted(keys - known))} are "
                              f"{name} keys); run it with `{command}`")


def from_dict(data: dict, base_dir: str | Path = ".") -> Config:
    """Build and validate a Config from a plain dict (as read from TOML; older [ga] keys migrated)."""
    config = dataclasses.replace(_build(Config, migrate_legacy(data), ""), base_dir=str(base_dir))
    config.validate()
    return config


def load_config(path: str | Path) -> Config:
    """Read a TOML config; errors name the file and the key."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConfigError(f"{path}: config file not found") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    try:
        check_task(data, "jump")
        return from_dict(data, base_dir=path.resolve().parent)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def to_dict(config) -> dict:
    """The config as a plain nested dict (tuples as lists, None values left out)."""
    out = {}
    for f in dataclasses.fields(config):
        if f.metadata.get("internal"):
            continue
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            out[f.name] = to_dict(value)
        elif value is not None:
            out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


def parse_value(text: str):
    """Parse the value of a `--set key=value` override as a TOML value (bare words are strings)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        if text and all(c.isalnum() or c in "_-./" for c in text) and not text[:1].isdigit():
            return text                         # a bare word or path, e.g. nojf or data/rates.toml
        raise ConfigError(f"--set: cannot parse value {text!r} (expected a TOML value: a number, true/false, "
                          f"a bare word or path, or a quoted string)") from None


def with_overrides(config: Config, overrides: dict) -> Config:
    """A copy of config with dotted keys replaced, e.g. {"integrator.dt": 1e-6}; validated."""
    data = to_dict(config)
    for key, value in overrides.items():
        if key.startswith("ga.") and key[3:] in LEGACY_GA_KEYS:
            key = "optimizer." + key[3:]        # an older name of an [optimizer] key
        parts = key.split(".")
        node = data
        for part in parts[:-1]:
            if part not in node or not isinstance(node[part], dict):
                sections = [k for k, v in data.items() if isinstance(v, dict)]
                raise ConfigError(f"{key}: unknown section {part!r} (expected one of {', '.join(sections)})")
            node = node[part]
        if value is None:
            node.pop(parts[-1], None)      # back to the default
        else:
            node[parts[-1]] = list(value) if isinstance(value, tuple) else value
    return from_dict(data, base_dir=config.base_dir)


# ---------------------------------------------------------------------------------------------
# resolved copy, hash (parameter sets: jumpopt.model.parameter_sets)


def _toml_value(value) -> str:
    """One value in TOML syntax."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isfinite(value):
            return repr(value)
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, (int,)):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(type(value))


def dumps_toml(data: dict, prefix: str = "") -> str:
    """A nested dict of scalars and lists as TOML text (scalars first, then tables)."""
    lines = [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for k, v in data.items():
        if isinstance(v, dict):
            name = f"{prefix}.{k}" if prefix else k
            lines.append(f"\n[{name}]")
            lines.append(dumps_toml(v, name))
    return "\n".join(line for line in lines if line != "")


def resolved_dict(config: Config) -> dict:
    """The whole config plus the parameter-set content hash ([run] included; see `science_dict`)."""
    data = to_dict(config)
    digest = hashlib.sha256(parameter_set_path(config).read_bytes()).hexdigest()
    data["model"]["parameter_set_sha256"] = digest
    return data


def resolved_toml(config: Config) -> str:
    """The resolved config as TOML (with every default written out)."""
    return dumps_toml(resolved_dict(config)) + "\n"


# Sections that say only where and how a run executes (executor, workers, scheduler, chunk size, run
# folder, progress bar). They cannot change a result, since the same seed gives the same run on any
# executor, so they are kept in the resolved copy but left out of the hash.
EXECUTION_SECTIONS = ("run",)


def science_dict(config: Config) -> dict:
    """The resolved dict without the execution-only sections: everything that determines a result."""
    data = resolved_dict(config)
    for name in EXECUTION_SECTIONS:
        data.pop(name, None)
    return data


def config_hash(config: Config) -> str:
    """A short stable hash of the resolved config without [run] (first 16 hex digits of a SHA-256)."""
    canonical = json.dumps(science_dict(config), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()[:16]


def loads_resolved(text: str, base_dir: str | Path = ".") -> Config:
    """Read back a resolved TOML copy (the parameter-set hash line is dropped)."""
    data = tomllib.loads(text)
    data.get("model", {}).pop("parameter_set_sha256", None)
    return from_dict(data, base_dir=base_dir)


# ---------------------------------------------------------------------------------------------
# the fibre task (jumpopt fibre; docs/model.md §13): its own config, separate from the jump's (and its hash)

FIBRE_CE_MODELS = tuple(CE_OPTIONS)      # every CE model runs in the fibre task
THICK_VARIANTS = ("non-conserving", "conserving")


@dataclass(frozen=True)
class ProtocolConfig:
    """Fibre protocols (lengths in L0 from the reference length, velocities in L0/s, > 0 lengthening)."""

    pca: float = 4.5                  # pCa of the biophysical models (Ca = 10^(6 - pCa) uM)
    act: float = 1.0                  # activation: N_tot = act N_overlap (biophysical), q (Hill)
    tiso: float = 10.0                # s, the isometric hold before the stretches (and of isometric/fpca)
    amp: float = 0.0383               # L0, stretch amplitude (the tutorial's 4.149 h)
    v: float = 0.4545                 # L0/s, stretch velocity (the tutorial's 49.24 h/s)
    isi: float = 0.001                # s, wait between the return and the second stretch
    thold: float = 10.0               # s, the hold after the second stretch
    srs_length: float = 0.01          # L0, length change over which srs is measured
    lengths: tuple[float, ...] = (-0.5, -0.4, -0.3, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3, 0.4, 0.5)   # isometric F-L
    velocities: tuple[float, ...] = (-2.0, -1.5, -1.0, -0.5, -0.25, 0.0, 0.25, 0.5, 1.0, 1.5, 2.0)  # fv, L0/s
    fv_time: float = 0.2              # s, duration of each fv ramp (the length passes 0 at its end)
    pcas: tuple[float, ...] = (4.5, 5.0, 5.5, 5.6, 5.7, 5.8, 5.9, 6.0, 6.1, 6.2, 6.3, 6.4, 6.5, 7.0, 7.5, 8.0, 8.5, 9.0)
    acts: tuple[float, ...] = (0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)  # fpca of the non-biophysical CEs

    def validate(self, p: str) -> None:
        """Check ranges."""
        for name in ("tiso", "amp", "v", "srs_length", "fv_time", "act"):
            _positive(f"{p}.{name}", getattr(self, name))
        for name in ("isi", "thold"):
            _positive(f"{p}.{name}", getattr(self, name), strict=False)
        if self.srs_length >= self.amp:
            raise ConfigError(f"{p}.srs_length: expected a number below protocol.amp, got {self.srs_length!r}")
        for name in ("lengths", "velocities", "pcas", "acts"):
            if not getattr(self, name):
                raise ConfigError(f"{p}.{name}: expected at least one value")
        if any(not 0.0 < a <= 1.0 for a in self.acts):
            raise ConfigError(f"{p}.acts: expected values in (0, 1], got {list(self.acts)!r}")


@dataclass(frozen=True)
class BiophysicalConfig:
    """The biophysical CE models: variant and numerics (docs/model.md §13)."""

    thick: str = "non-conserving"     # thick filament: the tutorial's "non-conserving" or myosin-"conserving"
    drx0: float = 1.0 / 11.0          # initial DRX (the tutorial's protocol start; other states 0)
    dx: float = 0.02                  # h, bin width of the full model
    dt: float = 1e-4                  # s, step of the full model's split scheme
    dt_hold: float = 1e-3             # s, its step in an isometric hold after the first hold_fine seconds
    hold_fine: float = 0.5            # s, time at dt at the start of each hold (transients)
    x_support: float = 1.5            # h, |x| beyond which beta is treated as 0 (9 w)
    drop: float = 1e-12               # bins outside the support below drop * max n leave the window
    record_dt: float = 1e-3           # s, trajectory row spacing of the full model
    rtol: float = 1e-8                # Rosenbrock tolerances (DM and Hill)
    atol: float = 1e-10
    max_step: float = 0.05            # s, largest Rosenbrock step

    def validate(self, p: str) -> None:
        """Check choices and ranges."""
        _choice(f"{p}.thick", self.thick, THICK_VARIANTS)
        for name in ("dx", "dt", "dt_hold", "hold_fine", "x_support", "record_dt", "rtol", "atol", "max_step"):
            _positive(f"{p}.{name}", getattr(self, name))
        _positive(f"{p}.drop", self.drop, strict=False)
        if not 0.0 <= self.drx0 <= 1.0:
            raise ConfigError(f"{p}.drx0: expected a number in [0, 1], got {self.drx0!r}")


@dataclass(frozen=True)
class FibreConfig:
    """jumpopt fibre: protocol settings, biophysical numerics, and the jump muscle the Hill CE is taken from."""

    name: str = "fibre"
    jump_config: str = ""             # jump config (relative to this file) of the jump CEs' parameters ("": defaults)
    muscle: str = "vas"               # the jump muscle of the jump CEs' fibre
    stiff_tendon: float = 1000.0      # SEE stiffness factor of the jump CEs' fibre
    memory_limit_gb: float | None = None  # GiB a protocol run may allocate (None: half of the machine's memory)
    protocol: ProtocolConfig = field(default_factory=ProtocolConfig)
    biophysical: BiophysicalConfig = field(default_factory=BiophysicalConfig)
    base_dir: str = field(default=".", metadata={"internal": True})

    def validate(self, p: str = "") -> None:
        """Validate every section."""
        _choice("muscle", self.muscle, MUSCLES)
        _positive("stiff_tendon", self.stiff_tendon)
        if self.memory_limit_gb is not None:
            _positive("memory_limit_gb", self.memory_limit_gb)
        self.protocol.validate("protocol")
        self.biophysical.validate("biophysical")


def load_task_config(cls, task: str, path: str | Path | None = None, overrides: dict | None = None):
    """A config of dataclass `cls` for `task` ("fibre", "pendulum-test") from a TOML file (None: defaults) with
    dotted overrides; validated, errors name the file and key (or the task, for another task's file)."""
    data, base = {}, Path(".")
    if path is not None:
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise ConfigError(f"{path}: config file not found") from None
        except OSError as exc:
            raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{path}: not valid TOML ({exc})") from None
        base = path.resolve().parent
    for key, value in (overrides or {}).items():
        parts = key.split(".")
        node = data
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"{key}: {part} is not a section")
        node[parts[-1]] = list(value) if isinstance(value, tuple) else value
    try:
        check_task(data, task)
        config = dataclasses.replace(_build(cls, data, ""), base_dir=str(base))
        config.validate()
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}" if path is not None else str(exc)) from None
    return config


def load_fibre_config(path: str | Path | None = None, overrides: dict | None = None) -> FibreConfig:
    """A FibreConfig from a TOML file (None: defaults) with dotted overrides; errors name the file and key."""
    return load_task_config(FibreConfig, "fibre", path, overrides)
