"""Numba's on-disk caches of jumpopt's compiled functions, stamped with the whole package's source (docs/model.md §8).

Numba checks a cached function against its own source file only. A kernel inlines and calls functions of other
files (the rhs inlines the skeleton of simulate/body.py, the integrators call the CE's rhs), so an edit of one of
those, or an upgrade of jumpopt, would leave the cache of the kernel valid and run the old compiled code. The
locators installed here give every function defined inside the jumpopt package one stamp: a hash of the contents
of all its .py files. Any change of the package recompiles everything once; nothing stale is ever loaded.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

from numba.core import caching

PACKAGE = Path(__file__).resolve().parents[1]
_STAMPS: dict = {}


def package_stamp(root: Path = PACKAGE) -> str:
    """sha256 of the relative paths and contents of every .py file under root (computed once per process)."""
    root = Path(root)
    if root not in _STAMPS:
        h = hashlib.sha256()
        for f in sorted(p for p in root.rglob("*.py") if "__pycache__" not in p.parts):
            h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
        _STAMPS[root] = h.hexdigest()
    return _STAMPS[root]


def _inside_package(py_file) -> bool:
    try:
        return Path(py_file).resolve().is_relative_to(PACKAGE)
    except (OSError, ValueError):
        return False


def _stamped(base):
    """A locator like base (where the cache lives), for jumpopt's functions only, stamped with package_stamp()."""
    class Locator(base):
        jumpopt = True

        def get_source_stamp(self):
            return package_stamp()

        @classmethod
        def from_function(cls, py_func, py_file):
            return super().from_function(py_func, py_file) if _inside_package(py_file) else None

    Locator.__name__ = Locator.__qualname__ = "Jumpopt" + base.__name__
    return Locator


def install() -> None:
    """Put the stamped locators ahead of Numba's own (once): NUMBA_CACHE_DIR first, then the in-tree __pycache__."""
    classes = caching.CacheImpl._locator_classes
    if not any(getattr(c, "jumpopt", False) for c in classes):
        bases = (caching.UserProvidedCacheLocator, caching.InTreeCacheLocator, caching.UserWideCacheLocator)
        classes[:0] = [_stamped(b) for b in bases]


install()
