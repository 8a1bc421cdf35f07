"""jumpopt: maximum-height squat-jump optimisation with Hill-type and cross-bridge muscle models.

The public API is the names in ``__all__``; each is imported on first use (a module ``__getattr__``),
so ``import jumpopt`` compiles no kernel and imports neither numba nor the simulator. Submodules
not reached from these names are implementation and may change.
"""
from __future__ import annotations

import importlib
import sys
import types

# public name -> (module, attribute), imported lazily
_API = {
    "simulate": ("jumpopt.simulate", "simulate"),
    "Simulator": ("jumpopt.simulate", "Simulator"),
    "SimResult": ("jumpopt.simulate", "SimResult"),
    "Status": ("jumpopt.simulate.result", "Status"),
    "Config": ("jumpopt.config", "Config"),
    "load_config": ("jumpopt.config", "load_config"),
    "optimize": ("jumpopt.runner.optimize", "optimize"),
    "RunInterrupted": ("jumpopt.runner.optimize", "RunInterrupted"),
    "load_run": ("jumpopt.analysis.runs", "load_run"),
    "Run": ("jumpopt.analysis.runs", "Run"),
    "GeneticAlgorithm": ("jumpopt.ga.algorithm", "GeneticAlgorithm"),
    "Evaluator": ("jumpopt.runner.evaluator", "Evaluator"),
    "JumpoptError": ("jumpopt.errors", "JumpoptError"),
    "ConfigError": ("jumpopt.errors", "ConfigError"),
    "RunDirError": ("jumpopt.errors", "RunDirError"),
}

__all__ = sorted(_API) + ["__version__"]


def __getattr__(name: str):
    """Import a public name on first use; ``__version__`` comes from the package metadata."""
    if name == "__version__":
        from importlib.metadata import version
        return version("jumpopt")
    try:
        module, attr = _API[name]
    except KeyError:
        raise AttributeError(f"module 'jumpopt' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))


class _Package(types.ModuleType):
    """The package module: importing the subpackage `jumpopt.simulate` must not hide the function."""

    def __setattr__(self, name, value):
        if name in _API and isinstance(value, types.ModuleType):
            return      # the import system binds a loaded subpackage on its parent; the API name wins
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
