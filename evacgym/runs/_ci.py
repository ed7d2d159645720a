"""Means with 95 % Student-t confidence intervals: the one Student-t table of evacgym.

Public through :mod:`evacgym.runs.stats` (``from evacgym.runs.stats import mean_ci, t975``); a
separate module only so that ``stats.py`` is not rewritten while it is edited elsewhere (fold it in
later). ``tests/test_layers.py`` checks :func:`t975` against ``scipy.stats.t.ppf(0.975, df)``.
"""

from __future__ import annotations

import math
from typing import Iterable

__all__ = ["t975", "mean_ci"]

# Two-sided 95 % quantiles of Student's t for df = 1..30.
_T = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131,
      2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042)


def t975(df: int) -> float:
    """0.975 quantile of Student's t with ``df`` degrees of freedom (``inf`` for df < 1)."""
    if df < 1:
        return math.inf
    if df <= 30:
        return _T[df - 1]
    # beyond 30: the Cornish–Fisher expansion to second order (error < 1e-4; the first-order term
    # alone is 3e-3 off at df = 31)
    z = 1.959964
    return z + (z ** 3 + z) / (4 * df) + (5 * z ** 5 + 16 * z ** 3 + 3 * z) / (96 * df ** 2)


def mean_ci(values: Iterable[float | None]) -> dict[str, float | int | None]:
    """``n, mean, sd, sem, ci`` (half-width of the 95 % t interval, same unit as the values) of the
    finite non-None values; ``None`` where undefined (no value; one value for ``sd``, ``sem``, ``ci``)."""
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    n = len(v)
    if n == 0:
        return {"n": 0, "mean": None, "sd": None, "sem": None, "ci": None}
    m = sum(v) / n
    if n == 1:
        return {"n": 1, "mean": m, "sd": None, "sem": None, "ci": None}
    sd = math.sqrt(sum((x - m) ** 2 for x in v) / (n - 1))
    sem = sd / math.sqrt(n)
    return {"n": n, "mean": m, "sd": sd, "sem": sem, "ci": t975(n - 1) * sem}
