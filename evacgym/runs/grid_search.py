"""Grid search over vestibule designs ``(d, w)`` by highest mean flow: the paper's own method (SPEC §6).

:func:`grid_search` runs every ``(d, w)`` of a grid over ``seeds`` initial conditions through the
sweep machinery (on local processes or Dask, resuming from a store) and returns a
:class:`GridSearchResult`: the ``(d, w)`` of highest mean flow ``J`` with its 95 % confidence
interval, the points statistically indistinguishable from it, and the whole table.
:func:`best_point` is the pure choice (an aggregated table in, the optimum out).

Caveats, stated in the result: the best mean of many noisy points is biased upwards (winner's
curse), so quote the interval, not only the mean; points where a run hit the time limit have no
valid mean ``J`` and are not eligible for the optimum (they are listed in ``table`` with
``n_unfinished > 0``).
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

from .executors import make_executor
from .stats import aggregate
from .store import ResultStore
from .sweep import SweepSpec, grid_from_mapping, run_sweep

__all__ = ["grid_search", "GridSearchResult", "best_point"]


@dataclass
class GridSearchResult:
    """Outcome of :func:`grid_search`.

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


def grid_search(
    layout: str,
    d: Iterable[float] | str = (2, 3, 4, 5),
    w: Iterable[float] | str = tuple(range(2, 13)),
    *,
    v_d: float = 6.0,
    n_agents: int = 200,
    seeds: int | Sequence[int] = 30,
    seed_base: int = 0,
    dt: float | None = None,
    time_limit: float = 300.0,
    options: Mapping[str, Any] | None = None,
    store: Any = None,
    executor: Any = None,
    progress: bool = False,
    **running: Any,
) -> GridSearchResult:
    """Search ``(d, w)`` for the highest mean evacuation flow.

    Args:
        layout: ``"one-door"``, ``"two-door"`` (or ``"none"``: ``w`` is then the exit width, ``d`` unused).
        d, w: grid values in agent diameters (sequences, or strings such as ``"2:5"``, ``"2:12:1"``).
        v_d, n_agents, seeds, seed_base, dt, time_limit, options: as in :class:`evacgym.runs.sweep.Grid`
            (``dt`` default: the engine's default step; ``seeds`` an int count or a list).
        store: a :class:`~evacgym.runs.store.ResultStore` or a path (resumes what is there);
            default a temporary store removed afterwards.
        executor: an executor of :mod:`evacgym.runs.executors` (any object with its interface); otherwise ``scheduler``
            (Dask address) or ``workers`` local processes (``0``: this process).
    """
    unknown = sorted(set(running) - {"workers", "scheduler", "allow_mixed"})
    if unknown:
        raise TypeError(f"grid_search() got unknown keyword(s) {', '.join(map(repr, unknown))}; besides its "
                        "parameters it takes workers, scheduler and allow_mixed")
    workers, scheduler = running.get("workers"), running.get("scheduler")
    allow_mixed = bool(running.get("allow_mixed", False))
    from ..sfm.paper_families import BARE_ROOM, PAPER_FAMILIES

    paper = tuple(f.name for f in PAPER_FAMILIES)
    if layout not in paper:
        raise ValueError(f"layout must be one of {paper}, got {layout!r}")
    m = {"layout": layout, "w": list(w) if not isinstance(w, str) else w, "v_d": v_d, "n": n_agents,
         "seeds": list(seeds) if not isinstance(seeds, (int, str)) else seeds, "seed_base": seed_base,
         "time_limit": time_limit, "options": dict(options or {})}
    if layout != BARE_ROOM.name:
        m["d"] = list(d) if not isinstance(d, str) else d
    else:
        m["none_w"] = m["w"]
    if dt is not None:
        m["dt"] = dt
    tasks = SweepSpec([grid_from_mapping(m)]).tasks()
    ex = executor if executor is not None else make_executor(workers, scheduler)
    tmp = None
    if store is None:
        tmp = tempfile.TemporaryDirectory(prefix="evacgym-grid-")
        store = os.path.join(tmp.name, "grid.sqlite")
    own = not isinstance(store, ResultStore)
    st = ResultStore(store, allow_mixed=allow_mixed) if own else store
    try:
        run_sweep(tasks, st, ex, progress=progress, desc=f"grid search {layout}")
        keys = {t.key for t in tasks}
        rows = [r for r in st.rows() if r["key"] in keys]
    finally:
        if own:
            st.close()
        if tmp is not None:
            tmp.cleanup()
    table = aggregate(rows)
    best, contenders = best_point(table)
    t0 = tasks[0]
    if best is None:
        return GridSearchResult(layout, t0.v_d, t0.n_agents, t0.dt, None, None, None, None, None, 0, [], table)
    ci = best["J_ci"]
    return GridSearchResult(
        layout=layout, v_d=t0.v_d, n_agents=t0.n_agents, dt=t0.dt, best_d=best["d"], best_w=best["w"],
        best_J=best["J"], ci_low=None if ci is None else best["J"] - ci, ci_high=None if ci is None else best["J"] + ci,
        n_seeds=best["J_n"], contenders=contenders, table=table,
    )
