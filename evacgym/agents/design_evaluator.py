"""Evaluate vestibule designs on an executor, with a cache and an optional result store.

:class:`DesignEvaluator` is the *evaluator* of the design searchers (:mod:`evacgym.agents.searchers`):
the simulations of a batch (the designs' runs and the no-vestibule reference runs of their seeds) run
as :class:`~evacgym.runs.sweep.Task` s on an executor of :mod:`evacgym.runs.executors`
(this process, local processes or Dask), are cached by task key (optionally in a
:class:`~evacgym.runs.store.ResultStore`, so a study resumes), and are turned into exactly the
reward of :class:`~evacgym.envs.design.VestibuleDesignEnv` by
:func:`evacgym.agents.design_problem.evaluation_from_rows` (tested equal).

*Simulations spent* by a searcher: ``k`` per evaluation, counted whether or not the run was already
in the cache (a cache only saves wall time); :attr:`DesignEvaluator.runs_executed` counts the runs
actually simulated by this evaluator.
"""

from __future__ import annotations

from typing import Any, Sequence

from .design_problem import DesignProblem, Evaluation, evaluation_from_rows
from ..runs.executors import SerialExecutor, TaskFailure
from ..runs.store import ResultStore
from ..runs.sweep import Task

__all__ = ["DesignEvaluator"]


class DesignEvaluator:
    """Evaluate designs of a :class:`DesignProblem` with the env's reward, on an executor, with a cache.

    Args:
        problem: the problem.
        executor: any object with the executor interface of :mod:`evacgym.runs.executors`
            (``run(tasks) -> iterator of (task, row | TaskFailure)``; default: this process).
        store: optional :class:`~evacgym.runs.store.ResultStore` or path: rows already there are
            reused and new rows are written (a study resumes).
    """

    def __init__(self, problem: DesignProblem, executor: Any = None, store: Any = None) -> None:
        self.problem = problem
        self.executor = executor if executor is not None else SerialExecutor()
        self._own_store = store is not None and not isinstance(store, ResultStore)
        self.store = ResultStore(store) if self._own_store else store
        self._rows: dict[str, dict] = {}
        if self.store is not None:
            for r in self.store.rows():
                self._rows[r["key"]] = r
        #: simulations actually run by this evaluator (cache misses), and reference runs used.
        self.runs_executed = 0
        self.reference_seeds: set[int] = set()
        opts = {} if problem.evac_fraction == 0.9 else {"evac_fraction": problem.evac_fraction}
        self._options = tuple(sorted(opts.items()))

    def close(self) -> None:
        if self._own_store and self.store is not None:
            self.store.close()
            self.store = None

    def __enter__(self) -> "DesignEvaluator":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # -- tasks
    def task(self, layout: str, d: float | None, w: float, seed: int) -> Task:
        """The sweep task of one run of this problem (``layout="none"``: the reference room)."""
        p = self.problem
        return Task(layout=layout, d=None if d is None else float(d), w=float(w), v_d=float(p.v_d),
                    n_agents=int(p.n_agents), seed=int(seed), dt=float(p.dt), time_limit=float(p.time_limit),
                    options=self._options)

    def _reference_task(self, seed: int) -> Task:
        return self.task("none", None, 4.0, seed)  # the exit door, DS = 4 D

    def _run(self, tasks: Sequence[Task]) -> None:
        uniq: dict[str, Any] = {}
        for t in tasks:
            if t.key not in self._rows:
                uniq.setdefault(t.key, t)
        todo = list(uniq.values())
        if not todo:
            return
        if self.store is not None:
            self.store.check_tasks(todo)
        todo.sort(key=lambda t: (t.layout == "none", -(t.w or 0.0)))  # narrow doors (slow) last is fine
        for task, outcome in self.executor.run(todo):
            if isinstance(outcome, TaskFailure):
                raise RuntimeError(f"simulation {task.label()} failed after {outcome.attempts} attempt(s): "
                                   f"{outcome.error}")
            self._rows[task.key] = outcome
            self.runs_executed += 1
            if self.store is not None:
                self.store.put(outcome)

    def row(self, layout: str, d: float | None, w: float, seed: int) -> dict:
        """The row of one run (simulated now unless cached)."""
        t = self.task(layout, d, w, seed)
        self._run([t])
        return self._rows[t.key]

    def evaluate_many(self, requests: Sequence[tuple[float, float, Sequence[int]]]) -> list[Evaluation]:
        """Evaluate ``(d, w, seeds)`` requests; all their simulations run as one executor batch."""
        p = self.problem
        tasks = []
        for d, w, seeds in requests:
            if not seeds:
                raise ValueError("seeds must be a non-empty sequence of integers >= 0")
            tasks += [self.task(p.layout, d, w, s) for s in seeds]
            tasks += [self._reference_task(s) for s in seeds]
        self._run(tasks)
        return [self._evaluation(float(d), float(w), [int(s) for s in seeds]) for d, w, seeds in requests]

    def evaluate(self, d: float, w: float, seeds: Sequence[int]) -> Evaluation:
        """One design on ``seeds`` (see :meth:`evaluate_many`)."""
        return self.evaluate_many([(d, w, seeds)])[0]

    def _evaluation(self, d: float, w: float, seeds: list[int]) -> Evaluation:
        p = self.problem
        rows = [self._rows[self.task(p.layout, d, w, s).key] for s in seeds]
        refs = [self._rows[self._reference_task(s).key] for s in seeds]
        self.reference_seeds.update(seeds)
        return evaluation_from_rows(p, d, w, seeds, rows, refs)
