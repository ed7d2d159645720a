"""The driver of the design searchers: budgets in simulations, checkpoints, lockstep runs.

:func:`run_searches` runs ``(searcher, budget)`` jobs in lockstep on one *evaluator* (any object with
``evaluate_many``, :class:`~evacgym.agents.design_problem.Evaluator`; e.g.
:class:`evacgym.agents.design_problem.DesignEvaluator`), so all their simulations of a round go
out as one batch. Seeds: the initial conditions of each evaluation are drawn from
``range(seed_pool)`` with ``numpy.random.default_rng([searcher seed, 0xD5])``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Iterable, Sequence

import numpy as np

from .design_problem import Design, Evaluation, Evaluator
from .searcher_base import DesignSearcher

__all__ = ["SearchRun", "run_search", "run_searches"]


@dataclass
class SearchRun:
    """One searcher run: its evaluations in order, recommendations at budget checkpoints."""

    searcher: str
    seed: int
    budget: int
    spent: int = 0
    #: per evaluation: spent (cumulative simulations after it), d, w (or design: {parameter: value} for
    #: a family other than the paper's), reward, flow, overlap, seeds
    history: list[dict] = field(default_factory=list)
    #: checkpoint (simulations) -> recommended design (schema order; ``(d, w)`` for the paper)
    recommendations: dict[int, Design] = field(default_factory=dict)
    seeds_seen: set[int] = field(default_factory=set)
    info: dict = field(default_factory=dict)

    @property
    def design(self) -> Design:
        """The final recommendation."""
        return self.recommendations[max(self.recommendations)]

    def best_so_far(self, key: str = "reward") -> list[tuple[int, float]]:
        """``(spent, best value of key so far)`` after each evaluation (in-search, optimistic)."""
        out, best = [], -math.inf
        for h in self.history:
            best = max(best, h[key])
            out.append((h["spent"], best))
        return out

    def to_dict(self) -> dict:
        return {"searcher": self.searcher, "seed": self.seed, "budget": self.budget, "spent": self.spent,
                "history": self.history, "recommendations": {str(k): list(v) for k, v in self.recommendations.items()},
                "seeds_seen": sorted(self.seeds_seen), "info": self.info}


class _Driver:
    def __init__(self, searcher: DesignSearcher, budget: int, checkpoints: Iterable[int] | None) -> None:
        p = searcher.problem
        if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or budget < p.k:
            raise ValueError(f"budget must be an integer >= k = {p.k} simulations, got {budget!r}")
        self.s = searcher
        self.k = p.k
        cps = sorted({int(c) for c in (checkpoints or [])} | {int(budget)})
        if cps[0] < p.k:
            raise ValueError(f"checkpoints must be >= k = {p.k} simulations, got {cps[0]}")
        # An evaluation costs k simulations: checkpoints are rounded down to multiples of k.
        self.cps = sorted({(c // p.k) * p.k for c in cps if c <= budget})
        self.run = SearchRun(searcher.name, searcher.seed, int(budget), info=searcher.info())
        self._rng = np.random.default_rng([searcher.seed, 0xD5])
        self._common = None
        self.pool = p.seed_pool
        self.done = False

    def seeds(self) -> list[int]:
        if self.s.common_seeds:
            if self._common is None:
                self._common = [int(x) for x in self._rng.choice(self.pool, size=self.k, replace=False)]
            return list(self._common)
        return [int(x) for x in self._rng.choice(self.pool, size=self.k, replace=False)]

    def ask(self, parallel: int) -> list[tuple[float, float, list[int]]]:
        nxt = next((c for c in self.cps if c > self.run.spent), None)
        n = 0 if nxt is None else (nxt - self.run.spent) // self.k
        n = min(n, parallel)
        if n <= 0:
            self._finish()
            return []
        designs = self.s.ask(n)
        if not designs:
            self._finish()
            return []
        return [(*x, self.seeds()) for x in designs]

    def tell(self, requests, evaluations: list[Evaluation]) -> None:
        self.s.tell([tuple(r[:-1]) for r in requests], evaluations)
        p = self.s.problem
        for ev in evaluations:
            self.run.spent += ev.simulations
            self.run.seeds_seen.update(ev.seeds)
            self.run.history.append({"spent": self.run.spent, **p.design_fields(ev.design), "reward": ev.reward,
                                     "flow": ev.flow, "mean_overlap": ev.mean_overlap, "seeds": ev.seeds,
                                     "finished": ev.finished, "n_errors": ev.n_errors})
        if self.run.spent in self.cps and self.run.spent not in self.run.recommendations:
            self.run.recommendations[self.run.spent] = self.s.recommend()

    def _finish(self) -> None:
        if self.done:
            return
        self.done = True
        if self.run.history:
            # A searcher that ran out of proposals (a finished grid) keeps its choice for the
            # checkpoints it did not reach.
            rec = self.s.recommend()
            for c in self.cps:
                if c >= self.run.spent:
                    self.run.recommendations.setdefault(c, rec)
        self.s.close()


def run_searches(
    jobs: Sequence[tuple[DesignSearcher, int]],
    evaluator: Evaluator,
    *,
    checkpoints: Iterable[int] | None = None,
    parallel: int = 8,
    progress: Callable[[int, int], None] | None = None,
) -> list[SearchRun]:
    """Run ``(searcher, budget)`` jobs in lockstep: each round every unfinished searcher is asked for
    up to ``parallel`` designs and all their simulations go to the evaluator as one batch.

    A searcher stops when its budget (simulations) would be exceeded by one more evaluation or when it
    has nothing more to propose. Its recommendation is recorded at each checkpoint (simulations spent),
    never mixing evaluations past it (the driver does not let a batch straddle a checkpoint).
    """
    drivers = [_Driver(s, b, checkpoints) for s, b in jobs]
    total = sum(b for _, b in jobs)
    try:
        while True:
            batch = []
            for dr in drivers:
                if not dr.done:
                    req = dr.ask(parallel)
                    if req:
                        batch.append((dr, req))
            if not batch:
                break
            flat = [r for _, req in batch for r in req]
            evs = evaluator.evaluate_many(flat)
            i = 0
            for dr, req in batch:
                dr.tell(req, evs[i:i + len(req)])
                i += len(req)
            if progress is not None:
                progress(sum(d.run.spent for d in drivers), total)
    finally:
        for dr in drivers:
            if not dr.done:
                dr.s.close()
    return [dr.run for dr in drivers]


def run_search(searcher: DesignSearcher, evaluator: Evaluator, budget: int, *,
               checkpoints: Iterable[int] | None = None, parallel: int = 8) -> SearchRun:
    """Run one searcher for ``budget`` simulations (see :func:`run_searches`)."""
    return run_searches([(searcher, budget)], evaluator, checkpoints=checkpoints, parallel=parallel)[0]
