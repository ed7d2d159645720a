"""The design problem of ``evacgym/VestibuleDesign-v0``, its evaluations, and the evaluator that runs them.

* :class:`DesignProblem` — the env arguments that matter for a design's reward;
* :class:`Evaluation` — one design evaluated on some initial conditions (seeds);
* :func:`evaluation_from_rows` — the :class:`Evaluation` of a design from the simulation rows of
  its runs and of the no-vestibule reference runs of the same seeds, with exactly the env's reward
  (:func:`evacgym.envs.rewards.design_reward`).

* :class:`DesignEvaluator` — the evaluator of the design searchers: it runs the simulations of a
  batch (the designs' runs and the no-vestibule reference runs of their seeds) as
  :class:`~evacgym.runs.sweep.Task` s on an executor of :mod:`evacgym.runs.executors` (this
  process, local processes or Dask), cached by task key (:class:`~evacgym.runs.cache.CachedRuns`,
  optionally in a :class:`~evacgym.runs.store.ResultStore`, so a study resumes), and turns them
  into exactly the reward of :class:`~evacgym.envs.design.VestibuleDesignEnv` with
  :func:`evaluation_from_rows` (tested equal).

*Simulations spent* by a searcher: ``k`` per evaluation, counted whether or not the run was already
in the cache (a cache only saves wall time); :attr:`DesignEvaluator.runs_executed` counts the runs
actually simulated by this evaluator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Protocol, Sequence

import numpy as np

from ..envs.design import PAPER_D_GRID, PAPER_W_GRID, VestibuleDesignEnv, action_to_design, design_to_action
from ..envs.rewards import design_reward, effective_flow
from ..runs.cache import CachedRuns
from ..runs.sweep import Task

__all__ = ["DesignProblem", "Evaluation", "Evaluator", "evaluation_from_rows", "DesignEvaluator", "REEVAL_SEED_BASE",
           "Design"]

#: Fresh initial conditions for re-evaluating chosen designs start here (never used in a search).
REEVAL_SEED_BASE = 10_000_000

#: A design ``(d, w)`` in agent diameters.
Design = tuple[float, float]


@dataclass(frozen=True)
class DesignProblem:
    """What is searched: the arguments of ``VestibuleDesign-v0`` that matter for a design's reward.

    Defaults are the env's; ``n_agents``, ``dt`` and ``time_limit`` are what make a study cheap.
    ``k`` initial conditions per evaluation, drawn from ``range(seed_pool)``.

    ``resolution`` [agent diameters]: the design lattice. ``None`` (default) searches the continuous
    box; ``1.0`` rounds every proposed and recommended ``(d, w)`` to whole diameters, the paper's own
    design space (its grid is ``d ∈ {2,…,5}``, ``w ∈ {2,…,14}``). On a lattice that holds the grid,
    every evaluation a searcher asks for is a run of the reference grid on the same seeds, so a
    study with a stored reference grid simulates only the re-evaluations (a *tabular* benchmark);
    the searchers are still charged every simulation they ask for. Not an env argument.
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
    resolution: float | None = None

    def __post_init__(self) -> None:
        if self.resolution is not None:
            r = self.resolution
            if isinstance(r, bool) or not isinstance(r, (int, float)) or not (math.isfinite(r) and 0 < r <= 12):
                raise ValueError(f"resolution must be None or a number in (0, 12] agent diameters, got {r!r}")
            object.__setattr__(self, "resolution", float(r))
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

    def make_env(self, **extra: Any) -> VestibuleDesignEnv:
        """A :class:`~evacgym.envs.design.VestibuleDesignEnv` of this problem (``extra`` overrides)."""
        return VestibuleDesignEnv(**self.env_kwargs(**extra))

    @property
    def grid(self) -> list[Design]:
        """Every design of ``d_grid × w_grid`` (``d`` major)."""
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
        """``(d, w)`` clipped to the box and, with a ``resolution``, rounded to the lattice inside it."""
        out = []
        for v, (lo, hi) in ((d, self.d_bounds), (w, self.w_bounds)):
            v = float(np.clip(v, lo, hi))
            if self.resolution is not None:
                r = self.resolution
                v = r * round(v / r)
                if v < lo - 1e-9:
                    v += r
                if v > hi + 1e-9:
                    v -= r
                v = float(np.clip(round(v, 9), lo, hi))
            out.append(v)
        return (out[0], out[1])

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


class Evaluator(Protocol):
    """What the searchers' driver needs: any object evaluating ``(d, w, seeds)`` requests as one batch
    (e.g. :class:`DesignEvaluator`)."""

    problem: DesignProblem

    def evaluate_many(self, requests: Sequence[tuple[float, float, Sequence[int]]]) -> list[Evaluation]:
        ...


def _row_flow(row: Mapping[str, Any], time_limit: float) -> float:
    return effective_flow(row.get("flow"), bool(row.get("finished")), row.get("evacuated"), time_limit,
                          ok=row.get("status") == "ok")


