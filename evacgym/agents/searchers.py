"""Design searchers for ``evacgym/VestibuleDesign-v0``: one ask/tell interface, counted simulations.

A *design* is the vestibule geometry ``(d, w)`` in agent diameters inside the env's box
``d_bounds × w_bounds``. Every searcher has the same interface:

* ``ask(n) -> list[(d, w)]``: up to ``n`` designs to evaluate next (``[]``: the searcher has nothing
  more to propose, e.g. a finished grid);
* ``tell(designs, evaluations)``: their :class:`Evaluation` (the env's reward and raw measurements);
* ``recommend() -> (d, w)``: the design it would choose now.

Searchers think in generations (a grid, a CMA-ES population, a batch of TPE trials, a rollout of
``n_envs`` env steps for the SB3 agents): ``ask`` deals the current generation out in pieces of any
size and the searcher only updates when the whole generation is told, so how the driver splits
the work (budget checkpoints, parallel batches) never changes what a searcher does.

Searchers (:data:`SEARCHERS`):

========== ===================================================================================
``grid``    the paper's grid ``PAPER_D_GRID × PAPER_W_GRID`` (or an evenly spread sub-grid that
            fits the budget); every design on the *same* initial conditions (common random
            numbers, as in the paper); recommends the best mean reward. Not an anytime method:
            a smaller budget means a coarser grid (:func:`subgrid`).
``random``  uniform in the box; recommends the best evaluation seen.
``cma``     CMA-ES (``cma``) on the normalised box ``[-1, 1]²`` with bounds; recommends the
            distribution mean (``xfavorite``), which is less fooled by noise than the best sample.
``tpe``     Optuna's TPE (multivariate, constant liar for batches); recommends the best trial.
``ppo``,    Stable-Baselines3 agents trained on the env's observation, action space and reward
``sac``     (:mod:`evacgym.agents.sb3_design`); recommend the deterministic action.
========== ===================================================================================

Evaluations go through :class:`DesignEvaluator`: the simulations of a batch (the designs' runs and
the no-vestibule reference runs of their seeds) are run on an executor of
:mod:`evacgym.evaluation.executors` (this process, local processes or Dask), cached by task key
(optionally in a :class:`~evacgym.evaluation.store.ResultStore`, so a study resumes), and turned into
exactly the reward of :class:`~evacgym.envs.design.VestibuleDesignEnv` (tested equal).

*Simulations spent* by a searcher: ``k`` per evaluation (one run per initial condition), counted
whether or not the run was already in the cache (a cache only saves wall time). The paired
no-vestibule reference runs are a fixed overhead of at most ``seed_pool`` runs, reported apart.

Seeds: a run of a searcher with seed ``s`` draws the initial conditions of each evaluation from
``range(seed_pool)`` (as the env does) with ``numpy.random.default_rng([s, 0xD5])``; the searchers'
own randomness comes from ``s`` too, and their use of global RNGs (CMA-ES uses ``numpy.random``,
SB3 uses torch's and numpy's) is isolated per searcher (:func:`_private_rng`), so the same seed gives
the same design whether a searcher runs alone or in lockstep with others (:func:`run_searches`).

cma, optuna, torch and stable-baselines3 are imported inside the classes that need them.
"""

from __future__ import annotations

import contextlib
import math
import random
import sys
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from ..envs.design import PAPER_D_GRID, PAPER_W_GRID, action_to_design, design_to_action

__all__ = [
    "DesignProblem", "DesignEvaluator", "Evaluation", "DesignSearcher", "GridSearcher", "RandomSearcher",
    "CMAESSearcher", "TPESearcher", "SearchRun", "run_search", "run_searches", "make_searcher", "subgrid",
    "SEARCHERS", "REEVAL_SEED_BASE", "PersistentLocalExecutor", "make_search_executor",
]

#: Fresh initial conditions for re-evaluating chosen designs start here (never used in a search).
REEVAL_SEED_BASE = 10_000_000

Design = tuple[float, float]


