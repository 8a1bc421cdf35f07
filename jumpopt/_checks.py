"""Range and choice checks of config fields: each raises `ConfigError` with one line naming the field."""
from __future__ import annotations

import math

from .errors import ConfigError


def _choice(path: str, value: str, allowed) -> None:
    """Raise unless value is one of allowed."""
    if value not in allowed:
        raise ConfigError(f"{path}: expected one of {', '.join(map(repr, allowed))}, got {value!r}")


def _positive(path: str, value: float, strict: bool = True) -> None:
    """Raise unless value > 0 (or >= 0 when not strict)."""
    if not math.isfinite(value) or value < 0 or (strict and value == 0):
        raise ConfigError(f"{path}: expected a {'positive' if strict else 'non-negative'} number, got {value!r}")


def _length(path: str, value, n: int) -> None:
    """Raise unless value is None or has n entries."""
    if value is not None and len(value) != n:
        raise ConfigError(f"{path}: expected {n} values, got {len(value)}")




def _integer(path: str, value: int, minimum: int, maximum: int | None = None) -> None:
    """Raise unless minimum <= value (<= maximum)."""
    if value < minimum or (maximum is not None and value > maximum):
        want = f"an integer in {minimum}..{maximum}" if maximum is not None else f"an integer >= {minimum}"
        raise ConfigError(f"{path}: expected {want}, got {value!r}")


def _probability(path: str, value: float) -> None:
    """Raise unless 0 <= value <= 1."""
    if not 0.0 <= value <= 1.0:
        raise ConfigError(f"{path}: expected a probability in [0, 1], got {value!r}")
