"""The design problem of ``evacgym/VestibuleDesign-v1`` (or ``-v0``), its evaluations, and the evaluator that runs them.

* :class:`DesignProblem` — the env arguments that matter for a design's reward, for any registered
  scene family (a design is one value per schema parameter; the paper's ``(d, w)`` as before);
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

from ..envs.design import PAPER_OPTIMUM, DesignEnv, VestibuleDesignEnv, action_to_design, design_to_action
from ..envs.rewards import design_reward, effective_flow
from ..runs.cache import CachedRuns
from ..runs.sweep import Task

__all__ = ["DesignProblem", "Evaluation", "Evaluator", "evaluation_from_rows", "DesignEvaluator", "REEVAL_SEED_BASE",
           "Design"]

#: Fresh initial conditions for re-evaluating chosen designs start here (never used in a search).
from .._seeds import REEVAL_SEED_BASE  # noqa: E402  (one place for seeds)

#: A design: one value per parameter of the problem's family, in schema order (``(d, w)`` in agent
#: diameters for the paper's vestibules).
Design = tuple[float, ...]

_UNSET = "auto"


def _pair(name: str, value) -> tuple[float, float]:
    if not isinstance(value, (tuple, list, np.ndarray)) or len(value) != 2:
        raise ValueError(f"{name} must be a (low, high) pair, got {value!r}")
    try:
        lo, hi = float(value[0]), float(value[1])
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair of numbers, got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi < lo:
        raise ValueError(f"{name} must be finite with low <= high, got {value!r}")
    return lo, hi


def _values(name: str, value) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a sequence of numbers, got {value!r}") from None
    if not out:
        raise ValueError(f"{name} must not be empty")
    return out


@dataclass(frozen=True)
class DesignProblem:
    """What is searched: a design env's arguments that matter for a design's reward.

    ``family`` (or ``layout``, its old name; default ``"one-door"``) is any registered scene family
    (:mod:`evacgym.sfm.families`); a design is one value per family parameter in schema order
    (:data:`Design`). The paper's vestibules (``"one-door"``, ``"two-door"``) run on
    ``VestibuleDesignEnv`` with ``d_bounds``/``w_bounds``/``d_grid``/``w_grid`` as always; every other
    family on ``Design-v0`` with ``bounds``/``lattice`` per parameter (defaults: the schema's box and
    the product of the parameters' lattices, the paper's 4 × 13 for its vestibules).

    Defaults are the env's; ``n_agents``, ``dt`` and ``time_limit`` are what make a study cheap.
    ``k`` initial conditions per evaluation, drawn from ``range(seed_pool)``.

    ``reference``: ``"paired"`` scores a design against the family's reference scene (the bare room)
    on the same seeds, ``None`` scores the raw flow and overlap (``Design-v0``'s ``reference=None``);
    default: paired when the family has a reference scene.

    ``resolution`` [the parameters' units, agent diameters for the paper]: the design lattice.
    ``None`` (default) searches the continuous box; ``1.0`` rounds every proposed and recommended
    value of a parameter with a lattice step to whole units, the paper's own design space (its grid
    is ``d ∈ {2,…,5}``, ``w ∈ {2,…,14}``); parameters without a step stay continuous. On a lattice that
    holds the grid, every evaluation a searcher asks for is a run of the reference grid on the same
    seeds, so a study with a stored reference grid simulates only the re-evaluations (a *tabular*
    benchmark); the searchers are still charged every simulation they ask for. Not an env argument.

    ``reading``: the reading of the paper's unstated choices every run uses (a name of
    :data:`evacgym.sfm.readings.READINGS` or a reading JSON path; ``None``: the engine's options, as
    ``VestibuleDesign-v0`` and ``Design-v0`` run by default). ``evacgym compare`` passes
    :func:`evacgym.sfm.readings.task_reading` of the family: the paper's reading on its layouts.
    """

    layout: str | None = None
    d_bounds: tuple[float, float] | None = None
    w_bounds: tuple[float, float] | None = None
    d_grid: tuple[float, ...] | None = None
    w_grid: tuple[float, ...] | None = None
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
    family: str | None = None
    bounds: Mapping[str, Sequence[float]] | None = field(default=None, hash=False)
    lattice: Mapping[str, Sequence[float]] | None = field(default=None, hash=False)
    reference: str | None = _UNSET
    reading: str | None = None

    def __post_init__(self) -> None:
        from ..sfm import get_family
        from ..sfm.paper_families import ONE_DOOR

        set_ = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731 - frozen
        if self.family is not None and self.layout is not None and self.family != self.layout:
            raise ValueError(f"family and layout name the same thing; got family={self.family!r}, "
                             f"layout={self.layout!r}")
        try:
            fam = get_family(self.family or self.layout or ONE_DOOR.name)
        except ValueError as exc:
            raise ValueError(f"family: {exc}") from None
        if not fam.params:
            raise ValueError(f"family {fam.name!r} has no design parameters")
        set_("family", fam.name)
        set_("layout", fam.name)
        if self.resolution is not None:
            r = self.resolution
            if isinstance(r, bool) or not isinstance(r, (int, float)) or not (math.isfinite(r) and 0 < r <= 12):
                raise ValueError(f"resolution must be None or a number in (0, 12] agent diameters, got {r!r}")
            set_("resolution", float(r))
        names = fam.param_names
        for what, given in (("bounds", self.bounds), ("lattice", self.lattice)):
            unknown = set(given or {}) - set(names)
            if unknown:
                raise ValueError(f"{what}: family {fam.name!r} has no parameter(s) {sorted(unknown)}; "
                                 f"its parameters are {names}")
        bounds = {p.name: (float(p.low), float(p.high)) for p in fam.params}
        bounds.update({n: _pair(f"bounds[{n!r}]", v) for n, v in dict(self.bounds or {}).items()})
        lattice = {p.name: tuple(float(v) for v in p.lattice()) for p in fam.params}
        lattice.update({n: _values(f"lattice[{n!r}]", v) for n, v in dict(self.lattice or {}).items()})
        for n in ("d", "w"):
            b, g = getattr(self, f"{n}_bounds"), getattr(self, f"{n}_grid")
            if (b is not None or g is not None) and n not in names:
                raise ValueError(f"{n}_bounds/{n}_grid: family {fam.name!r} has no parameter {n!r}; "
                                 f"its parameters are {names}")
            if b is not None:
                bounds[n] = _pair(f"{n}_bounds", b)
            if g is not None:
                lattice[n] = _values(f"{n}_grid", g)
            set_(f"{n}_bounds", bounds.get(n))
            set_(f"{n}_grid", lattice.get(n))
        set_("bounds", bounds)
        set_("lattice", lattice)
        ref = ("paired" if fam.reference is not None else None) if self.reference == _UNSET else self.reference
        if ref not in ("paired", None):
            raise ValueError(f"reference must be 'paired' or None, got {self.reference!r}")
        set_("reference", ref)
        if self.seed_pool is None or isinstance(self.seed_pool, bool) or not isinstance(self.seed_pool, int) \
                or not 1 <= self.seed_pool < REEVAL_SEED_BASE:
            raise ValueError(f"seed_pool must be an integer in [1, {REEVAL_SEED_BASE - 1}], got {self.seed_pool!r}")
        env = self.make_env()  # the env validates every argument (ValueError naming it)
        set_("dt", float(env.dt))
        env.close()
        for n in names:
            lo, hi = bounds[n]
            for v in lattice[n]:
                if not lo <= v <= hi:
                    what = f"{n}_grid" if n in ("d", "w") and self.paper else f"lattice[{n!r}]"
                    where = f"{n}_bounds" if n in ("d", "w") and self.paper else f"bounds[{n!r}]"
                    raise ValueError(f"{what} value {v:g} is outside {where} {(lo, hi)}")

    # -- the design space
    @property
    def paper(self) -> bool:
        """Whether this is the paper's task, run on ``VestibuleDesignEnv`` (its vestibules, paired)."""
        return self.family in PAPER_OPTIMUM and self.names == ("d", "w") and self.reference == "paired"

    @property
    def scene_family(self):
        """The :class:`~evacgym.sfm.families.SceneFamily` of this problem."""
        from ..sfm import get_family

        return get_family(self.family)

    @property
    def names(self) -> tuple[str, ...]:
        """The design parameters, in schema order."""
        return tuple(self.bounds)

    @property
    def dim(self) -> int:
        return len(self.bounds)

    @property
    def lattices(self) -> tuple[tuple[float, ...], ...]:
        """Each parameter's lattice values, in schema order."""
        return tuple(self.lattice[n] for n in self.names)

    def env_kwargs(self, **extra: Any) -> dict:
        """Keyword arguments of ``gymnasium.make("evacgym/VestibuleDesign-v0", ...)`` for the paper's
        task, of ``"evacgym/Design-v0"`` for any other family (:attr:`paper`)."""
        common = dict(v_d=self.v_d, n_agents=self.n_agents, k=self.k, seed_pool=self.seed_pool,
                      dt=self.dt, time_limit=self.time_limit, evac_fraction=self.evac_fraction,
                      flow_weight=self.flow_weight, overlap_weight=self.overlap_weight, reading=self.reading)
        if self.paper:
            kw = dict(layout=self.layout, d_bounds=self.d_bounds, w_bounds=self.w_bounds, d_grid=self.d_grid,
                      w_grid=self.w_grid, **common)
        else:
            kw = dict(family=self.family, bounds=dict(self.bounds), lattice=dict(self.lattice),
                      reference=self.reference, **common)
        kw.update(extra)
        return kw

    def make_env(self, **extra: Any) -> DesignEnv:
        """The design env of this problem (``extra`` overrides): a
        :class:`~evacgym.envs.design.VestibuleDesignEnv` for the paper's task, else a
        :class:`~evacgym.envs.design.DesignEnv`."""
        cls = VestibuleDesignEnv if self.paper else DesignEnv
        return cls(**self.env_kwargs(**extra))

    @property
    def grid(self) -> list[Design]:
        """Every design of the product of the lattices (first parameter major: ``d`` for the paper)."""
        out: list[tuple[float, ...]] = [()]
        for vals in self.lattices:
            out = [x + (v,) for x in out for v in vals]
        return out

    @property
    def grid_budget(self) -> int:
        """Simulations of the full grid: ``len(grid) · k`` (``len(d_grid) · len(w_grid) · k``)."""
        return int(np.prod([len(v) for v in self.lattices])) * self.k

    def as_design(self, *values: Any) -> Design:
        """A design as a tuple in schema order from ``P`` numbers, one sequence of them or a dict by
        parameter name (``ValueError`` naming what is wrong)."""
        if len(values) == 1 and isinstance(values[0], Mapping):
            given = dict(values[0])
            unknown = set(given) - set(self.names)
            missing = [n for n in self.names if n not in given]
            if unknown or missing:
                raise ValueError(f"design must give every parameter of {self.family!r} {self.names}; "
                                 f"unknown {sorted(unknown)}, missing {missing}")
            values = tuple(given[n] for n in self.names)
        elif len(values) == 1 and isinstance(values[0], (tuple, list, np.ndarray)):
            values = tuple(np.asarray(values[0], dtype=float).ravel())
        if len(values) != self.dim:
            raise ValueError(f"a design of {self.family!r} has {self.dim} values {self.names}, got {len(values)}")
        out = []
        for n, v in zip(self.names, values):
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)) \
                    or not math.isfinite(float(v)):
                raise ValueError(f"design value {n} must be a finite number, got {v!r}")
            out.append(float(v))
        return tuple(out)

    def values(self, *design: Any) -> dict[str, float]:
        """The design as ``{parameter: value}`` in schema order."""
        return dict(zip(self.names, self.as_design(*design)))

    def design_fields(self, design: Sequence[float]) -> dict:
        """How a design is written in rows and JSON: ``{"d": …, "w": …}`` for a ``(d, w)`` family (as
        always), else ``{"design": {parameter: value}}``."""
        if self.names == ("d", "w"):
            return {"d": float(design[0]), "w": float(design[1])}
        return {"design": dict(zip(self.names, (float(v) for v in design)))}

    def to_action(self, *design: Any) -> np.ndarray:
        """The normalised continuous action in ``[-1, 1]^P`` of a design (``float32``)."""
        x = self.as_design(*design)
        if self.paper:
            return design_to_action(x[0], x[1], self.d_bounds, self.w_bounds)
        return np.array([0.0 if hi == lo else 2.0 * (v - lo) / (hi - lo) - 1.0
                         for v, (lo, hi) in zip(x, self.bounds.values())], dtype=np.float32)

    def to_design(self, action) -> Design:
        """The design of a normalised action (clipped to ``[-1, 1]``; NaN or a wrong shape raises)."""
        if self.paper:
            return action_to_design(action, self.d_bounds, self.w_bounds)
        from ..envs import _checks

        a = _checks.vector_action(action, self.dim)
        return tuple(float(lo + 0.5 * (x + 1.0) * (hi - lo)) for x, (lo, hi) in zip(a, self.bounds.values()))

    def clip(self, *design: Any) -> Design:
        """The design clipped to the box and, with a ``resolution``, each parameter with a lattice
        step rounded to multiples of it inside the box (the paper's ``(d, w)``: both)."""
        x = self.as_design(*design)
        fam = self.scene_family
        out = []
        for n, v in zip(self.names, x):
            lo, hi = self.bounds[n]
            v = float(np.clip(v, lo, hi))
            if self.resolution is not None and fam.param(n).step is not None:
                r = self.resolution
                v = r * round(v / r)
                if v < lo - 1e-9:
                    v += r
                if v > hi + 1e-9:
                    v -= r
                v = float(np.clip(round(v, 9), lo, hi))
            out.append(v)
        return tuple(out)

    def to_dict(self) -> dict:
        """JSON-ready: the paper's task as it always was; any other family with its name, parameters,
        box, lattice and reference; ``reading`` when one is set (its name, or its fields for a file)."""
        common = dict(v_d=self.v_d, n_agents=self.n_agents, k=self.k, seed_pool=self.seed_pool, dt=self.dt,
                      time_limit=self.time_limit, evac_fraction=self.evac_fraction, flow_weight=self.flow_weight,
                      overlap_weight=self.overlap_weight, resolution=self.resolution)
        if self.reading is not None:  # the paper's task without a reading records what it always did
            from ..sfm.readings import READINGS, get_reading

            common["reading"] = self.reading if self.reading in READINGS else get_reading(self.reading).to_dict()
        if self.paper:
            return dict(layout=self.layout, d_bounds=list(self.d_bounds), w_bounds=list(self.w_bounds),
                        d_grid=list(self.d_grid), w_grid=list(self.w_grid), **common)
        return dict(layout=self.layout, family=self.family, params=list(self.names),
                    bounds={n: list(b) for n, b in self.bounds.items()},
                    lattice={n: list(v) for n, v in self.lattice.items()}, reference=self.reference, **common)