# ------------------------------------------------------------------------------------ problem
@dataclass(frozen=True)
class DesignProblem:
    """What is searched: the arguments of ``VestibuleDesign-v0`` that matter for a design's reward.

    Defaults are the env's; ``n_agents``, ``dt`` and ``time_limit`` are what make a study cheap.
    ``k`` initial conditions per evaluation, drawn from ``range(seed_pool)``.
    """

    layout: str = "one-door"
    d_bounds: tuple[float, float] = (2.0, 5.0)
    w_bounds: tuple[float, float] = (2.0, 14.0)
    d_grid: tuple[float, ...] = PAPER_D_GRID
    w_grid: tuple[float, ...] = PAPER_W_GRID
    v_d: float = 6.0
    n_agents: int = 200
    k: int = 1
    seed_pool: int = 30
    dt: float | None = None
    time_limit: float = 120.0
    evac_fraction: float = 0.9
    flow_weight: float = 1.0
    overlap_weight: float = 0.5

    def __post_init__(self) -> None:
        for name in ("d_bounds", "w_bounds", "d_grid", "w_grid"):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))
        if self.seed_pool is None or isinstance(self.seed_pool, bool) or not isinstance(self.seed_pool, int) \
                or not 1 <= self.seed_pool < REEVAL_SEED_BASE:
            raise ValueError(f"seed_pool must be an integer in [1, {REEVAL_SEED_BASE - 1}], got {self.seed_pool!r}")
        env = self.make_env()  # the env validates every argument (ValueError naming it)
        object.__setattr__(self, "dt", float(env.dt))
        env.close()
        for d in self.d_grid:
            if not self.d_bounds[0] <= d <= self.d_bounds[1]:
                raise ValueError(f"d_grid value {d:g} is outside d_bounds {self.d_bounds}")
        for w in self.w_grid:
            if not self.w_bounds[0] <= w <= self.w_bounds[1]:
                raise ValueError(f"w_grid value {w:g} is outside w_bounds {self.w_bounds}")

    def env_kwargs(self, **extra: Any) -> dict:
        """Keyword arguments of ``gymnasium.make("evacgym/VestibuleDesign-v0", ...)`` for this problem."""
        kw = dict(layout=self.layout, d_bounds=self.d_bounds, w_bounds=self.w_bounds, d_grid=self.d_grid,
                  w_grid=self.w_grid, v_d=self.v_d, n_agents=self.n_agents, k=self.k, seed_pool=self.seed_pool,
                  dt=self.dt, time_limit=self.time_limit, evac_fraction=self.evac_fraction,
                  flow_weight=self.flow_weight, overlap_weight=self.overlap_weight)
        kw.update(extra)
        return kw

    def make_env(self, **extra: Any):
        from ..envs.design import VestibuleDesignEnv

        return VestibuleDesignEnv(**self.env_kwargs(**extra))

    @property
    def grid(self) -> list[Design]:
        return [(d, w) for d in self.d_grid for w in self.w_grid]

    @property
    def grid_budget(self) -> int:
        """Simulations of the full grid: ``len(d_grid) · len(w_grid) · k``."""
        return len(self.d_grid) * len(self.w_grid) * self.k

    def to_action(self, d: float, w: float) -> np.ndarray:
        return design_to_action(d, w, self.d_bounds, self.w_bounds)

    def to_design(self, action) -> Design:
        return action_to_design(action, self.d_bounds, self.w_bounds)

    def clip(self, d: float, w: float) -> Design:
        return (float(np.clip(d, *self.d_bounds)), float(np.clip(w, *self.w_bounds)))

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


# --------------------------------------------------------------------------------- evaluation
@dataclass
class Evaluation:
    """One design evaluated on ``seeds``: the env's reward and the raw measurements.

    ``flow`` and ``mean_overlap`` are means over the runs (an unfinished run counts with
    ``evacuated / time_limit``, as in the env; a run that raised a simulation error counts with no
    flow and the reference's overlap, and is counted in ``n_errors``). ``rewards`` holds the reward
    of each seed alone (the env's reward with ``k = 1``), for confidence intervals.
    """

    d: float
    w: float
    seeds: list[int]
    reward: float
    flow: float
    mean_overlap: float
    flow_term: float
    overlap_term: float
    ref_flow: float
    ref_overlap: float
    finished: bool
    n_errors: int
    flows: list[float]
    overlaps: list[float]
    rewards: list[float]
    t_e: list[float | None] = field(default_factory=list)
    densities: list[float | None] = field(default_factory=list)

    @property
    def simulations(self) -> int:
        return len(self.seeds)

    @property
    def design(self) -> Design:
        return (self.d, self.w)

    def to_dict(self) -> dict:
        return dict(self.__dict__)


