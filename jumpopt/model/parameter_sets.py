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
    """The raw parameter-set tables."""
    path = parameter_set_path(config)
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
