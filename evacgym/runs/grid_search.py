"""Grid search over vestibule designs ``(d, w)`` by highest mean flow, through the sweep machinery.

:func:`grid_search` runs every ``(d, w)`` of a grid over ``seeds`` initial conditions (on local
processes or Dask, resuming from a store) and returns a
:class:`~evacgym.agents.grid_search.GridSearchResult` (chosen by
:func:`~evacgym.agents.grid_search.best_point`; see there for the caveats).
"""

from __future__ import annotations

import os
import tempfile
from typing import Any, Iterable, Mapping, Sequence

from ..agents.grid_search import GridSearchResult, best_point
from .executors import make_executor
from .stats import aggregate
from .store import ResultStore
from .sweep import SweepSpec, grid_from_mapping, run_sweep

__all__ = ["grid_search", "GridSearchResult", "best_point"]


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
    workers: int | None = None,
    scheduler: str | None = None,
    allow_mixed: bool = False,
    progress: bool = False,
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
    if layout not in ("none", "one-door", "two-door"):
        raise ValueError(f"layout must be one of ('none', 'one-door', 'two-door'), got {layout!r}")
    m = {"layout": layout, "w": list(w) if not isinstance(w, str) else w, "v_d": v_d, "n": n_agents,
         "seeds": list(seeds) if not isinstance(seeds, (int, str)) else seeds, "seed_base": seed_base,
         "time_limit": time_limit, "options": dict(options or {})}
    if layout != "none":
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
