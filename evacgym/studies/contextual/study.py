"""Contextual design benchmark: one policy trained once vs a search per crowd, at equal simulations.

The task: for a crowd (context) ``(v_d, N)`` drawn from a box, choose the vestibule ``(d, w)``
that maximises the flow ``J`` (``overlap_weight = 0``; the overlap of every chosen design is
reported too). Methods, all at the same total of ``S`` simulations (``--budget``):

* ``surrogate`` — :class:`evacgym.agents.contextual.SurrogatePolicy` fitted to ``log J`` of ``S``
  simulations at random (context, design, seed) points (a 4-D Latin hypercube of the training box,
  seeds ``TRAIN_SEED_BASE + i``), then ``act(context)`` with **no simulation at test time**;
* ``ppo`` — :class:`evacgym.agents.contextual.ContextualPPO`: SB3 PPO on the contextual
  ``VestibuleDesign-v0`` (contexts drawn per episode, raw reward ``J``) for ``S`` env steps
  (``k = 1``), then its deterministic action, no simulation at test time;
* ``grid`` / ``cma`` / ``tpe`` — a search *per test context* with ``S / n_test`` simulations each
  (the existing searchers on ``DesignProblem(v_d=..., n_agents=...)``, ``k = 1``, reward
  ``J / J0 − 1``, initial conditions from the reference seeds ``0 … reference_seeds − 1``, so their
  no-vestibule reference runs and the grid's runs come from the reference grid's cache).

Held-out test contexts: ``--test-contexts`` points of a maximin Latin hypercube of the context box from
``numpy.random.default_rng([seed, 0x7E57])`` (the training stream is ``[seed, 0x7A1]``; no test
context is a training context, asserted). Per test context, the reference is the coarse grid
``d ∈ {2, 3, 4, 5} × w ∈ {2, 4, …, 14}`` on ``--reference-seeds`` seeds; its optimum by mean ``J``
and every method's design are re-evaluated on ``--reeval-seeds`` fresh seeds
(``REEVAL_SEED_BASE + i``, asserted unseen by every method and the reference), paired by seed.

Per method: the relative regret ``(J*_c − J_c) / J*_c`` per test context (``J*_c`` the grid
optimum's fresh-seed mean flow), its mean over the test contexts with a bootstrap 95 % interval
(resampling test contexts, and fresh seeds within each context, paired; percentile interval), the
fraction of contexts within 5 %, the simulations spent in training and at test time.

Layout of the package: :mod:`~evacgym.studies.contextual.config` (:class:`Config`, every setting),
this module (:func:`run`, the computation, writing nothing but the results store),
:mod:`~evacgym.studies.contextual.report` (:func:`~evacgym.studies.contextual.report.write`, the
files) and :mod:`~evacgym.studies.contextual.cli` (the command).

Outputs (``--out``, each written atomically by the report after every method, so an interrupted
study leaves the methods done so far): ``contextual.json``, ``contextual.md``, ``contextual.png``;
every run is in ``OUT/runs.sqlite`` (a rerun resumes from it); the trained surrogate is in
``contextual.json`` (``methods.surrogate.policy``, :meth:`SurrogatePolicy.from_dict`).
"""

from __future__ import annotations

from dataclasses import dataclass

import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ..._seeds import TRAIN_SEED_BASE
from ...runs.cache import CachedRuns
from ...runs.sweep import Task
from ...sfm.paper_families import BARE_ROOM, ONE_DOOR
from .config import METHODS, N_LIMITS, VD_LIMITS, Config

__all__ = ["run", "Config", "contextual_study", "test_contexts", "training_points", "bootstrap_regret",
           "TRAIN_SEED_BASE", "COARSE_D", "COARSE_W", "METHODS", "VD_LIMITS", "N_LIMITS"]

COARSE_D = (2.0, 3.0, 4.0, 5.0)
COARSE_W = (2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0)