def evaluation_from_rows(problem: DesignProblem, d: float, w: float, seeds: Sequence[int],
                         rows: Sequence[Mapping[str, Any]], refs: Sequence[Mapping[str, Any]]) -> Evaluation:
    """The :class:`Evaluation` of design ``(d, w)`` on ``seeds`` from simulation rows.

    Args:
        problem: the problem (weights, ``time_limit``).
        d, w: the design [agent diameters].
        seeds: its initial conditions, one per row.
        rows: the sweep rows (:func:`evacgym.runs.sweep.run_task`) of the design's runs, in the
            order of ``seeds``: ``status`` (``"ok"`` or an error), ``finished``, ``flow`` [agents/s],
            ``evacuated``, ``mean_overlap`` [m], ``t_e`` [s], ``mean_inner_density`` [agents/m²].
        refs: the rows of the no-vestibule reference runs of the same seeds.

    The reward is :func:`~evacgym.envs.rewards.design_reward` of the mean flow and overlap over the
    runs against the reference means, exactly the env's reward for the same runs; an unfinished run
    counts with ``evacuated / time_limit``, a run that raised a simulation error with flow 0 and the
    reference's overlap (counted in ``n_errors``). ``rewards`` holds each seed's reward alone.

    Raises:
        ValueError: lengths differ, or a reference run failed or the references evacuated nobody.
    """
    seeds = [int(s) for s in seeds]
    if not seeds or len(rows) != len(seeds) or len(refs) != len(seeds):
        raise ValueError(f"seeds, rows and refs must be non-empty and of the same length, got {len(seeds)}, "
                         f"{len(rows)} and {len(refs)}")
    p = problem
    ref_flows = [_row_flow(r, p.time_limit) for r in refs]
    ref_ov = [float(r.get("mean_overlap") or 0.0) for r in refs]
    if any(r.get("status") != "ok" for r in refs) or float(np.mean(ref_flows)) <= 0:
        raise ValueError(f"the no-vestibule reference evacuated nobody (or failed) within "
                         f"time_limit={p.time_limit:g} s for seeds {seeds}; raise time_limit")
    errors = [r.get("status") != "ok" for r in rows]
    flows = [_row_flow(r, p.time_limit) for r in rows]
    overlaps = [ref_ov[i] if errors[i] else float(rows[i].get("mean_overlap") or 0.0) for i in range(len(rows))]
    weights = {"flow_weight": p.flow_weight, "overlap_weight": p.overlap_weight}
    J, O = float(np.mean(flows)), float(np.mean(overlaps))
    J0, O0 = float(np.mean(ref_flows)), float(np.mean(ref_ov))
    ft, ot = design_reward(J, O, J0, O0, **weights)
    per_seed = [sum(design_reward(flows[i], overlaps[i], ref_flows[i], ref_ov[i], **weights))
                if ref_flows[i] > 0 else math.nan for i in range(len(rows))]
    return Evaluation(
        d=float(d), w=float(w), seeds=seeds, reward=float(ft + ot), flow=J, mean_overlap=O, flow_term=float(ft),
        overlap_term=float(ot), ref_flow=J0, ref_overlap=O0,
        finished=all(bool(r.get("finished")) for r in rows), n_errors=int(sum(errors)), flows=flows,
        overlaps=overlaps, rewards=[float(x) for x in per_seed],
        t_e=[r.get("t_e") for r in rows], densities=[r.get("mean_inner_density") for r in rows],
    )


# --------------------------------------------------------------------------------- evaluator
class DesignEvaluator:
    """Evaluate designs of a :class:`DesignProblem` with the env's reward, on an executor, with a cache.

    Args:
        problem: the problem.
        executor: any object with the executor interface of :mod:`evacgym.runs.executors`
            (``run(tasks) -> iterator of (task, row | TaskFailure)``; default: this process).
        store: optional :class:`~evacgym.runs.store.ResultStore` or path: rows already there are
            reused and new rows are written (a study resumes).
        runs: a :class:`~evacgym.runs.cache.CachedRuns` to share with other evaluators (then
            ``executor`` and ``store`` must be ``None``; closing this evaluator leaves it open).
    """

    def __init__(self, problem: DesignProblem, executor: Any = None, store: Any = None, *,
                 runs: CachedRuns | None = None) -> None:
        if runs is not None and (executor is not None or store is not None):
            raise ValueError("runs: pass either a shared CachedRuns or an executor and store, not both")
        self.problem = problem
        self._own_runs = runs is None
        self.runs = CachedRuns(executor, store) if runs is None else runs
        #: simulations actually run by this evaluator (cache misses), and reference runs used.
        self.runs_executed = 0
        self.reference_seeds: set[int] = set()
        opts = {} if problem.evac_fraction == 0.9 else {"evac_fraction": problem.evac_fraction}
        self._options = tuple(sorted(opts.items()))

    @property
    def executor(self) -> Any:
        return self.runs.executor

    @property
    def store(self) -> Any:
        return self.runs.store

    def close(self) -> None:
        if self._own_runs:
            self.runs.close()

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
        before = self.runs.executed
        # narrow doors (slow) last is fine; the sort is stable, so duplicates stay together
        self.runs.run(sorted(tasks, key=lambda t: (t.layout == "none", -(t.w or 0.0))))
        self.runs_executed += self.runs.executed - before

    def row(self, layout: str, d: float | None, w: float, seed: int) -> dict:
        """The row of one run (simulated now unless cached)."""
        t = self.task(layout, d, w, seed)
        self._run([t])
        return self.runs.rows[t.key]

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
        rows = [self.runs.rows[self.task(p.layout, d, w, s).key] for s in seeds]
        refs = [self.runs.rows[self._reference_task(s).key] for s in seeds]
        self.reference_seeds.update(seeds)
        return evaluation_from_rows(p, d, w, seeds, rows, refs)
