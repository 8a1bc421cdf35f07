"""The CE seam: a registry from `model.muscle` to the CE model's kernel and state layout.

A CE model is one module with `rhs` and `advance` (compiled with layout.RHS_SIG / ADVANCE_SIG),
and a `setup(config, arrays, init) -> CESetup` that builds its parameter array `cp`, its initial
ODE states (appended to y after layout.N_SHARED) and its between-step state z. Adding a CE model
is that module plus one line in CE_MODELS (and, for its options, a line in the numba-free
`jumpopt.model.ce_options.CE_OPTIONS`, which config validation reads, so that validating a
config compiles no kernel; a test checks the two name lists agree). Skeleton, activation, SEE/PEE, stimulation and heel
functions are shared (simulate.body); the integrators never branch on the CE model.
"""
from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np


class CESetup(NamedTuple):
    """What a CE model adds to a simulation: parameters, initial ODE states, between-step state."""

    cp: np.ndarray                 # float64 CE parameters
    y_ce: np.ndarray               # initial CE ODE states (appended to the shared 20)
    z: np.ndarray                  # initial between-step state (advanced exactly after each step)
    extra_columns: tuple = ()      # (name, w offset) pairs: per-muscle trajectory columns name_<m>
    snap_idx: np.ndarray = np.zeros(0, dtype=np.int64)  # ODE states copied every snap_every steps
    snap_every: int = 0
    max_step: float = np.inf       # s, largest step the adaptive integrator may take


class CEModel(NamedTuple):
    """A registered CE model."""

    name: str
    rhs: Callable
    advance: Callable
    setup: Callable                # (config, arrays, init) -> CESetup
    summarize: Callable | None = None  # (y_stop, z_stop, setup) -> dict of extra result fields
    snapshots: Callable | None = None  # (raw rows [t, y[snap_idx]...], setup) -> DataFrame


def _hill_setup(config, arrays, init):
    """Hill CE: the state is lcerel, no parameters beyond mp, nothing between steps."""
    return CESetup(np.zeros(0), np.asarray(init.lcerel, float).copy(), np.zeros(0))


def _hill():
    from . import ce_hill
    return CEModel("hill", ce_hill.rhs, ce_hill.advance, _hill_setup)


def _huxley():
    from . import ce_huxley
    return CEModel("huxley", ce_huxley.rhs, ce_huxley.advance, ce_huxley.setup, ce_huxley.summarize,
                   ce_huxley.snapshots)


def _huxley_fast():
    from . import ce_huxley_fast
    return CEModel("huxley-fast", ce_huxley_fast.rhs, ce_huxley_fast.advance, ce_huxley_fast.setup,
                   ce_huxley_fast.summarize)


def _huxley_dm():
    from . import ce_huxley_dm
    return CEModel("huxley-dm", ce_huxley_dm.rhs, ce_huxley_dm.advance, ce_huxley_dm.setup, ce_huxley_dm.summarize)


def _biophysical_dm():
    from . import ce_biophysical_dm
    return CEModel("biophysical-dm", ce_biophysical_dm.rhs, ce_biophysical_dm.advance, ce_biophysical_dm.setup,
                   ce_biophysical_dm.summarize, ce_biophysical_dm.snapshots)


def _biophysical():
    from . import ce_biophysical
    return CEModel("biophysical", ce_biophysical.rhs, ce_biophysical.advance, ce_biophysical.setup,
                   ce_biophysical.summarize)


# name -> factory (imported lazily, so a config can be validated without compiling kernels)
CE_MODELS: dict[str, Callable[[], CEModel]] = {
    "hill": _hill,
    "huxley": _huxley,
    "huxley-dm": _huxley_dm,
    "huxley-fast": _huxley_fast,
    "biophysical-dm": _biophysical_dm,
    "biophysical": _biophysical,
}


def get_ce_model(name: str) -> CEModel:
    """The registered CE model of that name."""
    return CE_MODELS[name]()
