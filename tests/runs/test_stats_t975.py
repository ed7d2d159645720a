"""The one Student-t table (:func:`evacgym.runs.stats.t975`) and the callers that used their own."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evacgym.runs.stats import mean_ci, t975


@pytest.mark.parametrize("df", [*range(1, 41), 50, 60, 80, 100, 120, 200, 1000, 10_000])
def test_t975_is_the_student_t_quantile(df):
    scipy_stats = pytest.importorskip("scipy.stats")
    assert t975(df) == pytest.approx(scipy_stats.t.ppf(0.975, df), abs=1e-3)


def test_t975_at_df_11_is_not_the_df_12_value():
    """The accuracy study's own table returned the df = 12 quantile (2.179) for df = 11, narrowing
    its intervals; the true quantile is 2.2010 (scipy.stats.t.ppf(0.975, 11))."""
    assert t975(11) == pytest.approx(2.2010, abs=5e-4)
    assert t975(1) == pytest.approx(12.706, abs=1e-3) and t975(0) == math.inf


def test_accuracy_interval_uses_the_one_table():
    from evacgym.studies.verify.accuracy import _ci

    v = np.arange(12.0)  # df = 11
    m, h = _ci(v)
    assert m == pytest.approx(5.5)
    assert h == pytest.approx(mean_ci(v.tolist())["ci"])
    assert h == pytest.approx(t975(11) * v.std(ddof=1) / math.sqrt(12))


def test_door_controllers_use_the_runs_statistics():
    import evacgym.agents.door_controllers as dc

    assert dc.mean_ci is mean_ci