# --------------------------------------------------------------------------------- evaluation
@dataclass
class Evaluation:
    """One design evaluated on ``seeds``: the env's reward and the raw measurements.

    ``flow`` and ``mean_overlap`` are means over the runs (an unfinished run counts with
    ``evacuated / time_limit``, as in the env; a run that raised a simulation error counts with no
    flow and the reference's overlap, none without a reference, and is counted in ``n_errors``).
    ``rewards`` holds the reward of each seed alone (the env's reward with ``k = 1``), for confidence
    intervals. ``values``/``names``: the design in schema order; ``d`` and ``w`` are its values of those
    parameters (``None`` for a family without them); ``ref_flow``/``ref_overlap`` are ``None`` without
    a reference scene.
    """

    d: float | None
    w: float | None
    seeds: list[int]
    reward: float
    flow: float
    mean_overlap: float
    flow_term: float
    overlap_term: float
    ref_flow: float | None
    ref_overlap: float | None
    finished: bool
    n_errors: int
    flows: list[float]
    overlaps: list[float]
    rewards: list[float]
    t_e: list[float | None] = field(default_factory=list)
    densities: list[float | None] = field(default_factory=list)
    values: tuple[float, ...] = ()
    names: tuple[str, ...] = ()

    @property
    def simulations(self) -> int:
        return len(self.seeds)

    @property
    def design(self) -> Design:
        """The design in schema order (``(d, w)`` for the paper)."""
        return tuple(self.values) if self.values else (self.d, self.w)

    @property
    def design_values(self) -> dict[str, float]:
        return dict(zip(self.names, self.values)) if self.names else {"d": self.d, "w": self.w}

    def to_dict(self) -> dict:
        return dict(self.__dict__)