class DesignEvaluator:
    """Evaluate designs of a :class:`DesignProblem` with the env's reward, on an executor, with a cache.

    Args:
        problem: the problem.
        executor: from :mod:`evacgym.evaluation.executors` (default: this process).
        store: optional :class:`~evacgym.evaluation.store.ResultStore` or path: rows already there are
            reused and new rows are written (a study resumes).
    """

    def __init__(self, problem: DesignProblem, executor: Any = None, store: Any = None) -> None:
        from ..evaluation.executors import SerialExecutor
        from ..evaluation.store import ResultStore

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
    def task(self, layout: str, d: float | None, w: float, seed: int):
        from ..evaluation.sweep import Task

        p = self.problem
        return Task(layout=layout, d=None if d is None else float(d), w=float(w), v_d=float(p.v_d),
                    n_agents=int(p.n_agents), seed=int(seed), dt=float(p.dt), time_limit=float(p.time_limit),
                    options=self._options)

    def _reference_task(self, seed: int):
        return self.task("none", None, 4.0, seed)  # the exit door, DS = 4 D

    def _run(self, tasks: Sequence[Any]) -> None:
        from ..evaluation.executors import TaskFailure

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
        t = self.task(layout, d, w, seed)
        self._run([t])
        return self._rows[t.key]

    # -- reward
    def _flow(self, row: Mapping[str, Any]) -> float:
        if row.get("status") != "ok":
            return 0.0
        if row.get("finished"):
            return float(row["flow"])
        return float(row.get("evacuated") or 0) / self.problem.time_limit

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
        return self.evaluate_many([(d, w, seeds)])[0]

    def _evaluation(self, d: float, w: float, seeds: list[int]) -> Evaluation:
        from ..envs.design import OVERLAP_FLOOR

        p = self.problem
        rows = [self._rows[self.task(p.layout, d, w, s).key] for s in seeds]
        refs = [self._rows[self._reference_task(s).key] for s in seeds]
        self.reference_seeds.update(seeds)
        ref_flows = [self._flow(r) for r in refs]
        ref_ov = [float(r.get("mean_overlap") or 0.0) for r in refs]
        if any(r.get("status") != "ok" for r in refs) or np.mean(ref_flows) <= 0:
            raise ValueError(f"the no-vestibule reference evacuated nobody (or failed) within "
                             f"time_limit={p.time_limit:g} s for seeds {seeds}; raise time_limit")
        errors = [r.get("status") != "ok" for r in rows]
        flows = [self._flow(r) for r in rows]
        overlaps = [ref_ov[i] if errors[i] else float(rows[i].get("mean_overlap") or 0.0) for i in range(len(rows))]

        def reward(fl, ov, rfl, rov):
            if p.flow_weight == 0 and p.overlap_weight == 0:
                return 0.0, 0.0
            ft = p.flow_weight * (fl / rfl - 1.0)
            ot = -p.overlap_weight * (ov / max(rov, OVERLAP_FLOOR) - 1.0)
            return ft, ot

        J, O = float(np.mean(flows)), float(np.mean(overlaps))
        J0, O0 = float(np.mean(ref_flows)), float(np.mean(ref_ov))
        ft, ot = reward(J, O, J0, O0)
        per_seed = [sum(reward(flows[i], overlaps[i], ref_flows[i], ref_ov[i])) if ref_flows[i] > 0 else math.nan
                    for i in range(len(rows))]
        return Evaluation(
            d=d, w=w, seeds=seeds, reward=float(ft + ot), flow=J, mean_overlap=O, flow_term=float(ft),
            overlap_term=float(ot), ref_flow=J0, ref_overlap=O0,
            finished=all(bool(r.get("finished")) for r in rows), n_errors=int(sum(errors)), flows=flows,
            overlaps=overlaps, rewards=[float(x) for x in per_seed],
            t_e=[r.get("t_e") for r in rows], densities=[r.get("mean_inner_density") for r in rows],
        )


