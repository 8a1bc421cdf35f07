"""The CE seam: a registry from `model.muscle` to the CE model's kernel and state layout.

A CE model is one module with `rhs` and `advance` (compiled with layout.RHS_SIG / ADVANCE_SIG),
and a `setup(config, arrays, init) -> CESetup` that builds its parameter array `cp`, its initial
ODE states (appended to y after layout.N_SHARED) and its between-step state z (and optionally
`summarize` and `snapshots`). Adding a CE model is that module plus one line in the numba-free
`jumpopt.model.ce_options.CE_TABLE` (name, options section, module), which config validation also
reads, so that validating a config compiles no kernel (docs/model.md §10). Skeleton, activation, SEE/PEE, stimulation and heel
functions are shared (simulate.body); the integrators never branch on the CE model.
"""
from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from ..model.ce_options import CE_TABLE


class CESetup(NamedTuple):
    """What a CE model adds to a simulation: parameters, initial ODE states, between-step state."""

    cp: np.ndarray                 # float64 CE parameters
    y_ce: np.ndarray               # initial CE ODE states (appended to the shared 20)
    z: np.ndarray                  # initial between-step state (advanced exactly after each step)
    extra_columns: tuple = ()      # (name, w offset) pairs: per-muscle trajectory columns name_<m>
    snap_idx: np.ndarray = np.zeros(0, dtype=np.int64)  # ODE states copied every snap_every steps
    snap_every: int = 0
    max_step: float = np.inf       # s, largest step the adaptive integrator may take
    dy_ranges: bool = False        # True: the rhs reports its derivative's ranges (body.WS_N_DY): Heun's ranged kernel


class CEModel(NamedTuple):
    """A registered CE model."""

    name: str
    rhs: Callable
    advance: Callable
    setup: Callable                # (config, arrays, init) -> CESetup
    summarize: Callable | None = None  # (y_stop, z_stop, setup) -> dict of extra result fields
    snapshots: Callable | None = None  # (raw rows [t, y[snap_idx]...], setup) -> DataFrame


def _factory(name: str, module: str) -> Callable[[], CEModel]:
    """A factory that imports the CE's kernel module (lazily: validating a config compiles nothing)."""
    def make() -> CEModel:
        mod = importlib.import_module(f"{__package__}.{module}")
        return CEModel(name, mod.rhs, mod.advance, mod.setup, getattr(mod, "summarize", None),
                       getattr(mod, "snapshots", None))
    return make


# name -> factory, one per line of the numba-free CE_TABLE (jumpopt.model.ce_options)
CE_MODELS: dict[str, Callable[[], CEModel]] = {name: _factory(name, module) for name, (_, module) in CE_TABLE.items()}


def get_ce_model(name: str) -> CEModel:
    """The registered CE model of that name."""
    return CE_MODELS[name]()
