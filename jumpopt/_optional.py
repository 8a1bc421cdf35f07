"""Optional dependencies: import one, or fail with one line that names the extra that provides it."""
from __future__ import annotations

import importlib

from .errors import JumpoptError

# module -> (pip requirement, extra of pyproject.toml that installs it)
EXTRAS = {
    "matplotlib": ("matplotlib", "plot"),
    "distributed": ("dask[distributed]", "dask"),
    "nbclient": ("nbclient", "notebook"),
    "nbformat": ("nbformat", "notebook"),
}


class MissingDependency(JumpoptError, ImportError):
    """An optional dependency is not installed (the message names the extra)."""


def require(module: str, what: str):
    """Import module and return it; a `MissingDependency` naming the extra when it is not installed."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        if exc.name is not None and exc.name.split(".")[0] != module.split(".")[0]:
            raise
        package, extra = EXTRAS[module.split(".")[0]]
        raise MissingDependency(f"{what} needs {package}, which is not installed: "
                                f"pip install -e '.[{extra}]' (or pip install '{package}')") from None
