"""Early stops of failing jumps (docs/model.md §9): the Hill jumps that a stop rule keyed on the f_L floor would break.

No stop rule ships: a CE on the f_L floor (lcerel < 1 - width = 0.44), even within 0.001 of the lcerel_min = 0.3
guard, can still end in a take-off. These patterns (rows of the measurement of §9) pin that: a rule that stopped
them early would turn an `ok` jump into a failure.
"""
import numpy as np
import pytest

from jumpopt.config import load_config
from jumpopt.simulate import Simulator, Status

from conftest import CONFIGS

# seed-2024 uniform patterns on [0, 0.5]^6 s (rows 1414 and 1866 of the §9 measurement), configs/hill.toml
FLOOR_AND_BACK = (0.09236060001069285, 0.29423369736145166, 0.08281969750359153, 0.06002189659930457,
                  0.199960137350291, 0.32007312164239005)
AT_THE_GUARD = (0.1374625460979494, 0.49914109681964036, 0.11117598427726633, 0.008503932873119957,
                0.4532060383109204, 0.42778153713900335)


@pytest.fixture(scope="module")
def sim():
    """configs/hill.toml (the start at rest of `jumpopt bench`'s GA mix)."""
    return Simulator(load_config(CONFIGS / "hill.toml"))


def after_floor(lc):
    """(min, later max) of an lcerel series from its first row on the f_L floor (lcerel < 0.44)."""
    j = int(np.argmax(lc < 0.44))
    assert lc[j] < 0.44
    return lc[j:].min(), lc[j + int(np.argmin(lc[j:])):].max()


def test_floor_entry_is_not_a_failure(sim):
    """Soleus down to 0.33 and gastrocnemius to 0.40 on the f_L floor, both back above 0.45, then take-off."""
    r = sim.run(FLOOR_AND_BACK)
    assert r.status == Status.OK
    assert r.height == pytest.approx(1.07416, abs=1e-4)
    assert r.takeoff_time == pytest.approx(0.34128, abs=1e-4)
    tr = r.trajectory
    lo, back = after_floor(tr["lcerel_sol"].to_numpy())
    assert lo < 0.335 and back > 0.45
    lo, back = after_floor(tr["lcerel_gas"].to_numpy())
    assert lo < 0.40 and back > 0.55


def test_ok_within_a_thousandth_of_the_guard(sim):
    """Rectus femoris reaches lcerel 0.3001 (guard 0.3) at take-off and the jump is ok."""
    r = sim.run(AT_THE_GUARD)
    assert r.status == Status.OK
    assert r.height == pytest.approx(0.96197, abs=1e-4)
    lc = r.trajectory["lcerel_rec"].to_numpy()
    assert 0.3 < lc.min() < 0.301
    assert lc[-1] < 0.301                           # the last row is the stop (take-off)
