"""Shared fixtures: the shipped configs and a cache of compiled simulators."""
from pathlib import Path

import pytest

from jumpopt.config import load_config, with_overrides
from jumpopt.simulate import Simulator

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
# The phi0-kept start (docs/model.md §7: not static). The accuracy tests' numbers were derived for it before the
# shipped configs moved to the start at rest, so they set it explicitly.
PHI0_KEPT = {"initial_state.com_over_toe": False}


def load_phi0(path):
    """A shipped config with the phi0-kept start (PHI0_KEPT)."""
    return with_overrides(load_config(path), PHI0_KEPT)


@pytest.fixture(scope="session")
def hill_config():
    """configs/hill.toml with the phi0-kept start (PHI0_KEPT)."""
    return load_phi0(CONFIGS / "hill.toml")


@pytest.fixture(scope="session")
def wong_config():
    """configs/wong2016.toml."""
    return load_config(CONFIGS / "wong2016.toml")


@pytest.fixture(scope="session")
def make_sim():
    """Simulator factory with overrides, cached per (config, overrides)."""
    cache = {}

    def make(config, **overrides):
        key = (id(config), tuple(sorted(overrides.items())))
        if key not in cache:
            cfg = with_overrides(config, {k.replace("__", "."): v for k, v in overrides.items()}) if overrides else config
            cache[key] = Simulator(cfg)
        return cache[key]

    return make


@pytest.fixture(scope="session")
def huxley_reference():
    """Reference Huxley jumps (configs/huxley.toml), cached per switch-time pattern."""
    cache = {}
    sim = {}

    def run(T):
        key = tuple(T)
        if key not in cache:
            if "sim" not in sim:
                sim["sim"] = Simulator(load_phi0(CONFIGS / "huxley.toml"))
            cache[key] = sim["sim"].run(list(T))
        return cache[key]

    return run
