"""Grid-search baseline for vestibule design: the paper's own method (SPEC §6) — its result and choice.

:class:`GridSearchResult` and :func:`best_point` are pure (a table in, the optimum out);
:func:`evacgym.runs.grid_search.grid_search`, which runs the simulations, runs every ``(d, w)`` of a grid over ``seeds`` initial conditions (through the
sweep machinery, so it runs on local processes or Dask and resumes from a store) and returns the
``(d, w)`` of highest mean flow ``J`` with its 95 % confidence interval, the points statistically
indistinguishable from it, and the whole table.

Caveats, stated in the result: the best mean of many noisy points is biased upwards (winner's
curse), so quote the interval, not only the mean; points where a run hit the time limit have no
valid mean ``J`` and are not eligible for the optimum (they are listed in ``table`` with
``n_unfinished > 0``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

__all__ = ["GridSearchResult", "best_point"]


@dataclass
class GridSearchResult:
    """Outcome of :func:`evacgym.runs.grid_search.grid_search`.

    Attributes:
        layout, v_d, n_agents, dt: what was searched.
        best_d, best_w: the optimum (``best_d`` is ``None`` for layout ``"none"``, where ``w`` is the exit width).
        best_J: its mean flow [p/s]; ``ci_low``, ``ci_high``: the 95 % t interval; ``n_seeds``: runs behind it.
        contenders: ``(d, w)`` of the points whose 95 % interval overlaps the optimum's (including it).
        table: one aggregated dict per grid point (see :func:`evacgym.runs.stats.aggregate`).
    """

    layout: str
    v_d: float
    n_agents: int
    dt: float
    best_d: float | None
    best_w: float | None
    best_J: float | None
    ci_low: float | None
    ci_high: float | None
    n_seeds: int
    contenders: list[tuple[float | None, float]] = field(default_factory=list)
    table: list[dict] = field(default_factory=list)

    @property
    def best(self) -> tuple[float | None, float | None]:
        return self.best_d, self.best_w

    def to_frame(self):
        """The table as a pandas ``DataFrame`` (needs pandas)."""
        import pandas as pd

        cols = ["d", "w", "J", "J_ci", "J_sd", "J_n", "n_unfinished", "rho", "overlap", "p_exit", "p_vestibule",
                "p_inside"]
        return pd.DataFrame([{c: r.get(c) for c in cols} for r in self.table])

    def line(self) -> str:
        if self.best_J is None:
            return f"{self.layout}: no eligible point (every point has unfinished or failed runs)"
        where = f"w={self.best_w:g}" if self.best_d is None else f"d={self.best_d:g}, w={self.best_w:g}"
        ci = "" if self.ci_low is None else f" [{self.ci_low:.2f}, {self.ci_high:.2f}]"
        return (f"{self.layout} (v_d={self.v_d:g}, N={self.n_agents}, {self.n_seeds} seeds): best {where}, "
                f"J = {self.best_J:.2f}{ci} p/s; {len(self.contenders)} point(s) within the interval")


def best_point(table: Sequence[Mapping[str, Any]]) -> tuple[dict | None, list[tuple[float | None, float]]]:
    """The eligible point of highest mean ``J`` and the points whose 95 % interval overlaps its."""
    eligible = [p for p in table if p.get("J") is not None and not p.get("n_unfinished") and not p.get("n_error")]
    if not eligible:
        return None, []
    best = max(eligible, key=lambda p: p["J"])
    lo = best["J"] - (best["J_ci"] or 0.0)
    contenders = [(p["d"], p["w"]) for p in eligible if p["J"] + (p["J_ci"] or 0.0) >= lo]
    return dict(best), contenders
