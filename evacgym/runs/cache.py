"""Sweep tasks run once each: rows cached by task key, optionally kept in a result store.

:class:`CachedRuns` is the simulation layer under the design evaluator
(:class:`evacgym.agents.design_problem.DesignEvaluator`) and the contextual study: a task already in
the cache (or the store) is not simulated again, so several evaluators can share one cache.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

from .executors import SerialExecutor, TaskFailure
from .store import ResultStore
from .sweep import Task

__all__ = ["CachedRuns"]


class CachedRuns:
    """Run sweep tasks on an executor, each once.

    Args:
        executor: any object with the executor interface of :mod:`evacgym.runs.executors`
            (``run(tasks) -> iterator of (task, row | TaskFailure)``; default: this process).
        store: optional :class:`~evacgym.runs.store.ResultStore` or path: rows already there are
            reused and new rows are written (a study resumes). A path is opened and closed here.
        on_batch: called with the number of tasks about to be simulated (e.g. a progress bar's total).
        on_row: called after each simulated row.
    """

    def __init__(self, executor: Any = None, store: Any = None, *, on_batch: Callable[[int], None] | None = None,
                 on_row: Callable[[dict], None] | None = None) -> None:
        self.executor = executor if executor is not None else SerialExecutor()
        self._own_store = store is not None and not isinstance(store, ResultStore)
        self.store = ResultStore(store) if self._own_store else store
        #: rows by task key (every row of the store, then every row simulated here).
        self.rows: dict[str, dict] = {r["key"]: r for r in self.store.rows()} if self.store is not None else {}
        #: simulations actually run here (cache misses).
        self.executed = 0
        self._on_batch, self._on_row = on_batch, on_row

    def close(self) -> None:
        """Close the store if it was opened here (from a path)."""
        if self._own_store and self.store is not None:
            self.store.close()
            self.store = None

    def run(self, tasks: Sequence[Task]) -> list[dict]:
        """The rows of ``tasks`` (in their order), simulating the ones not cached yet, in the order
        given, as one executor batch.

        Raises:
            RuntimeError: a simulation failed after the executor's retries.
        """
        todo: dict[str, Task] = {}
        for t in tasks:
            if t.key not in self.rows:
                todo.setdefault(t.key, t)
        if todo:
            ts = list(todo.values())
            if self.store is not None:
                self.store.check_tasks(ts)
            if self._on_batch is not None:
                self._on_batch(len(ts))
            for task, outcome in self.executor.run(ts):
                if isinstance(outcome, TaskFailure):
                    raise RuntimeError(f"simulation {task.label()} failed after {outcome.attempts} attempt(s): "
                                       f"{outcome.error}")
                self.rows[task.key] = outcome
                self.executed += 1
                if self.store is not None:
                    self.store.put(outcome)
                if self._on_row is not None:
                    self._on_row(outcome)
        return [self.rows[t.key] for t in tasks]
