"""The stiff-phase W step of the adaptive integrator (docs/model.md §8): accuracy on a floor-crossing pattern."""
import pytest

from jumpopt.config import IntegratorConfig, load_config, with_overrides
from jumpopt.errors import ConfigError
from jumpopt.simulate import Simulator

from conftest import CONFIGS

# a random pattern of the 2,000 checked (seed 2024) whose take-off follows a stiff phase: DOPRI5 alone is 1.84e-5 m
# off the tight reference (DOPRI5 at rtol = atol = 1e-11: 1.0900250708 m), with the W step 2.3e-8 m
T_STIFF = (0.06197051068732223, 0.2791195579847205, 0.0036305294011276246, 0.44626946225054487, 0.30292327454752205,
           0.1485022873336771)


def test_stiff_phase_is_validated():
    """A non-boolean stiff_phase is a one-line ConfigError."""
    with pytest.raises(ConfigError, match="stiff_phase"):
        IntegratorConfig(stiff_phase="yes").validate("integrator")


def test_w_step_at_least_as_accurate():
    """On a pattern with a stiff phase before take-off, the W step is within 1e-7 m of the tight reference (DOPRI5 alone is not)."""
    hill_config = load_config(CONFIGS / "hill.toml")          # the start at rest of the GA runs
    ref = Simulator(with_overrides(hill_config, {"integrator.stiff_phase": False, "integrator.rtol": 1e-11,
                                                 "integrator.atol": 1e-11, "integrator.max_steps": 2_000_000}))
    r_ref = ref.run(T_STIFF, record=False)
    new = Simulator(with_overrides(hill_config, {"integrator.stiff_phase": True})).run(T_STIFF, record=False)
    old = Simulator(with_overrides(hill_config, {"integrator.stiff_phase": False})).run(T_STIFF, record=False)
    assert r_ref.ok and new.ok and old.ok
    assert abs(new.height - r_ref.height) < 1e-7
    assert abs(new.height - r_ref.height) <= abs(old.height - r_ref.height)
    assert abs(old.height - r_ref.height) > 1e-5         # the explicit error the W step removes (1.84e-5 m)