class PersistentLocalExecutor:
    """Local worker processes (``spawn``) kept alive across :meth:`run` calls.

    Same ``run(tasks) -> iterator of (task, row | TaskFailure)`` contract as the executors of
    :mod:`evacgym.evaluation.executors` (rows depend only on the task). A search sends many small
    batches; :class:`~evacgym.evaluation.executors.LocalExecutor` starts fresh workers for each batch
    (seconds of interpreter and numba start-up), this one starts them once. A task whose worker dies
    is retried once on a fresh pool, then reported as a failure. Call :meth:`close` (or use ``with``).
    """

    def __init__(self, workers: int | None = None) -> None:
        import os

        if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
            raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
        self.workers = workers or os.cpu_count() or 1
        self._pool = None

    def _get(self):
        if self._pool is None:
            import concurrent.futures as cf
            import multiprocessing as mp

            self._pool = cf.ProcessPoolExecutor(max_workers=self.workers, mp_context=mp.get_context("spawn"))
        return self._pool

    def run(self, tasks):
        import concurrent.futures as cf
        from concurrent.futures.process import BrokenProcessPool

        from ..evaluation.executors import TaskFailure
        from ..evaluation.sweep import run_task

        todo, attempt = list(tasks), 0
        while todo:
            attempt += 1
            pool = self._get()
            futs = {pool.submit(run_task, t.to_dict()): t for t in todo}
            todo = []
            for f in cf.as_completed(futs):
                t = futs[f]
                try:
                    yield t, f.result()
                except BrokenProcessPool:
                    if attempt >= 2:
                        yield t, TaskFailure("worker process died (twice)", attempt)
                    else:
                        todo.append(t)
                except Exception as exc:  # noqa: BLE001 - reported as a failure
                    yield t, TaskFailure(f"{type(exc).__name__}: {exc}", attempt)
            if todo:
                self.close()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ----------------------------------------------------------------------------- global RNGs
class _RNGState:
    """Saved states of the global RNGs (python, numpy, torch when loaded) of one searcher."""

    def __init__(self, seed: int) -> None:
        r = random.Random(seed)
        self.py = r.getstate()
        ns = np.random.RandomState(seed % 2**32)
        self.np = ns.get_state()
        self.torch = None
        self.seed = seed


@contextlib.contextmanager
def _private_rng(state: _RNGState):
    """Run a searcher's code with its own global RNG states (and put the caller's back after)."""
    outer_py, outer_np = random.getstate(), np.random.get_state()
    torch = sys.modules.get("torch")
    outer_t = torch.get_rng_state() if torch is not None else None
    random.setstate(state.py)
    np.random.set_state(state.np)
    if torch is not None:
        if state.torch is None:
            g = torch.Generator().manual_seed(state.seed)
            state.torch = g.get_state()
        torch.set_rng_state(state.torch)
    try:
        yield
    finally:
        state.py, state.np = random.getstate(), np.random.get_state()
        random.setstate(outer_py)
        np.random.set_state(outer_np)
        torch = sys.modules.get("torch")
        if torch is not None:
            state.torch = torch.get_rng_state()
            if outer_t is not None:
                torch.set_rng_state(outer_t)