class Evaluator(Protocol):
    """What the searchers' driver needs: any object evaluating ``(*design, seeds)`` requests (``(d, w,
    seeds)`` for the paper) as one batch (e.g. :class:`DesignEvaluator`)."""

    problem: DesignProblem

    def evaluate_many(self, requests: Sequence[tuple]) -> list[Evaluation]:
        ...


def _row_flow(row: Mapping[str, Any], time_limit: float) -> float:
    return effective_flow(row.get("flow"), bool(row.get("finished")), row.get("evacuated"), time_limit,
                          ok=row.get("status") == "ok")


def _split_request(problem: DesignProblem, request: Sequence[Any]) -> tuple[Design, list[int]]:
    """``(*design, seeds)`` or ``(design, seeds)`` -> (the design tuple, the seeds)."""
    *head, seeds = request
    design = problem.as_design(*head)
    if isinstance(seeds, (str, bytes)) or not isinstance(seeds, (Sequence, np.ndarray)) or len(seeds) == 0:
        raise ValueError(f"seeds must be a non-empty sequence of integers >= 0, got {seeds!r}")
    return design, [int(s) for s in seeds]


def evaluation_from_rows(problem: DesignProblem, *args: Any) -> Evaluation:
    """The :class:`Evaluation` of a design on ``seeds`` from simulation rows:
    ``evaluation_from_rows(problem, *design, seeds, rows, refs)`` (``(problem, d, w, seeds, rows,
    refs)`` for the paper; the design may also be one tuple or dict).

    Args:
        problem: the problem (weights, ``time_limit``, reference).
        design: the design's values in schema order (``d, w`` in agent diameters for the paper).
        seeds: its initial conditions, one per row.
        rows: the sweep rows (:func:`evacgym.runs.sweep.run_task`) of the design's runs, in the
            order of ``seeds``: ``status`` (``"ok"`` or an error), ``finished``, ``flow`` [agents/s],
            ``evacuated``, ``mean_overlap`` [m], ``t_e`` [s], ``mean_inner_density`` [agents/m²].
        refs: the rows of the reference runs of the same seeds (the no-vestibule room for the
            paper); ``None`` for a problem without a reference (``reference=None``): the raw reward.

    The reward is :func:`~evacgym.envs.rewards.design_reward` of the mean flow and overlap over the
    runs against the reference means, exactly the env's reward for the same runs; an unfinished run
    counts with ``evacuated / time_limit``, a run that raised a simulation error with flow 0 and the
    reference's overlap (counted in ``n_errors``). ``rewards`` holds each seed's reward alone.

    Raises:
        ValueError: lengths differ, or a reference run failed or the references evacuated nobody.
    """
    if len(args) < 4:
        raise ValueError("evaluation_from_rows(problem, *design, seeds, rows, refs): too few arguments")
    *design, seeds, rows, refs = args
    x = problem.as_design(*design)
    seeds = [int(s) for s in seeds]
    paired = refs is not None
    if not seeds or len(rows) != len(seeds) or (paired and len(refs) != len(seeds)):
        raise ValueError(f"seeds, rows and refs must be non-empty and of the same length, got {len(seeds)}, "
                         f"{len(rows)} and {len(refs) if paired else None}")
    if not paired and problem.reference is not None:
        raise ValueError("refs: the problem scores against its reference scene (reference='paired'); give its rows")
    p = problem
    errors = [r.get("status") != "ok" for r in rows]
    flows = [_row_flow(r, p.time_limit) for r in rows]
    weights = {"flow_weight": p.flow_weight, "overlap_weight": p.overlap_weight}
    if paired:
        ref_flows = [_row_flow(r, p.time_limit) for r in refs]
        ref_ov = [float(r.get("mean_overlap") or 0.0) for r in refs]
        if any(r.get("status") != "ok" for r in refs) or float(np.mean(ref_flows)) <= 0:
            raise ValueError(f"the no-vestibule reference evacuated nobody (or failed) within "
                             f"time_limit={p.time_limit:g} s for seeds {seeds}; raise time_limit")
        overlaps = [ref_ov[i] if errors[i] else float(rows[i].get("mean_overlap") or 0.0) for i in range(len(rows))]
        J, O = float(np.mean(flows)), float(np.mean(overlaps))
        J0, O0 = float(np.mean(ref_flows)), float(np.mean(ref_ov))
        ft, ot = design_reward(J, O, J0, O0, **weights)
        per_seed = [sum(design_reward(flows[i], overlaps[i], ref_flows[i], ref_ov[i], **weights))
                    if ref_flows[i] > 0 else math.nan for i in range(len(rows))]
    else:  # the raw reward (Design-v0 with reference=None); a failed run counts with no overlap
        overlaps = [0.0 if errors[i] else float(rows[i].get("mean_overlap") or 0.0) for i in range(len(rows))]
        J, O = float(np.mean(flows)), float(np.mean(overlaps))
        J0 = O0 = None
        ft, ot = design_reward(J, O, None, None, **weights)
        per_seed = [sum(design_reward(flows[i], overlaps[i], None, None, **weights)) for i in range(len(rows))]
    vals = dict(zip(p.names, x))
    return Evaluation(
        d=vals.get("d"), w=vals.get("w"), seeds=seeds, reward=float(ft + ot), flow=J, mean_overlap=O, flow_term=float(ft),
        overlap_term=float(ot), ref_flow=J0, ref_overlap=O0,
        finished=all(bool(r.get("finished")) for r in rows), n_errors=int(sum(errors)), flows=flows,
        overlaps=overlaps, rewards=[float(x) for x in per_seed],
        t_e=[r.get("t_e") for r in rows], densities=[r.get("mean_inner_density") for r in rows],
        values=x, names=p.names,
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
        opts: dict[str, Any] = {} if problem.evac_fraction == 0.9 else {"evac_fraction": problem.evac_fraction}
        if problem.reading is not None:
            from ..runs.sweep import reading_option

            opts["reading"] = reading_option(problem.reading)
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
    def task(self, layout: str, d: float | None, w: float | None, seed: int,
             design: Mapping[str, float] | None = None) -> Task:
        """The sweep task of one run of this problem in scene family ``layout`` (``"none"``: the
        reference room); ``design``: the family's parameters other than ``d`` and ``w``."""
        p = self.problem
        return Task(layout=layout, d=None if d is None else float(d), w=None if w is None else float(w),
                    v_d=float(p.v_d), n_agents=int(p.n_agents), seed=int(seed), dt=float(p.dt),
                    time_limit=float(p.time_limit), options=self._options,
                    design=tuple(sorted((str(k), float(v)) for k, v in dict(design or {}).items())))

    def _scene_task(self, family: str, values: Mapping[str, float], seed: int) -> Task:
        vals = dict(values)
        d, w = vals.pop("d", None), vals.pop("w", None)
        return self.task(family, d, w, seed, vals)

    def design_task(self, design: Sequence[float], seed: int) -> Task:
        """The task of one run of a design (in schema order) of this problem's family."""
        p = self.problem
        return self._scene_task(p.family, dict(zip(p.names, design)), seed)

    def _reference_task(self, seed: int) -> Task:
        fam, values = self.problem.scene_family.reference  # the paper's: the exit door, DS = 4 D
        return self._scene_task(fam, values, seed)

    def _run(self, tasks: Sequence[Task]) -> None:
        before = self.runs.executed
        # the reference scene's runs last, narrow doors (slow) last is fine; the sort is stable, so
        # duplicates stay together
        fam = self.problem.family
        self.runs.run(sorted(tasks, key=lambda t: (t.layout != fam, -(t.w or 0.0))))
        self.runs_executed += self.runs.executed - before

    def row(self, layout: str, d: float | None, w: float | None, seed: int,
            design: Mapping[str, float] | None = None) -> dict:
        """The row of one run (simulated now unless cached)."""
        t = self.task(layout, d, w, seed, design)
        self._run([t])
        return self.runs.rows[t.key]

    def evaluate_many(self, requests: Sequence[tuple]) -> list[Evaluation]:
        """Evaluate ``(*design, seeds)`` requests (``(d, w, seeds)`` for the paper; the design may be
        one tuple or dict too); all their simulations run as one executor batch."""
        p = self.problem
        parsed = [_split_request(p, r) for r in requests]
        tasks = []
        for x, seeds in parsed:
            tasks += [self.design_task(x, s) for s in seeds]
            if p.reference is not None:
                tasks += [self._reference_task(s) for s in seeds]
        self._run(tasks)
        return [self._evaluation(x, seeds) for x, seeds in parsed]

    def evaluate(self, *design_and_seeds: Any) -> Evaluation:
        """One design on seeds: ``evaluate(d, w, seeds)``, ``evaluate(*design, seeds)`` or
        ``evaluate(design, seeds)`` (see :meth:`evaluate_many`)."""
        return self.evaluate_many([design_and_seeds])[0]

    def _evaluation(self, design: Design, seeds: list[int]) -> Evaluation:
        p = self.problem
        rows = [self.runs.rows[self.design_task(design, s).key] for s in seeds]
        refs = None
        if p.reference is not None:
            refs = [self.runs.rows[self._reference_task(s).key] for s in seeds]
            self.reference_seeds.update(seeds)
        return evaluation_from_rows(p, design, seeds, rows, refs)
