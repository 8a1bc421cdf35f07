"""The pendulum's rate fit: schedule, targets and measures of the published rows (docs/model.md §15.10)."""
import json

import numpy as np
import pytest

from jumpopt.cli import main
from jumpopt.model import biophysical as B
from jumpopt.pendulum import fit as F

NOJF = {"f": 751.51, "k11": 53.715, "k21": 341.94, "k22": 0.20122, "JF": 70.81}
JF = {"f": 2000.0, "k11": 16.869, "k21": 462.72, "k22": 0.25649, "JF": 3.6207}


def params(values):
    """The fit's start set with `values` replaced."""
    bp = B.load_params()
    for k, v in {**F.START, **values}.items():
        bp[B.PARAM_NAMES.index(k)] = v
    return bp


def test_schedule_and_target():
    """21 segments over 2.8 s, back to +2.5 L0/s after a 0.1 s recovery; F_t(0) = 1.0020, F_t(-5) ~ 0."""
    tb, _, v = F.schedule()
    assert v.size == 21 and tb[-1] == pytest.approx(2.8)
    assert tb[21] - tb[20] == pytest.approx(0.1) and v[17] == v[20] == 2.5
    assert F.target_force(0.0) == pytest.approx(1.0020, abs=1e-4)
    assert abs(F.target_force(-5.0)) < 0.02


def test_measures_of_the_published_rows():
    """The published rows' measures in this formulation: noJF misses the SRS target (ratio ~ 1, table 0.999), the
    JF row nearly meets it (table 0.640); F-v squared errors near the table's 0.0216 / 0.0296."""
    fv, ratio, status = F.residuals_of(params(NOJF))
    assert status == 0 and ratio > 0.99 and np.sum(fv ** 2) == pytest.approx(0.0216, rel=0.35)
    fv, ratio, status = F.residuals_of(params(JF))
    assert status == 0 and ratio == pytest.approx(0.64, abs=0.06) and np.sum(fv ** 2) == pytest.approx(0.0296, rel=0.35)


@pytest.mark.slow
def test_fit_lowers_the_cost(capsys):
    """jumpopt pendulum-fit (noJF free set) ends below the cost of the published noJF row in this formulation."""
    assert main(["pendulum-fit", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    fv, ratio, _ = F.residuals_of(params(NOJF))
    assert r["cost"] < 10 * np.sum(fv ** 2) + 100 * (F.SRS_TARGET - ratio) ** 2
    assert set(r) >= {"f", "k11", "k21", "k22", "JF", "srs_ratio", "fv_sse"}