# ----------------------------------------------------------------------------------- searchers
class DesignSearcher:
    """Base class: deals generations out through ``ask``, updates when a generation is told.

    Subclasses implement :meth:`_generation` (the next list of designs, or ``[]`` when done),
    :meth:`_update` (the told generation) and optionally :meth:`recommend` (default: the best
    evaluation seen by reward).
    """

    name = "base"
    #: all evaluations use the same initial conditions (the grid's common random numbers)
    common_seeds = False
    #: a prefix of a longer run is the run of a smaller budget (False for the grid)
    anytime = True

    def __init__(self, problem: DesignProblem, seed: int = 0, batch: int = 4) -> None:
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or not 1 <= batch <= 4096:
            raise ValueError(f"batch must be an integer in [1, 4096], got {batch!r}")
        self.problem = problem
        self.seed = int(seed)
        self.batch = int(batch)
        self.history: list[Evaluation] = []
        self._queue: list[Design] = []
        self._gen: list[Design] = []
        self._told: dict[int, Evaluation] = {}
        self._dealt = 0
        self._pending: list[tuple[int, Design]] = []
        self._done = False
        self._rng_state = _RNGState(self.seed)

    # -- the interface
    def ask(self, n: int | None = None) -> list[Design]:
        """Up to ``n`` designs (default: the rest of the current generation); ``[]`` when done."""
        if n is not None and (isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0):
            raise ValueError(f"n must be an integer >= 0, got {n!r}")
        if n == 0:
            return []
        with _private_rng(self._rng_state):
            if not self._queue and not self._done:
                if self._gen and len(self._told) < len(self._gen):
                    raise RuntimeError(f"{self.name}: tell the outstanding designs before asking for more")
                if self._gen:
                    gen = [self._told[i] for i in range(len(self._gen))]
                    self._gen, self._told, self._dealt = [], {}, 0
                    self._update(gen)
                nxt = [self.problem.clip(float(d), float(w)) for d, w in self._generation()]
                if not nxt:
                    self._done = True
                self._gen, self._queue = list(nxt), list(nxt)
            k = len(self._queue) if n is None else min(int(n), len(self._queue))
            out, self._queue = self._queue[:k], self._queue[k:]
            self._pending += [(self._dealt + i, x) for i, x in enumerate(out)]
            self._dealt += k
            return out

    def tell(self, designs: Sequence[Design], evaluations: Sequence[Evaluation]) -> None:
        """Report the evaluations of designs returned by :meth:`ask` (in any grouping, in order)."""
        if len(designs) != len(evaluations):
            raise ValueError(f"designs and evaluations must have the same length, got {len(designs)} and "
                             f"{len(evaluations)}")
        pending = self._pending
        for (d, w), ev in zip(designs, evaluations):
            if not pending:
                raise ValueError(f"{self.name}: told design ({d:g}, {w:g}) that was not asked for")
            i, want = pending.pop(0)
            if abs(want[0] - d) > 1e-12 or abs(want[1] - w) > 1e-12:
                raise ValueError(f"{self.name}: told design ({d:g}, {w:g}) but ({want[0]:g}, {want[1]:g}) "
                                 "was asked for next")
            self._told[i] = ev
            self.history.append(ev)
        self._pending = pending

    def recommend(self) -> Design:
        """The design this searcher would choose now (default: best reward seen)."""
        if not self.history:
            raise RuntimeError(f"{self.name}: nothing evaluated yet")
        best = max(self.history, key=lambda e: e.reward)
        return best.design

    def close(self) -> None:
        """Release resources (threads of the SB3 searchers)."""

    # -- for subclasses
    def _generation(self) -> list[Design]:  # pragma: no cover - abstract
        raise NotImplementedError

    def _update(self, evaluations: list[Evaluation]) -> None:
        pass

    def info(self) -> dict:
        return {"name": self.name, "seed": self.seed, "batch": self.batch}


def _spread(n: int, length: int) -> list[int]:
    """``n`` indices spread evenly over ``range(length)`` (cell centres; ``n = 1`` -> the middle)."""
    return sorted({int(round((i + 0.5) * length / n - 0.5)) for i in range(n)})