def __getattr__(name: str):
    if name in ("markdown", "plot"):  # moved to the report
        from . import report

        return getattr(report, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# ------------------------------------------------------------------------------------- the study
def run(config: Config, executor=None, *, store=None, progress: bool | None = None,
        on_update: Callable[[dict], None] | None = None) -> dict[str, Any]:
    """Run the study of ``config`` (see the module doc) and return its JSON-ready result (the dict
    of :func:`contextual_study` with ``config``: ``config.record()``).

    ``executor``: where the simulations run (default: ``config.workers`` / ``config.scheduler``, closed
    at the end). ``store``: a :class:`~evacgym.runs.store.ResultStore` or its path (default
    ``config.store`` or ``OUT/runs.sqlite``), the only file this writes. ``on_update(result)``: called
    with the result so far after the reference and after each method (the CLI writes the outputs
    there). ``progress``: bars and phase lines on stderr (default: not ``config.no_progress``).
    """
    from ...runs.executors import make_search_executor
    from ...runs.store import ResultStore

    progress = not config.no_progress if progress is None else bool(progress)
    record = config.record()
    if store is None:
        store = Path(config.store) if config.store else Path(config.out) / "runs.sqlite"

    def update(res: dict) -> None:
        if on_update is not None:
            on_update(dict(res, config=record))

    close_executor = None
    if executor is None:
        executor, close_executor = make_search_executor(config.workers, config.scheduler)
    try:
        if isinstance(store, (str, Path)):
            Path(store).parent.mkdir(parents=True, exist_ok=True)
            with ResultStore(store) as opened:
                res = _study_of(config, executor, opened, progress, update)
        else:
            res = _study_of(config, executor, store, progress, update)
    finally:
        if close_executor is not None:
            close_executor()
    return dict(res, config=record)


def _study_of(config: Config, executor, store, progress: bool, update) -> dict:
    from .config import BUILDING

    if config.layout == BUILDING:
        from .buildings import BuildingSettings, building_study

        settings = BuildingSettings(ranges=config.context_ranges, n_train=config.train_contexts,
                                    n_test=config.test_contexts, budget=config.budget, methods=config.method_list,
                                    reeval_seeds=config.reeval_seeds, seed_pool=config.seed_pool, v_d=config.v_d,
                                    dt=config.dt, time_limit=config.time_limit, seed=config.seed,
                                    bootstrap=config.bootstrap, batch=config.batch)
        return building_study(executor=executor, store=store, settings=settings, progress=progress,
                              on_update=update)
    return contextual_study(executor=executor, store=store, layout=config.layout, vd_range=config.vd_range_values,
                            n_range=config.n_range_values, n_test=config.test_contexts, budget=config.budget,
                            methods=config.method_list, reference_seeds=config.reference_seeds,
                            reeval_seeds=config.reeval_seeds, dt=config.dt, time_limit=config.time_limit,
                            seed=config.seed, bootstrap=config.bootstrap, ppo_envs=config.ppo_envs,
                            batch=config.batch, progress=progress, on_update=update)


# ------------------------------------------------------------------------------------ contexts
def _lhs(rng: np.random.Generator, n: int, dims: int) -> np.ndarray:
    """``n`` points of a Latin hypercube in ``[0, 1]^dims``."""
    u = (rng.random((n, dims)) + np.arange(n)[:, None]) / n
    for j in range(dims):
        u[:, j] = u[rng.permutation(n), j]
    return u


def test_contexts(n: int, vd_range, n_range, seed: int = 0) -> list[tuple[float, int]]:
    """The held-out test contexts ``(v_d, N)``: a maximin Latin hypercube (of 64 drawn from the stream
    ``[seed, 0x7E57]``, the one whose closest pair is farthest apart), sorted."""
    rng = np.random.default_rng([seed, 0x7E57])
    best, u = -1.0, None
    for _ in range(64):
        cand = _lhs(rng, n, 2)
        dist = np.sqrt(((cand[:, None, :] - cand[None, :, :]) ** 2).sum(-1)) + np.eye(n) * 9
        if dist.min() > best:
            best, u = float(dist.min()), cand
    out = [(round(float(vd_range[0] + a * (vd_range[1] - vd_range[0])), 2),
            int(round(n_range[0] + b * (n_range[1] - n_range[0])))) for a, b in u]
    return sorted(out)


def training_points(n: int, vd_range, n_range, d_bounds, w_bounds, seed: int = 0) -> list[tuple]:
    """The surrogate's training simulations ``(v_d, N, d, w, seed)``: a 4-D Latin hypercube
    (stream ``[seed, 0x7A1]``), seeds ``TRAIN_SEED_BASE + i``."""
    u = _lhs(np.random.default_rng([seed, 0x7A1]), n, 4)
    out = []
    for i, (a, b, c, e) in enumerate(u):
        out.append((round(float(vd_range[0] + a * (vd_range[1] - vd_range[0])), 3),
                    int(round(n_range[0] + b * (n_range[1] - n_range[0]))),
                    round(float(d_bounds[0] + c * (d_bounds[1] - d_bounds[0])), 4),
                    round(float(w_bounds[0] + e * (w_bounds[1] - w_bounds[0])), 4), TRAIN_SEED_BASE + i))
    return out


# ------------------------------------------------------------------------------------ statistics
def bootstrap_regret(method_flows, optimum_flows, reps: int = 2000, seed: int = 0) -> dict:
    """Mean relative regret over contexts and its bootstrap 95 % interval.

    ``method_flows[c][j]`` and ``optimum_flows[c][j]``: flows of context ``c`` on fresh seed ``j``
    (the same seeds for both). Each replicate resamples contexts, and fresh seeds within each
    context (the same seed indices for the method and the optimum)."""
    m = np.asarray(method_flows, dtype=float)
    o = np.asarray(optimum_flows, dtype=float)
    if m.shape != o.shape or m.ndim != 2 or m.size == 0:
        raise ValueError(f"method_flows and optimum_flows must be equal (contexts × seeds) arrays, got {m.shape} "
                         f"and {o.shape}")
    per = (o.mean(axis=1) - m.mean(axis=1)) / o.mean(axis=1)
    nc, nf = m.shape
    rng = np.random.default_rng([seed, 0xB007])
    ic = rng.integers(0, nc, size=(reps, nc))
    jf = rng.integers(0, nf, size=(reps, nc, nf))
    mb = m[ic[..., None], jf].mean(axis=2)
    ob = o[ic[..., None], jf].mean(axis=2)
    rb = ((ob - mb) / ob).mean(axis=1)
    lo, hi = np.percentile(rb, [2.5, 97.5])
    return {"mean": float(per.mean()), "ci": [float(lo), float(hi)], "per_context": [float(x) for x in per],
            "within_5pct": float(np.mean(per <= 0.05)), "reps": int(reps)}


# ------------------------------------------------------------------------------------ simulations
class _Sims(CachedRuns):
    """Runs of any context through one executor, cached by task key in one result store (shared by
    the per-context :class:`~evacgym.agents.design_problem.DesignEvaluator` s), with a progress bar."""

    def __init__(self, executor, store, *, layout: str, dt: float, time_limit: float, progress: bool) -> None:
        super().__init__(executor, store, on_batch=self._count_batch, on_row=self._advance)
        self.layout, self.dt, self.time_limit = layout, float(dt), float(time_limit)
        self.bar = None
        if progress:
            from tqdm.auto import tqdm

            self.bar = tqdm(desc="simulations", unit="sim", file=sys.stderr, dynamic_ncols=True)

    def _count_batch(self, n: int) -> None:
        if self.bar is not None:
            self.bar.total = (self.bar.total or 0) + n
            self.bar.refresh()

    def _advance(self, row: dict) -> None:
        if self.bar is not None:
            self.bar.update(1)

    def phase(self, name: str) -> None:
        if self.bar is not None:
            self.bar.set_description(name)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        super().close()

    def task(self, v_d: float, n: int, d: float | None, w: float, seed: int, layout: str | None = None):
        """The sweep task of one run at context ``(v_d, n)`` (the same task as the context's
        :meth:`DesignEvaluator.task <evacgym.agents.design_problem.DesignEvaluator.task>`)."""
        return Task(layout=layout or self.layout, d=None if d is None else float(d), w=float(w), v_d=float(v_d),
                    n_agents=int(n), seed=int(seed), dt=self.dt, time_limit=self.time_limit, options=())

    def reference_task(self, v_d: float, n: int, seed: int):
        return self.task(v_d, n, None, 4.0, seed, layout=BARE_ROOM.name)  # the exit door, DS = 4 D (as DesignEvaluator)


def _effective_flow(row: dict, time_limit: float) -> float:
    from ...envs.rewards import effective_flow

    return float(effective_flow(row.get("flow"), bool(row.get("finished")), row.get("evacuated"), time_limit,
                                ok=row.get("status") == "ok"))


# ------------------------------------------------------------------------------------ the study
@dataclass(frozen=True)
class StudySettings:
    """What :func:`contextual_study` studies (the CLI's :class:`~.config.Config` fills it): the
    family, the context box (``vd_range`` [m/s], ``n_range`` agents), ``n_test`` held-out contexts,
    the simulation ``budget`` per method, the ``methods``, the seeds of the reference and of the
    re-evaluation, the step ``dt`` [s] and ``time_limit`` [s], the study ``seed``, the bootstrap
    resamples, PPO's envs and the batch size."""

    layout: str = ONE_DOOR.name
    vd_range: tuple = (1.0, 6.0)
    n_range: tuple = (100, 600)
    n_test: int = 6
    budget: int = 240
    methods: Sequence[str] = METHODS
    reference_seeds: int = 3
    reeval_seeds: int = 5
    dt: float | None = None
    time_limit: float = 100.0
    seed: int = 0
    bootstrap: int = 2000
    ppo_envs: int = 4
    batch: int = 4


def contextual_study(*, executor, store, settings: StudySettings | None = None, progress: bool = True,
                     on_update=None, **options) -> dict:
    """Run the study (see the module doc); returns a JSON-ready dict. ``on_update(result)`` is called
    after the reference and after each method (the outputs are written there)."""
    if settings is None:
        settings = StudySettings(**options)
    elif options:
        raise ValueError(f"contextual_study(): give the settings in settings= or as keywords, not both "
                         f"(got {', '.join(sorted(options))})")
    layout, vd_range, n_range, n_test = settings.layout, settings.vd_range, settings.n_range, settings.n_test
    budget, methods, reference_seeds, reeval_seeds = (settings.budget, settings.methods, settings.reference_seeds,
                                                      settings.reeval_seeds)
    dt, time_limit, seed, bootstrap = settings.dt, settings.time_limit, settings.seed, settings.bootstrap
    ppo_envs, batch = settings.ppo_envs, settings.batch
    from ...agents.contextual import ContextualPPO, SurrogatePolicy
    from ...agents.design_problem import REEVAL_SEED_BASE, DesignEvaluator, DesignProblem
    from ...agents.searchers import make_searcher, run_searches
    from ...runs.stats import mean_ci

    t0 = time.perf_counter()
    base = DesignProblem(layout=layout, v_d=vd_range[0], n_agents=int(n_range[0]), k=1, seed_pool=reference_seeds,
                         dt=dt, time_limit=time_limit, flow_weight=1.0, overlap_weight=0.0, d_grid=COARSE_D,
                         w_grid=COARSE_W)
    sims = _Sims(executor, store, layout=layout, dt=base.dt, time_limit=time_limit, progress=progress)

    def problem_of(c):
        return DesignProblem(layout=layout, v_d=c[0], n_agents=c[1], k=1, seed_pool=reference_seeds, dt=base.dt,
                             time_limit=time_limit, flow_weight=1.0, overlap_weight=0.0, d_grid=COARSE_D,
                             w_grid=COARSE_W)

    contexts = test_contexts(n_test, vd_range, n_range, seed)
    train = training_points(budget, vd_range, n_range, base.d_bounds, base.w_bounds, seed)
    assert not {(round(v, 2), n) for v, n, *_ in train} & set(contexts), "a test context is a training context"
    per_ctx_budget = budget // n_test
    ref_seeds = list(range(reference_seeds))
    fresh = list(range(REEVAL_SEED_BASE, REEVAL_SEED_BASE + reeval_seeds))
    assert not set(fresh) & ({p[4] for p in train} | set(ref_seeds) | {TRAIN_SEED_BASE + i for i in range(budget)})
    evaluators = {c: DesignEvaluator(problem_of(c), runs=sims) for c in contexts}
    result: dict[str, Any] = {
        "task": {"layout": layout, "vd_range": list(vd_range), "n_range": list(n_range), "objective": "J (overlap_weight = 0)",
                 "dt": base.dt, "time_limit": time_limit, "d_bounds": list(base.d_bounds), "w_bounds": list(base.w_bounds)},
        "budget": budget, "per_context_budget": per_ctx_budget, "n_test": n_test, "seed": seed,
        "test_contexts": [list(c) for c in contexts], "reference_seeds": ref_seeds, "fresh_seeds": fresh,
        "coarse_grid": {"d": list(COARSE_D), "w": list(COARSE_W)}, "methods": {}, "method_order": list(methods)}

    # -- reference: the coarse grid per test context
    sims.phase("reference grid")
    if progress:
        print(f"reference: {len(COARSE_D) * len(COARSE_W)} designs x {reference_seeds} seeds x {n_test} contexts",
              file=sys.stderr, flush=True)
    grid = [(d, w) for d in COARSE_D for w in COARSE_W]
    allreq = [(c, d, w) for c in contexts for d, w in grid]
    tasks = [t for c, d, w in allreq for x in ref_seeds
             for t in (sims.task(c[0], c[1], d, w, x), sims.reference_task(c[0], c[1], x))]
    sims.run(tasks)
    reference = []
    for c in contexts:
        evs = evaluators[c].evaluate_many([(d, w, ref_seeds) for d, w in grid])
        best = max(evs, key=lambda e: (e.flow, -grid.index(e.design)))
        reference.append({"context": list(c), "optimum": [best.d, best.w], "J_in_sample": best.flow,
                          "table": [{"d": e.d, "w": e.w, "J": e.flow, "overlap": e.mean_overlap} for e in evs]})
    result["reference"] = reference

    reev_cache: dict[tuple, Any] = {}

    def reevaluate(pairs):
        """Fresh-seed evaluations of (context, design) pairs, one batch."""
        need = [(c, x) for c, x in pairs if (c, x) not in reev_cache]
        tasks = [t for c, (d, w) in need for s in fresh
                 for t in (sims.task(c[0], c[1], d, w, s), sims.reference_task(c[0], c[1], s))]
        sims.run(tasks)
        for c, x in need:
            reev_cache[(c, x)] = evaluators[c].evaluate_many([(x[0], x[1], fresh)])[0]
        return [reev_cache[p] for p in pairs]

    sims.phase("re-evaluation")
    opt = reevaluate([(c, tuple(r["optimum"])) for c, r in zip(contexts, reference)])
    for r, e in zip(reference, opt):
        r["fresh"] = {"J": e.flow, "J_ci": mean_ci(e.flows)["ci"], "overlap": e.mean_overlap, "flows": e.flows,
                      "J0": e.ref_flow, "overlap0": e.ref_overlap}
    result["wall_s"] = time.perf_counter() - t0
    result["simulations_executed"] = sims.executed
    if on_update:
        on_update(result)

    def record(name, designs, info):
        ev = reevaluate(list(zip(contexts, designs)))
        br = bootstrap_regret([e.flows for e in ev], [e.flows for e in opt], reps=bootstrap, seed=seed)
        per = []
        for c, x, e, o, reg in zip(contexts, designs, ev, opt, br["per_context"]):
            per.append({"context": list(c), "design": [float(x[0]), float(x[1])], "J": e.flow,
                        "J_ci": mean_ci(e.flows)["ci"], "overlap": e.mean_overlap, "regret": reg,
                        "dJ_paired": mean_ci([a - b for a, b in zip(e.flows, o.flows)])})
        ov = [e.mean_overlap for e in ev]
        result["methods"][name] = {"regret": br["mean"], "regret_ci": br["ci"], "within_5pct": br["within_5pct"],
                                   "overlap": float(np.mean(ov)), "per_context": per, **info}
        result["wall_s"] = time.perf_counter() - t0
        result["simulations_executed"] = sims.executed
        if on_update:
            on_update(result)

    for name in methods:
        tm = time.perf_counter()
        if name == "surrogate":
            sims.phase("surrogate: training sims")
            rows = sims.run([sims.task(v, n, d, w, s) for v, n, d, w, s in train])
            y = np.log(np.maximum([_effective_flow(r, time_limit) for r in rows], 1e-3))
            pol = SurrogatePolicy(vd_range, n_range, base.d_bounds, base.w_bounds, seed=seed)
            pol.fit([(v, n) for v, n, *_ in train], [(d, w) for _, _, d, w, _ in train], y)
            designs = [pol.act(c) for c in contexts]
            record(name, designs, {"train_simulations": len(train), "test_simulations": 0,
                                   "reference_runs": 0, "policy": pol.to_dict(),
                                   "fit": {"degree": pol.degree, "alpha": pol.alpha, "train_rmse_logJ": pol.train_rmse,
                                           "cv_mse_logJ": min(r["cv_mse"] for r in pol.cv),
                                           "var_logJ": float(np.var(y))},
                                   "method_wall_s": time.perf_counter() - tm})
        elif name == "ppo":
            sims.phase("ppo: training sims")
            agent = ContextualPPO(base, vd_range, n_range, seed=seed, n_envs=ppo_envs)

            def request(items):
                rows = sims.run([sims.task(v, n, d, w, s) for v, n, d, w, s in items])
                return [_effective_flow(r, time_limit) for r in rows]

            rollout = agent.hyper["n_steps"] * ppo_envs
            steps = (budget // rollout) * rollout
            if steps < rollout:
                result["methods"][name] = {"skipped": f"budget {budget} < one PPO rollout ({rollout} steps)"}
                if on_update:
                    on_update(result)
                continue
            agent.train(request, steps, seed_of=lambda i: TRAIN_SEED_BASE + i)
            designs = [agent.act(c) for c in contexts]
            record(name, designs, {"train_simulations": agent.steps, "test_simulations": 0, "reference_runs": 0,
                                   "method_wall_s": time.perf_counter() - tm})
        elif name in ("grid", "cma", "tpe"):
            sims.phase(f"{name}: per-context searches")
            runs = []
            for c in contexts:
                kw = {"n_designs": per_ctx_budget} if name == "grid" else ({} if name == "cma" else {"batch": batch})
                s = make_searcher(name, evaluators[c].problem, seed, **kw)
                runs += run_searches([(s, per_ctx_budget)], evaluators[c], parallel=max(batch, 6))
            for r in runs:
                assert not set(fresh) & r.seeds_seen
            designs = [r.design for r in runs]
            record(name, designs, {"train_simulations": 0, "test_simulations": sum(r.spent for r in runs),
                                   "test_simulations_per_context": [r.spent for r in runs], "reference_runs": 0,
                                   "method_wall_s": time.perf_counter() - tm,
                                   "note": "initial conditions 0..reference_seeds-1: runs and no-vestibule references "
                                           "shared with the reference grid's cache" if name == "grid" else
                                   "no-vestibule references shared with the reference grid's cache"})
        else:  # pragma: no cover - checked by the CLI
            raise ValueError(f"unknown method {name!r}")
    sims.close()
    walls = {}
    for r in sims.rows.values():
        if r.get("wall_time_s") is not None and r.get("layout") != BARE_ROOM.name:
            walls.setdefault(int(r["n_agents"]) // 50 * 50, []).append(float(r["wall_time_s"]))
    result["run_wall_s_by_n"] = {f"{k}-{k + 49}": {"runs": len(v), "median": float(np.median(v)),
                                                   "max": float(np.max(v))} for k, v in sorted(walls.items())}
    result["wall_s"] = time.perf_counter() - t0
    result["simulations_executed"] = sims.executed
    result["simulations_total"] = len({k for k in sims.rows})
    return result

