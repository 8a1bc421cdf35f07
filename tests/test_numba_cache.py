"""Every cached compiled function of jumpopt is stamped with the whole package's source (docs/model.md §8)."""
import importlib
import pkgutil

from numba.core.registry import CPUDispatcher

import jumpopt
from jumpopt.model.numba_cache import package_stamp


def test_stamp_changes_with_any_source_file(tmp_path):
    """Editing, adding or renaming any .py file changes the stamp; a __pycache__ file or a data file does not."""
    (tmp_path / "sub").mkdir()
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "sub" / "b.py").write_text("y = 2\n")
    stamps = [package_stamp(tmp_path)]
    for step in ("edit", "add", "rename", "pycache", "data"):
        if step == "edit":
            (tmp_path / "sub" / "b.py").write_text("y = 3\n")
        elif step == "add":
            (tmp_path / "c.py").write_text("")
        elif step == "rename":
            (tmp_path / "c.py").rename(tmp_path / "d.py")
        elif step == "pycache":
            (tmp_path / "__pycache__").mkdir()
            (tmp_path / "__pycache__" / "e.py").write_text("z = 0\n")
        else:
            (tmp_path / "set.toml").write_text("k = 1\n")
        package_stamp.__globals__["_STAMPS"].pop(tmp_path, None)
        stamps.append(package_stamp(tmp_path))
    assert len(set(stamps[:4])) == 4                       # edit, add, rename: each a new stamp
    assert stamps[4] == stamps[3] and stamps[5] == stamps[3]   # bytecode and data files: the same


def test_every_cached_function_uses_the_package_stamp():
    """All cache=True dispatchers of every jumpopt module: a jumpopt locator whose source stamp is the package's."""
    found = 0
    for info in pkgutil.walk_packages(jumpopt.__path__, "jumpopt."):
        if info.name.endswith(("__main__", "cli")):
            continue
        module = importlib.import_module(info.name)
        for obj in vars(module).values():
            cache = getattr(obj, "_cache", None) if isinstance(obj, CPUDispatcher) else None
            impl = getattr(cache, "_impl", None)
            if impl is None or obj.__module__ != info.name:
                continue
            locator = impl.locator if hasattr(impl, "locator") else impl._locator
            assert getattr(locator, "jumpopt", False), f"{info.name}.{obj.__name__}: {type(locator).__name__}"
            assert locator.get_source_stamp() == package_stamp()
            found += 1
    assert found > 100