def subgrid(d_grid: Sequence[float], w_grid: Sequence[float], n_designs: int) -> list[Design]:
    """An evenly spread sub-grid of ``d_grid × w_grid`` with at most ``n_designs`` points (as many as
    fit, aspect ratio close to the full grid's); the full grid when it fits."""
    nd, nw = len(d_grid), len(w_grid)
    if n_designs < 1:
        raise ValueError(f"n_designs must be >= 1, got {n_designs!r}")
    if n_designs >= nd * nw:
        return [(float(d), float(w)) for d in d_grid for w in w_grid]
    best = None
    for a in range(1, nd + 1):
        b = min(nw, n_designs // a)
        if b < 1:
            continue
        score = (a * b, -abs(math.log((a / b) / (nd / nw))))
        if best is None or score > best[0]:
            best = (score, a, b)
    _, a, b = best
    return [(float(d_grid[i]), float(w_grid[j])) for i in _spread(a, nd) for j in _spread(b, nw)]


class GridSearcher(DesignSearcher):
    """The paper's grid (or the sub-grid of ``n_designs`` points), all on the same seeds."""

    name = "grid"
    common_seeds = True
    anytime = False

    def __init__(self, problem: DesignProblem, seed: int = 0, batch: int = 4, n_designs: int | None = None) -> None:
        super().__init__(problem, seed, batch)
        n = len(problem.grid) if n_designs is None else int(n_designs)
        self.designs = subgrid(problem.d_grid, problem.w_grid, n)
        self._given = False

    def _generation(self) -> list[Design]:
        if self._given:
            return []
        self._given = True
        return list(self.designs)

    def recommend(self) -> Design:
        if not self.history:
            raise RuntimeError("grid: nothing evaluated yet")
        by: dict[Design, list[float]] = {}
        for e in self.history:
            by.setdefault(e.design, []).append(e.reward)
        return max(by, key=lambda x: (float(np.mean(by[x])), -self.designs.index(x) if x in self.designs else 0))

    def info(self) -> dict:
        return {**super().info(), "n_designs": len(self.designs)}


class RandomSearcher(DesignSearcher):
    """Uniform random designs in the box (``numpy.random.default_rng(seed)``)."""

    name = "random"

    def __init__(self, problem: DesignProblem, seed: int = 0, batch: int = 4) -> None:
        super().__init__(problem, seed, batch)
        self._rng = np.random.default_rng([self.seed, 0xA11])

    def _generation(self) -> list[Design]:
        a = self._rng.uniform(-1.0, 1.0, size=(self.batch, 2))
        return [self.problem.to_design(x) for x in a]


class CMAESSearcher(DesignSearcher):
    """CMA-ES (``cma``) on the normalised box with bound handling; maximises the reward.

    ``x0`` the box centre, ``sigma0`` 0.4 (of the half-width 1), population ``batch`` (default
    ``4 + ⌊3 ln 2⌋ = 6``). Recommends the distribution mean ``xfavorite``.
    """

    name = "cma"

    def __init__(self, problem: DesignProblem, seed: int = 0, batch: int = 6, sigma0: float = 0.4) -> None:
        super().__init__(problem, seed, batch)
        if batch < 2:
            raise ValueError(f"batch (the CMA-ES population) must be >= 2, got {batch!r}")
        if not 0 < sigma0 <= 2:
            raise ValueError(f"sigma0 must be in (0, 2], got {sigma0!r}")
        import cma

        with _private_rng(self._rng_state):
            self.es = cma.CMAEvolutionStrategy(
                [0.0, 0.0], sigma0,
                {"bounds": [-1.0, 1.0], "popsize": self.batch, "seed": self.seed + 1, "verbose": -9,
                 "verb_log": 0, "verb_disp": 0, "tolfun": 0, "tolx": 1e-9, "tolfunhist": 0,
                 "tolstagnation": 10**9})
        self._x: list[np.ndarray] = []

    def _generation(self) -> list[Design]:
        self._x = self.es.ask()
        return [self.problem.to_design(np.clip(x, -1, 1)) for x in self._x]

    def _update(self, evaluations: list[Evaluation]) -> None:
        self.es.tell(self._x, [-e.reward for e in evaluations])

    def recommend(self) -> Design:
        if not self.history:
            raise RuntimeError("cma: nothing evaluated yet")
        return self.problem.clip(*self.problem.to_design(np.clip(self.es.mean, -1, 1)))


class TPESearcher(DesignSearcher):
    """Optuna's TPE sampler (``seed``, multivariate, constant liar) on the normalised box.

    ``batch`` trials are asked at a time (parallel TPE); ``n_startup`` random trials first
    (default 8). Recommends the best trial.
    """

    name = "tpe"

    def __init__(self, problem: DesignProblem, seed: int = 0, batch: int = 4, n_startup: int = 8) -> None:
        super().__init__(problem, seed, batch)
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # multivariate / constant_liar are "experimental"
            sampler = optuna.samplers.TPESampler(seed=self.seed, n_startup_trials=int(n_startup), multivariate=True,
                                                 constant_liar=True)
        self.study = optuna.create_study(direction="maximize", sampler=sampler)
        self._dist = {"a0": optuna.distributions.FloatDistribution(-1.0, 1.0),
                      "a1": optuna.distributions.FloatDistribution(-1.0, 1.0)}
        self._trials: list[Any] = []

    def _generation(self) -> list[Design]:
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self._trials = [self.study.ask(self._dist) for _ in range(self.batch)]
        return [self.problem.to_design([t.params["a0"], t.params["a1"]]) for t in self._trials]

    def _update(self, evaluations: list[Evaluation]) -> None:
        for t, e in zip(self._trials, evaluations):
            self.study.tell(t, e.reward)

    def recommend(self) -> Design:
        return super().recommend()


def _sb3(name: str):
    from . import sb3_design

    return {"ppo": sb3_design.PPOSearcher, "sac": sb3_design.SACSearcher}[name]


#: searcher name -> factory ``(problem, seed, **kw) -> DesignSearcher``
SEARCHERS: dict[str, Callable[..., DesignSearcher]] = {
    "grid": GridSearcher,
    "random": RandomSearcher,
    "cma": CMAESSearcher,
    "tpe": TPESearcher,
    "ppo": lambda problem, seed=0, **kw: _sb3("ppo")(problem, seed, **kw),
    "sac": lambda problem, seed=0, **kw: _sb3("sac")(problem, seed, **kw),
}


def make_searcher(name: str, problem: DesignProblem, seed: int = 0, **kw: Any) -> DesignSearcher:
    """A searcher of :data:`SEARCHERS` by name."""
    if name not in SEARCHERS:
        raise ValueError(f"searcher must be one of {tuple(SEARCHERS)}, got {name!r}")
    return SEARCHERS[name](problem, seed, **kw)


# ------------------------------------------------------------------------------------ driver
@dataclass
class SearchRun:
    """One searcher run: its evaluations in order, recommendations at budget checkpoints."""

    searcher: str
    seed: int
    budget: int
    spent: int = 0
    #: per evaluation: spent (cumulative simulations after it), d, w, reward, flow, overlap, seeds
    history: list[dict] = field(default_factory=list)
    #: checkpoint (simulations) -> recommended (d, w)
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
        return [(d, w, self.seeds()) for d, w in designs]

    def tell(self, requests, evaluations: list[Evaluation]) -> None:
        self.s.tell([(d, w) for d, w, _ in requests], evaluations)
        for ev in evaluations:
            self.run.spent += ev.simulations
            self.run.seeds_seen.update(ev.seeds)
            self.run.history.append({"spent": self.run.spent, "d": ev.d, "w": ev.w, "reward": ev.reward,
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


def make_search_executor(workers: int | None = None, scheduler: str | None = None):
    """Executor for many small batches: ``workers=0`` this process; ``scheduler`` a Dask executor on one
    client kept for the whole study (``"local"``: a ``LocalCluster`` of ``workers`` processes); otherwise
    :class:`PersistentLocalExecutor`. Returns ``(executor, close)``."""
    from ..evaluation.executors import DaskExecutor, SerialExecutor

    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise ValueError(f"workers must be an integer >= 0, got {workers!r}")
    if scheduler:
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ValueError("scheduler: dask.distributed is not installed (pip install 'evacgym[dist]')") from exc
        import os

        if scheduler == "local":
            cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            client = Client(cluster)
        else:
            cluster = None
            try:
                client = Client(scheduler, timeout="30s")
            except (OSError, TimeoutError) as exc:
                raise ValueError(f"scheduler: cannot connect to {scheduler!r}: {exc}") from None

        def close():
            client.close()
            if cluster is not None:
                cluster.close()

        return DaskExecutor(client=client), close
    if workers == 0:
        return SerialExecutor(), lambda: None
    ex = PersistentLocalExecutor(workers)
    return ex, ex.close


def run_searches(
    jobs: Sequence[tuple[DesignSearcher, int]],
    evaluator: DesignEvaluator,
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


def run_search(searcher: DesignSearcher, evaluator: DesignEvaluator, budget: int, *,
               checkpoints: Iterable[int] | None = None, parallel: int = 8) -> SearchRun:
    """Run one searcher for ``budget`` simulations (see :func:`run_searches`)."""
    return run_searches([(searcher, budget)], evaluator, checkpoints=checkpoints, parallel=parallel)[0]
