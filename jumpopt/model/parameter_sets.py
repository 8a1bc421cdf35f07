"""Parameter sets: the shipped sets A and B (`jumpopt/data`) or a TOML file named by the config (docs/model.md §1)."""
from __future__ import annotations

import tomllib
from pathlib import Path

from ..errors import ConfigError

DATA_DIR = Path(__file__).resolve().parents[1] / "data"
PARAMETER_SETS = {"A": DATA_DIR / "set_a.toml", "B": DATA_DIR / "set_b.toml"}


def parameter_set_path(config) -> Path:
    """The TOML file of the config's parameter set."""
    name = config.model.parameter_set
    if name in PARAMETER_SETS:
        return PARAMETER_SETS[name]
    path = Path(config.base_dir) / name
    if not path.is_file():
        raise ConfigError(f"model.parameter_set: expected 'A', 'B' or an existing file, got {name!r}")
    return path


def load_parameter_set(config) -> dict:
    """The raw parameter-set tables, checked against the shipped sets' layout (check_parameter_set)."""
    path = parameter_set_path(config)
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    if path not in PARAMETER_SETS.values():
        check_parameter_set(data, _layout(), path)
    return data


def _layout() -> dict:
    """The tables and keys every parameter set has: those of set A (set B has the same), without its name."""
    data = tomllib.loads(PARAMETER_SETS["A"].read_text())
    return {k: v for k, v in data.items() if k not in ("name", "description")}


def check_parameter_set(data: dict, layout: dict, path, where: str = "") -> None:
    """Raise a ConfigError naming the file and key for a table or key of `layout` that data lacks, or a value of
    another shape (a list of another length, a number for a list, text for a number); extra keys are allowed."""
    for key, ref in layout.items():
        name = f"{where}{key}"
        if key not in data:
            raise ConfigError(f"{path}: {'[' + name + '] table' if isinstance(ref, dict) else name}: missing "
                              f"(a parameter set has the tables and keys of the shipped set A)")
        value = data[key]
        if isinstance(ref, dict):
            if not isinstance(value, dict):
                raise ConfigError(f"{path}: {name}: expected a [{name}] table")
            check_parameter_set(value, ref, path, f"{name}.")
        elif isinstance(ref, list):
            kind = "names" if all(isinstance(r, str) for r in ref) else "numbers"
            ok = isinstance(value, list) and len(value) == len(ref) and all(
                isinstance(v, str) if kind == "names" else _is_number(v) for v in value)
            if not ok:
                raise ConfigError(f"{path}: {name}: expected {len(ref)} {kind}, got {value!r}")
        elif not _is_number(value):
            raise ConfigError(f"{path}: {name}: expected a number, got {value!r}")


def _is_number(v) -> bool:
    """An int or float (not a bool)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)
