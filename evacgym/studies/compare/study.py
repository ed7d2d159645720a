"""Compare design searchers under equal simulation budgets, and door controllers (``evacgym compare``).

Defaults are the paper's scene: ``N = 200``, ``v_d = 6`` m/s, the engine's validated default step, both
layouts (``--layout one-door,two-door``, each compared on its own), the paper's grid
``d ∈ {2,…,5} × w ∈ {2,…,14}`` as reference on 10 seeds.

**Any scene family** (``--family NAME``, the same option as ``--layout``): the design part runs on
any registered family (:mod:`evacgym.sfm.families`) through ``Design-v0``: its designs are the
family's parameters in schema order, the reference grid the product of their lattices
(``--lattice NAME=VALUES`` sets one parameter's values; a parameter without a step has only its
default otherwise), the reward paired against the family's reference scene (raw flow and overlap
for a family without one). The JSON records the family (``problem.family``, ``params``, ``bounds``,
``lattice``) and every design as ``{"design": {parameter: value}}``; the paper's vestibules are
written as ever, ``d`` and ``w``. The door part takes families with sliding doors (``--door-layout``).

**Designs** (``VestibuleDesign-v1``, reading ``--reading``, default the paper's): every searcher of :mod:`evacgym.agents.searchers` (grid,
random, CMA-ES, TPE, SB3 PPO and SAC) gets the same budgets of simulations, given as fractions
of the full grid's (``len(d_grid) · len(w_grid) · k``; default 5/10/25/50/100 %), with
``--searcher-seeds`` seeds each. All searchers run in lockstep and every batch of simulations goes
to one executor (``--workers`` local processes, ``--workers 0`` this process, ``--scheduler`` Dask).
The anytime searchers run once to the largest budget and report their recommendation at each
budget (a prefix of their run is exactly their run at the smaller budget); the grid is run once per
budget on an evenly spread sub-grid that fits it.

``--resolution 1`` (default) searches the paper's design space, whole agent diameters
(:attr:`evacgym.agents.DesignProblem.resolution`): with ``--seed-pool`` equal to the reference seeds
(default 10), every evaluation a searcher asks for is a run of the reference grid, so the searches
cost no new simulations (a tabular benchmark); each searcher is still charged every simulation it
asked for. ``--resolution 0`` searches the continuous box (every evaluation is a new simulation).

The design each run recommends is then **re-evaluated on fresh initial conditions**
``REEVAL_SEED_BASE + i`` that no search has seen (asserted against every seed each run used, and
against the reference grid's), all designs on the same fresh seeds (paired comparisons). The
*reference optimum* is the full grid on ``--reference-seeds`` initial conditions (by mean ``J``,
:func:`evacgym.runs.grid_search.grid_search`, and by mean reward), re-evaluated the same way.

Intervals: a single design's re-evaluated ``J`` has a 95 % t interval over the fresh seeds; a
searcher's row averages its searcher seeds and the fresh seeds, with an interval that adds the two
sources of error, which design the searcher seeds found and which initial conditions the fresh seeds
are (:func:`two_level_ci`). ``ΔJ`` is paired by fresh seed against the reference optimum. Across
layouts (:func:`design_summary`): each run's score ``J / J*`` aggregated by the interquartile mean with
a stratified-bootstrap interval, as ``rliable`` does it, and the budget from which on each searcher
stays within the grid optimum's interval.

**Door control** (``DoorControl-v2``, reading ``--door-reading``, doors of width ``--door-w`` when fully open, each of
``--door-layout``): always-open, the best static opening (selected on ``--door-select-seeds``
selection seeds among ``w_grid / door_w``, or given by ``--best-static-w``), the density-threshold
controller and trained PPO policies (``--door-ppo a.zip,b.zip,…`` from ``evacgym train door-control``,
one per training seed, pooled in one more row with the two-level interval), all on the same fresh seeds
``DOOR_COMPARE_SEED_BASE + i`` (2 000 000 on: neither the trainer's training seeds, below 1 000 000,
nor its held-out evaluation seeds, 1 000 000 on; asserted): ``J``, time to 90 %, mean overlap, with 95 %
intervals, and ``ΔJ`` paired against the best static design. A scene with several doors and no single
door width (``building``: three room doors onto one corridor) selects a static opening *per door*
instead, on the grid ``--door-static-levels ** n_doors`` (default {0.4, 0.6, 0.8, 1}³, 64 designs) played
on every selection seed (or takes ``--best-static-openings``), and runs the density threshold per
door (:class:`~evacgym.agents.door_controllers.PerDoorDensityThreshold`); the paper's vestibules keep
the width search above.

Layout of the package: :mod:`~evacgym.studies.compare.config` (:class:`Config`, every setting),
this module (:func:`run`, the computation, writing nothing but the results store),
:mod:`~evacgym.studies.compare.report` (:func:`~evacgym.studies.compare.report.write`, the files) and
:mod:`~evacgym.studies.compare.cli` (the command).

Output (``--out``, each file written atomically by the report): ``compare.json`` (everything; ``design`` and
``doors`` keyed by layout), ``compare.md`` (tables), ``compare.png`` (per layout: designs: best-found
reward in the search, re-evaluated ``J`` and reward against simulations spent; doors: ``J``, time to
90 % and overlap per controller), ``summary.png`` (the IQM score and the share of runs within the
optimum's interval against the budget), and ``runs.sqlite`` (every simulation; a rerun resumes from it).
"""

from __future__ import annotations

import contextlib
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Sequence

from ..._seeds import DOOR_COMPARE_SEED_BASE  # door-control comparison seeds (one place for seeds)
from .config import CONTROLLER_NAMES, LAYOUTS, SEARCHER_NAMES, Config

__all__ = ["run", "Config", "compare_designs", "compare_doors", "select_static_openings", "budgets_from_fractions", "budgets_of",
           "two_level_ci", "best_found", "versus_grid",
           "design_summary", "SEARCHER_NAMES", "CONTROLLER_NAMES", "LAYOUTS"]

#: Names that moved to :mod:`evacgym.studies.compare.report` (still importable from here).
_REPORT_NAMES = ("_fmt", "_design_text", "_design_markdown", "_doors_markdown", "_summary_markdown", "_plot",
                 "_plot_design", "_plot_doors", "_plot_summary")


def __getattr__(name: str):
    if name in _REPORT_NAMES:
        from . import report

        return getattr(report, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# ------------------------------------------------------------------------------------- the study
def run(config: Config, executor=None, *, store=None, progress: bool | None = None) -> dict[str, Any]:
    """Run the study of ``config`` (see the module doc) and return its JSON-ready result:
    ``{"config": config.record(), "design": {layout: ...}, "design_summary": ..., "doors": {layout: ...}}``
    (each part only when ``config.part`` asks for it; the summary only with reference seeds).

    ``executor``: where the design simulations run (default: ``config.workers`` / ``config.scheduler``,
    closed at the end); door episodes run in the same pool or Dask client. ``store``: the results
    store (a path; default ``config.store`` or ``OUT/runs.sqlite``). Door episodes are kept beside it
    (:func:`episode_store_of`: ``runs.episodes.sqlite``), so the door part resumes too. These two
    stores are the only files this writes.
    ``progress``: bars and phase lines on stderr (default: not ``config.no_progress``).
    """
    from ...agents.design_problem import DesignEvaluator, DesignProblem
    from ...envs.design import PAPER_W_GRID
    from ...runs.executors import make_search_executor

    progress = not config.no_progress if progress is None else bool(progress)
    if store is None:
        store = Path(config.store) if config.store else Path(config.out) / "runs.sqlite"
    if isinstance(store, (str, Path)):
        Path(store).parent.mkdir(parents=True, exist_ok=True)
    close_executor = None
    if executor is None:
        executor, close_executor = make_search_executor(config.workers, config.scheduler)
    result: dict[str, Any] = {"config": config.record()}
    try:
        if config.part in ("all", "design"):
            lattices = config.lattices
            result["design"] = {}
            for layout in config.layouts:
                problem = DesignProblem(layout=layout, n_agents=config.n_agents, v_d=config.vd, dt=config.dt,
                                        time_limit=config.time_limit, k=config.k, seed_pool=config.seed_pool,
                                        overlap_weight=config.overlap_weight, flow_weight=config.flow_weight,
                                        resolution=config.resolution or None, lattice=lattices[layout] or None,
                                        reading=config.reading_of(layout))
                unit, values = config.budget_spec
                budgets = budgets_of(unit, values, problem)
                if progress:
                    print(f"== design searchers, {layout}", file=sys.stderr, flush=True)
                with DesignEvaluator(problem, executor, store=store) as ev:
                    result["design"][layout] = compare_designs(
                        problem, ev, searchers=config.searcher_list, budgets=budgets,
                        searcher_seeds=config.searcher_seeds, reeval_seeds=config.reeval_seeds,
                        reference_seeds=config.reference_seeds, batch=config.batch, seed=config.seed,
                        progress=progress, budget_unit=unit)
            if config.reference_seeds or config.budget_spec[0] == "designs":
                result["design_summary"] = design_summary(result["design"])
        if config.part in ("all", "doors"):
            result["doors"] = {}
            for layout, (env_kwargs, models) in config.door_plan.items():
                if progress:
                    print(f"== door controllers, {layout}", file=sys.stderr, flush=True)
                result["doors"][layout] = compare_doors(
                    env_kwargs, controllers=config.controller_list, seeds=config.door_seeds,
                    select_seeds=config.door_select_seeds, w_grid=PAPER_W_GRID, best_static_w=config.best_static_w,
                    threshold=config.threshold, ppo_model=models or None, progress=progress,
                    static_levels=config.static_levels, best_static_openings=config.static_openings,
                    schedule={"trials": config.door_schedule_trials, "max_delay": config.schedule_max_delay(env_kwargs["time_limit"]),
                              "seed": config.seed},
                    store=episode_store_of(store), **_where(executor))
    finally:
        if close_executor is not None:
            close_executor()
    return result


# ------------------------------------------------------------------------------------ helpers
def _ci(values) -> dict:
    from ...runs.stats import mean_ci

    return mean_ci(values)


def two_level_ci(values: Sequence[Sequence[float]]) -> tuple[float | None, float | None]:
    """Mean and 95 % half-width for ``values[s][j]``: searcher seed ``s``, fresh seed ``j`` (the same
    fresh seeds for every ``s``).

    Two independent sources of error: which design a searcher seed finds (the variance of the
    per-searcher-seed means, over ``n_s``) and which initial conditions the fresh seeds are (the
    variance over ``j`` of the means across searcher seeds, over ``n_f``). The half-width is
    ``t(df) · sqrt(v_s + v_f)`` with Welch–Satterthwaite ``df``; with one searcher seed it is the
    ordinary interval over the fresh seeds.
    """
    from ...runs.stats import t975

    import numpy as np

    a = np.array([[float(x) for x in row] for row in values], dtype=float)
    if a.size == 0 or not np.all(np.isfinite(a)):
        a = a[:, np.all(np.isfinite(a), axis=0)] if a.size else a
        if a.size == 0:
            return None, None
    ns, nf = a.shape
    mean = float(a.mean())
    v_s = float(a.mean(axis=1).var(ddof=1)) / ns if ns > 1 else 0.0
    v_f = float(a.mean(axis=0).var(ddof=1)) / nf if nf > 1 else 0.0
    if v_s + v_f == 0:
        return mean, 0.0 if (ns > 1 or nf > 1) else None
    terms = [(v, n - 1) for v, n in ((v_s, ns), (v_f, nf)) if n > 1 and v > 0]
    df = (v_s + v_f) ** 2 / sum(v * v / d for v, d in terms)
    return mean, t975(int(math.floor(df))) * math.sqrt(v_s + v_f)


def budgets_of(unit: str, values: Sequence[float], problem) -> list[int]:
    """Budgets in simulations of ``--budgets`` (:func:`~evacgym.studies.compare.config.parse_budgets`):
    fractions of the problem's full grid (:func:`budgets_from_fractions`), which needs a lattice of
    more than one design, or numbers of designs ``n`` (``n · k`` simulations)."""
    if unit == "designs":
        return sorted({int(v) * problem.k for v in values})
    if len(problem.grid) == 1:
        raise ValueError(f"--budgets: family {problem.family!r} has a lattice of one design (no parameter has a "
                         f"lattice step), so a fraction of its grid means nothing; give numbers of designs >= 2, "
                         f"e.g. --budgets 100,300,1000")
    return budgets_from_fractions(values, problem.grid_budget, problem.k)


def budgets_from_fractions(fractions: Sequence[float], grid_budget: int, k: int) -> list[int]:
    """Budgets in simulations: ``fraction · grid_budget`` rounded down to a multiple of ``k`` (at least ``k``)."""
    out = []
    for f in fractions:
        if not 0 < f <= 10:
            raise ValueError(f"budget fractions must be in (0, 10], got {f!r}")
        b = max(k, int(math.floor(f * grid_budget + 1e-9)) // k * k)
        if b not in out:
            out.append(b)
    return sorted(out)


# ------------------------------------------------------------------------------------ designs
def compare_designs(problem, evaluator, *, searchers: Sequence[str], budgets: Sequence[int], searcher_seeds: int,
                    reeval_seeds: int, reference_seeds: int, batch: int = 4, seed: int = 0,
                    progress: bool = True, budget_unit: str = "fraction") -> dict:
    """Run the design comparison (see the module doc); returns a JSON-ready dict.

    ``budget_unit``: how ``--budgets`` were given, ``"fraction"`` of the full grid (the paper's study;
    its JSON as ever) or ``"designs"`` (absolute budgets: the result adds ``budget_unit``, each row's
    ``designs``, :func:`best_found` and :func:`versus_grid`)."""
    from ...agents.searchers import REEVAL_SEED_BASE, make_searcher, run_searches
    from ...runs.executors import SerialExecutor
    from ...runs.grid_search import grid_search

    k = problem.k
    t0 = time.perf_counter()
    out: dict[str, Any] = {"problem": problem.to_dict(), "budgets": list(budgets), "grid_budget": problem.grid_budget,
                           "searchers": list(searchers), "searcher_seeds": searcher_seeds, "batch": batch}
    # -- reference: the full grid on many seeds
    ref_seeds = list(range(reference_seeds))
    reference: dict[str, Any] = {"seeds": ref_seeds}
    if reference_seeds:
        if reference_seeds > problem.seed_pool:
            raise ValueError(f"reference_seeds must be <= seed_pool ({problem.seed_pool}), got {reference_seeds}")
        if progress:
            print(f"reference: full grid ({len(problem.grid)} designs) x {reference_seeds} seeds", file=sys.stderr,
                  flush=True)
        evs = evaluator.evaluate_many([(*x, ref_seeds) for x in problem.grid])
        if problem.paper:
            gs = grid_search(problem.layout, problem.d_grid, problem.w_grid, v_d=problem.v_d,
                             n_agents=problem.n_agents, seeds=ref_seeds, dt=problem.dt, time_limit=problem.time_limit,
                             store=evaluator.store, executor=SerialExecutor(), progress=False,
                             options=dict(evaluator._options))
            best_J = None if gs.best_J is None else {
                "d": gs.best_d, "w": gs.best_w, "J": gs.best_J, "ci": [gs.ci_low, gs.ci_high],
                "contenders": gs.contenders}
        else:
            best_J = _lattice_optimum(problem, evs)
        if best_J is None:
            raise ValueError("the reference grid has no design whose runs all finished; raise --time-limit")
        best_r = max(evs, key=lambda e: e.reward)
        fields = problem.design_fields
        reference.update(
            J_optimum=best_J,
            reward_optimum={**fields(best_r.design), "reward": best_r.reward, "J": best_r.flow},
            table=[{**fields(e.design), "reward": e.reward, "J": e.flow, "overlap": e.mean_overlap,
                    "reward_ci": _ci(e.rewards)["ci"], "J_ci": _ci(e.flows)["ci"]} for e in evs])
    out["reference"] = reference

    # -- the searches
    jobs, labels = [], []
    for name in searchers:
        for s in range(seed, seed + searcher_seeds):
            if name == "grid":
                for b in budgets:
                    jobs.append((make_searcher("grid", problem, s, batch=batch, n_designs=max(1, b // k)), b))
                    labels.append((name, s, b))
            else:
                kw = {} if name == "cma" else {"batch": batch}
                jobs.append((make_searcher(name, problem, s, **kw), max(budgets)))
                labels.append((name, s, None))
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=sum(b for _, b in jobs), desc="searches", unit="sim", file=sys.stderr, dynamic_ncols=True)

    def tick(done, total):
        if bar is not None:
            bar.n = done
            bar.refresh()

    try:
        runs = run_searches(jobs, evaluator, checkpoints=budgets, parallel=batch, progress=tick)
    finally:
        if bar is not None:
            bar.close()

    # -- re-evaluation on fresh seeds
    fresh = list(range(REEVAL_SEED_BASE, REEVAL_SEED_BASE + reeval_seeds))
    seen = set(ref_seeds)
    for r in runs:
        seen |= r.seeds_seen
    assert not set(fresh) & seen, "re-evaluation seeds overlap seeds seen during the search"
    for r in runs:
        assert not set(fresh) & r.seeds_seen, f"{r.searcher} seed {r.seed}: re-evaluation seeds were seen in its search"
    designs = set()
    for r in runs:
        designs |= set(r.recommendations.values())
    if reference_seeds:
        designs.add(_design_of(problem, reference["J_optimum"]))
        designs.add(_design_of(problem, reference["reward_optimum"]))
    designs = sorted(designs)
    if progress:
        print(f"re-evaluating {len(designs)} designs on {len(fresh)} fresh seeds", file=sys.stderr, flush=True)
    reev = dict(zip(designs, evaluator.evaluate_many([(*x, fresh) for x in designs])))
    ref_no_vest = next(iter(reev.values())) if reev and problem.reference is not None else None

    def summary_of(e) -> dict:
        j, o, r = _ci(e.flows), _ci(e.overlaps), _ci(e.rewards)
        return {**problem.design_fields(e.design), "J": j["mean"], "J_ci": j["ci"], "overlap": o["mean"], "overlap_ci": o["ci"],
                "reward": r["mean"], "reward_ci": r["ci"], "n_unfinished": sum(1 for x in e.t_e if x is None),
                "n_errors": e.n_errors, "flows": e.flows}

    out["reeval"] = {"seeds": fresh, "designs": [summary_of(reev[x]) for x in designs]}
    if ref_no_vest is not None:
        out["reeval"]["no_vestibule"] = {"J": ref_no_vest.ref_flow, "overlap": ref_no_vest.ref_overlap}
    opt = None
    if reference_seeds:
        opt = reev[_design_of(problem, reference["J_optimum"])]
        reference["J_optimum"]["reeval"] = summary_of(opt)
        reference["reward_optimum"]["reeval"] = summary_of(reev[_design_of(problem, reference["reward_optimum"])])

    # -- aggregate per searcher and budget
    rows = []
    for name in searchers:
        mine = [(lab, r) for lab, r in zip(labels, runs) if lab[0] == name]
        for b in budgets:
            per = []
            for (nm, s, bb), r in mine:
                if bb is not None and bb != b:
                    continue
                des = _recommendation_at(r, b)
                e = reev[des]
                spent = max((h["spent"] for h in r.history if h["spent"] <= b), default=0)
                best_in = max((h["reward"] for h in r.history if h["spent"] <= b), default=None)
                dj = None
                if opt is not None:
                    dj = sum(a - c for a, c in zip(e.flows, opt.flows)) / len(fresh)
                per.append({"seed": s, **problem.design_fields(des), "J": _ci(e.flows)["mean"],
                            "J_ci": _ci(e.flows)["ci"],
                            "overlap": _ci(e.overlaps)["mean"], "reward": _ci(e.rewards)["mean"],
                            "simulations": spent, "best_in_search_reward": best_in, "dJ_vs_optimum": dj})
                per[-1]["_values"] = {"J": e.flows, "overlap": e.overlaps, "reward": e.rewards,
                                      "dJ": None if opt is None else [a - c for a, c in zip(e.flows, opt.flows)]}
            if not per:
                continue
            row = {"searcher": name, "budget": b, "fraction": b / problem.grid_budget,
                   "simulations": max(p["simulations"] for p in per)}
            if budget_unit == "designs":
                row["designs"] = b // k
            for key in ("J", "overlap", "reward", "dJ"):
                mats = [p["_values"][key] for p in per]
                if any(m is None for m in mats):
                    row[key], row[f"{key}_ci"] = None, None
                    continue
                row[key], row[f"{key}_ci"] = two_level_ci(mats)
            row["runs"] = per
            rows.append(row)
    out["table"] = rows
    if budget_unit == "designs":
        out["budget_unit"] = "designs"
        out["best_found"] = best_found(rows)
        # The best of many noisy re-evaluations is biased upward: confirm it on a second set of fresh
        # seeds, chosen by nobody (the selection used the first set).
        confirm = list(range(REEVAL_SEED_BASE + reeval_seeds, REEVAL_SEED_BASE + 2 * reeval_seeds))
        assert not set(confirm) & seen, "confirmation seeds overlap seeds seen during the search"
        picks = [b for b in out["best_found"].values() if b is not None]
        evs = evaluator.evaluate_many([(_design_of(problem, b), confirm) for b in picks])
        for b, e in zip(picks, evs):
            b["confirmed"] = {**{k: v for k, v in summary_of(e).items() if k not in ("d", "w", "design")},
                              "seeds": confirm}
        out["vs_grid"] = versus_grid(rows) if "grid" in searchers else []
    for row in rows:
        for p in row["runs"]:
            del p["_values"]
    out["runs"] = [dict(r.to_dict(), label=list(lab)) for lab, r in zip(labels, runs)]
    out["simulations_executed"] = evaluator.runs_executed
    out["reference_runs"] = len(evaluator.reference_seeds)
    out["wall_s"] = time.perf_counter() - t0
    return out


def best_found(rows: Sequence[dict]) -> dict:
    """The best re-evaluated recommendation over every searcher, seed and budget of a design table
    (rows of :func:`compare_designs`, their runs still holding their per-fresh-seed ``_values``):
    ``by_J`` the highest mean re-evaluated ``J`` [p/s], ``by_reward`` the highest mean reward, each
    with its searcher, seed, budget, design, ``J`` and its 95 % t interval over the fresh seeds,
    overlap [m] and reward. It stands in for the grid optimum where a family has no reference grid.
    Being the largest of many noisy estimates it is biased upward: :func:`compare_designs` confirms
    both on a second set of fresh seeds (``confirmed``), and the summary scores against that."""
    cands = []
    for r in rows:
        for x in r["runs"]:
            if x["J"] is None:
                continue
            rec = {"searcher": r["searcher"], "budget": r["budget"], **{k: v for k, v in x.items() if k != "_values"}}
            rec["overlap_ci"] = _ci(x["_values"]["overlap"])["ci"]
            rec["reward_ci"] = _ci(x["_values"]["reward"])["ci"]
            if "designs" in r:
                rec["designs"] = r["designs"]
            cands.append(rec)
    if not cands:
        return {"by_J": None, "by_reward": None}
    # ties (the same design found by several runs): the smallest budget, then the searcher order
    by_j = max(cands, key=lambda c: (c["J"], -c["budget"]))
    by_r = max(cands, key=lambda c: (c["reward"], -c["budget"]))
    return {"by_J": by_j, "by_reward": by_r}


def versus_grid(rows: Sequence[dict]) -> list[dict]:
    """Every searcher against the grid of the same budget, paired by searcher seed (``i``-th seed of
    each) and fresh seed: ``dJ`` [p/s] and ``doverlap`` [m] with the two-level 95 % interval of
    :func:`two_level_ci`, ``gain`` = ``dJ / J_grid`` with the interval ``(dJ ± ci) / J_grid`` (the grid's
    mean taken as fixed), and ``goal_met``: the gain's lower end is at least 10 % and the overlap is not
    significantly higher (``doverlap − ci <= 0``) — issue 25's goal."""
    out = []
    grid = {r["budget"]: r for r in rows if r["searcher"] == "grid"}
    for r in rows:
        g = grid.get(r["budget"])
        if r["searcher"] == "grid" or g is None or r["J"] is None or g["J"] is None:
            continue
        n = min(len(r["runs"]), len(g["runs"]))
        rec = {"searcher": r["searcher"], "budget": r["budget"], "J": r["J"], "J_grid": g["J"],
               "overlap": r["overlap"], "overlap_grid": g["overlap"], "pairs": n}
        if "designs" in r:
            rec["designs"] = r["designs"]
        for key, src in (("dJ", "J"), ("doverlap", "overlap")):
            diffs = [[a - b for a, b in zip(r["runs"][i]["_values"][src], g["runs"][i]["_values"][src])]
                     for i in range(n)]
            rec[key], rec[f"{key}_ci"] = two_level_ci(diffs)
        ci = rec["dJ_ci"] or 0.0
        rec["gain"] = rec["dJ"] / g["J"] if g["J"] else None
        rec["gain_ci"] = None if not g["J"] else [(rec["dJ"] - ci) / g["J"], (rec["dJ"] + ci) / g["J"]]
        rec["goal_met"] = bool(rec["gain_ci"] is not None and rec["gain_ci"][0] >= 0.10
                               and rec["doverlap"] - (rec["doverlap_ci"] or 0.0) <= 0.0)
        out.append(rec)
    return out


def _design_of(problem, rec: dict) -> tuple:
    """The design tuple (schema order) of a JSON record written with ``problem.design_fields``."""
    if "design" in rec:
        return tuple(float(rec["design"][n]) for n in problem.names)
    return (rec["d"], rec["w"])


def _lattice_optimum(problem, evs) -> dict | None:
    """The lattice design of highest mean flow among those whose runs all finished without an error,
    with its 95 % t interval and the designs whose intervals reach it (as
    :func:`evacgym.runs.grid_search.best_point` does for the paper's grid); ``None`` if none qualifies."""
    table = []
    for e in evs:
        if e.finished and not e.n_errors:
            c = _ci(e.flows)
            table.append((e, c["mean"], c["ci"]))
    if not table:
        return None
    best, J, ci = max(table, key=lambda t: t[1])
    lo = J - (ci or 0.0)
    contenders = []
    for e, m, c in table:
        if m + (c or 0.0) >= lo:
            f = problem.design_fields(e.design)
            contenders.append(f.get("design", [f.get("d"), f.get("w")]))
    return {**problem.design_fields(best.design), "J": J,
            "ci": [None, None] if ci is None else [J - ci, J + ci], "contenders": contenders}


def _recommendation_at(run, budget: int):
    """The run's recommendation at ``budget`` (the last checkpoint at or below it)."""
    if budget in run.recommendations:
        return run.recommendations[budget]
    below = [c for c in run.recommendations if c <= budget]
    return run.recommendations[max(below)] if below else run.design


# -------------------------------------------------------------------------------------- doors
def compare_doors(env_kwargs: dict, *, controllers: Sequence[str], seeds: int, select_seeds: int,
                  w_grid: Sequence[float], best_static_w: float | None = None, threshold: dict | None = None,
                  ppo_model: str | None = None, progress: bool = True, static_levels: Sequence[float] | None = None,
                  best_static_openings: Sequence[float] | None = None, schedule: dict | None = None,
                  **where: Any) -> dict:
    """Door controllers on the same fresh seeds (see the module doc); returns a JSON-ready dict.
    ``where``: where episodes run (see :func:`evacgym.agents.door_controllers.evaluate_episodes`).

    A scene with a door width ``w`` (the paper's vestibules) selects the best static opening among the
    widths ``w_grid`` (every door at one opening ``w / door_w``). A scene without one (``building``: its
    room doors) selects a static opening *per door* (:func:`select_static_openings`) on the grid
    ``static_levels ** n_doors`` (default :data:`~evacgym.studies.compare.config.DEFAULT_STATIC_LEVELS`),
    or takes ``best_static_openings``; the density threshold then runs per door
    (:class:`~evacgym.agents.door_controllers.PerDoorDensityThreshold`), starting at those openings.
    There, the ``schedule`` controller (opt-in) is the best open-loop release schedule found on the
    selection seeds (:func:`select_schedule`; ``schedule``: its ``trials``, ``max_delay`` and ``seed``)."""
    from ...agents.door_controllers import evaluate_episodes, summarize
    from ...envs.door_control import DoorControlEnv

    t0 = time.perf_counter()
    env = DoorControlEnv(**env_kwargs)  # validates
    W = env.w
    n_doors = env.n_doors
    env_kwargs = {**env_kwargs, "dt": env.dt}  # the env's default step when none was given
    env.close()
    if W is None:
        return _compare_doors_per_door(env_kwargs, n_doors, controllers=controllers, seeds=seeds,
                                       select_seeds=select_seeds, levels=static_levels,
                                       openings=best_static_openings, threshold=threshold, ppo_model=ppo_model,
                                       progress=progress, t0=t0, schedule=schedule, **where)
    if "schedule" in controllers:
        raise ValueError("the schedule controller applies to scenes without a single door width (building)")
    # Fresh crowds: above the training seeds [0, DOOR_EVAL_SEED_BASE) and the trainer's held-out
    # evaluation seeds (DOOR_EVAL_SEED_BASE + i), so that no controller was tuned or selected on them.
    fresh = list(range(DOOR_COMPARE_SEED_BASE, DOOR_COMPARE_SEED_BASE + seeds))
    _check_disjoint_seeds(list(range(select_seeds)), fresh)
    out: dict[str, Any] = {"env": env_kwargs, "seeds": fresh}
    # -- best static opening, chosen on selection seeds (never the evaluation seeds)
    needs_static = "best-static" in controllers or (
        "density-threshold" in controllers and (threshold or {}).get("initial", "best-static") == "best-static")
    if needs_static and best_static_w is None:
        sel = list(range(select_seeds))
        cands = sorted({float(w) for w in w_grid if 0 < w <= W + 1e-9} | {W})
        if progress:
            print(f"best static: {len(cands)} door widths on {len(sel)} selection seeds", file=sys.stderr, flush=True)
        jobs = [(env_kwargs, ("static", {"opening": min(1.0, w / W)}), s) for w in cands for s in sel]
        with _episode_bar(len(jobs), "best static", progress) as tick:
            eps = evaluate_episodes(jobs, on_episode=tick, **where)
        table = []
        for i, w in enumerate(cands):
            s = summarize(eps[i * len(sel):(i + 1) * len(sel)])
            table.append({"w": w, "J": s["J"], "J_ci": s["J_ci"], "n_unfinished": s["n_unfinished"]})
        ok = [t for t in table if t["J"] is not None and not t["n_unfinished"]]
        if not ok:
            raise ValueError("no static opening finished on every selection seed; raise --door-time-limit")
        best_static_w = max(ok, key=lambda t: t["J"])["w"]
        out["best_static_selection"] = {"seeds": sel, "table": table}
    out["best_static_w"] = best_static_w
    specs: dict[str, tuple[str, dict]] = {}
    for c in controllers:
        if c == "always-open":
            specs[c] = ("always-open", {})
        elif c == "best-static":
            specs[c] = ("best-static", {"opening": min(1.0, best_static_w / W)})
        elif c == "density-threshold":
            th = dict(threshold or {})
            init = th.pop("initial", "best-static")
            if init == "best-static":
                if best_static_w is None:
                    raise ValueError("--threshold-initial best-static needs the best-static controller or --best-static-w")
                init = best_static_w / W
            elif init == "open":
                init = None
            else:
                init = float(init)
            if init is not None:
                init = min(max(init, th.get("f_min", 0.2)), th.get("f_max", 1.0))
            specs[c] = ("density-threshold", {**th, "initial": init})
        elif c == "ppo":
            specs.update(_ppo_specs(ppo_model, env_kwargs, fresh))
    return _door_table(out, env_kwargs, specs, fresh, progress, t0, **where)


def _check_disjoint_seeds(select: Sequence[int], fresh: Sequence[int]) -> None:
    """``ValueError`` unless the selection crowds, the trainer's held-out evaluation crowds
    (``DOOR_EVAL_SEED_BASE + i``) and the comparison's fresh crowds are three disjoint sets."""
    from ...agents.door_controllers import DOOR_EVAL_SEED_BASE

    if max(select, default=-1) >= DOOR_EVAL_SEED_BASE:
        raise ValueError(f"selection seeds must lie below {DOOR_EVAL_SEED_BASE} (the held-out evaluation seeds)")
    if min(fresh, default=DOOR_COMPARE_SEED_BASE) < 2 * DOOR_EVAL_SEED_BASE or set(select) & set(fresh):
        raise ValueError("the comparison's fresh seeds overlap the selection or evaluation seeds")


def _ppo_specs(ppo_model: str | Sequence[str] | None, env_kwargs: dict, fresh: Sequence[int]) -> dict:
    """``{row name: ("ppo", {"model": path})}`` of the trained models (``ppo``, or ``ppo-seed<S>`` each
    when several), checked against the env and the comparison seeds."""
    from .config import check_ppo_config

    specs: dict[str, tuple[str, dict]] = {}
    models = [ppo_model] if isinstance(ppo_model, str) else list(ppo_model or [])
    for i, model in enumerate(models):
        check_ppo_config(model, env_kwargs)  # a finished training on this env (its config.json exists)
        saved = json.loads((Path(model).parent / "config.json").read_text())
        if set(saved.get("eval_seeds", [])) & set(fresh):
            raise ValueError(f"--door-ppo {model} was evaluated on the comparison's fresh seeds")
        name = "ppo" if len(models) == 1 else f"ppo-{i}"
        if len(models) > 1 and "seed" in saved and f"ppo-seed{saved['seed']}" not in specs:
            name = f"ppo-seed{saved['seed']}"
        specs[name] = ("ppo", {"model": str(model)})
    return specs


def _door_table(out: dict, env_kwargs: dict, specs: dict, fresh: Sequence[int], progress: bool, t0: float,
                **where: Any) -> dict:
    """Every controller of ``specs`` on the fresh seeds; the rows, paired against ``best-static``."""
    from ...agents.door_controllers import evaluate_episodes, paired_difference, summarize

    if progress:
        print(f"door control: {', '.join(specs)} on {len(fresh)} fresh seeds", file=sys.stderr, flush=True)
    jobs = [(env_kwargs, spec, s) for spec in specs.values() for s in fresh]
    with _episode_bar(len(jobs), "door control", progress) as tick:
        flat = evaluate_episodes(jobs, on_episode=tick, **where)
    episodes = {c: flat[i * len(fresh):(i + 1) * len(fresh)] for i, c in enumerate(specs)}
    rows = []
    base = episodes.get("best-static")
    for c, eps in episodes.items():
        s = summarize(eps)
        row = {"controller": c, "spec": specs[c][1], **s}
        if base is not None and c != "best-static":
            row["dJ_vs_best_static"] = paired_difference(eps, base, "flow")
            row["dJ_censored_vs_best_static"] = paired_difference(eps, base, "flow_censored")
            row["unfinished_where_best_static_finished"] = _lost_crowds(eps, base)
            row["dt_e_vs_best_static"] = paired_difference(eps, base, "t_e")
            row["doverlap_vs_best_static"] = paired_difference(eps, base, "mean_overlap")
        rows.append(row)
    ppo_names = [c for c in episodes if c.startswith("ppo-")]
    if len(ppo_names) > 1:
        rows.append(_pooled_row(f"ppo ({len(ppo_names)} seeds)", [episodes[c] for c in ppo_names], base))
    out["table"] = rows
    out["episodes"] = episodes
    curves = {c: _training_curve(spec[1]["model"]) for c, spec in specs.items() if spec[0] == "ppo"}
    if any(curves.values()):
        out["training_curves"] = {c: v for c, v in curves.items() if v}
    out["wall_s"] = time.perf_counter() - t0
    return out


def _training_curve(model: str) -> dict | None:
    """A trained policy's held-out evaluations during training (``eval/evaluations.npz`` beside its
    ``model.zip``: steps, mean return and mean episode length in decisions), with always-open's
    return on the same held-out crowds (its ``result.json``); ``None`` without them."""
    import numpy as np

    folder = Path(model).parent
    npz = folder / "eval" / "evaluations.npz"
    if not npz.is_file():
        return None
    try:
        with np.load(npz) as d:
            curve = {"timesteps": [int(v) for v in d["timesteps"]],
                     "mean_return": [float(np.mean(r)) for r in d["results"]],
                     "mean_length": [float(np.mean(r)) for r in d["ep_lengths"]]}
    except (OSError, ValueError, KeyError) as exc:  # a partial file: the comparison stands without it
        print(f"warning: {npz}: no training curve ({exc})", file=sys.stderr)
        return None
    try:
        held = json.loads((folder / "result.json").read_text())["heldout"]
        curve["always_open_return"] = float(held["always-open"]["return"])
        curve["heldout_seeds"] = [int(s) for s in held["seeds"]]
    except (OSError, ValueError, KeyError, TypeError):
        pass
    return curve


def select_static_openings(env_kwargs: dict, n_doors: int, levels: Sequence[float], select_seeds: Sequence[int],
                           progress: bool = False, **where: Any) -> dict:
    """The best static opening per door on the selection seeds: every design of
    :func:`~evacgym.agents.door_controllers.static_grid` (``len(levels) ** n_doors``), each played on every
    selection seed; the best is the design of highest mean ``J`` among those that finished on every
    seed (ties: the first in grid order). Returns ``{"openings", "levels", "seeds", "designs",
    "episodes", "table"}`` (``episodes``: the budget, designs × seeds)."""
    from ...agents.door_controllers import evaluate_episodes, static_grid, summarize

    grid = static_grid(levels, n_doors)
    sel = [int(s) for s in select_seeds]
    if progress:
        print(f"best static: {len(grid)} designs ({len(set(levels))} openings per door, {n_doors} doors) on "
              f"{len(sel)} selection seeds", file=sys.stderr, flush=True)
    jobs = [(env_kwargs, ("static", {"opening": list(g)}), s) for g in grid for s in sel]
    with _episode_bar(len(jobs), "best static", progress) as tick:
        eps = evaluate_episodes(jobs, on_episode=tick, **where)
    table = []
    for i, g in enumerate(grid):
        st = summarize(eps[i * len(sel):(i + 1) * len(sel)])
        table.append({"openings": list(g), "J": st["J"], "J_ci": st["J_ci"], "n_unfinished": st["n_unfinished"]})
    ok = [t for t in table if t["J"] is not None and not t["n_unfinished"]]
    if not ok:
        raise ValueError("no static opening finished on every selection seed; raise --door-time-limit")
    best = max(ok, key=lambda t: t["J"])  # max keeps the first of equal J
    return {"openings": best["openings"], "levels": sorted({float(v) for v in levels}), "seeds": sel,
            "designs": len(grid), "episodes": len(grid) * len(sel), "table": table}


def select_schedule(env_kwargs: dict, n_doors: int, trials: int, select_seeds: Sequence[int], max_delay: float,
                    seed: int = 0, progress: bool = False, **where: Any) -> dict:
    """The best open-loop release schedule (:class:`~evacgym.agents.door_controllers.OpeningSchedule`)
    on the selection seeds, found by TPE (Optuna, seeded) over ``2 · n_doors`` numbers: each door's
    opening before its release, in [0, 1], and its delay, in [0, ``max_delay``] s. Its first trial is
    every door open from the start (always-open), so the search cannot end below it on the selection
    seeds. A trial is played on every selection seed; the best is the trial of highest mean ``J``
    among those that finished every seed (TPE is told the mean censored ``J`` of the others: their
    bound ``n / time limit``, far below). Returns ``{"delays", "initial", "seeds", "trials",
    "episodes", "max_delay", "table"}``."""
    import optuna

    from ...agents.door_controllers import evaluate_episodes, summarize

    sel = [int(s) for s in select_seeds]
    if where.get("workers") and where.get("pool") is None and where.get("client") is None \
            and not where.get("scheduler"):
        # one pool for every trial (evaluate_episodes would start one per call)
        import concurrent.futures as cf
        import multiprocessing as mp
        import os

        from ..._procs import die_with_parent

        with cf.ProcessPoolExecutor(max_workers=int(where["workers"]), mp_context=mp.get_context("spawn"),
                                    initializer=die_with_parent, initargs=(os.getpid(),)) as pool:
            return select_schedule(env_kwargs, n_doors, trials, sel, max_delay, seed, progress,
                                   **{**where, "workers": 0, "pool": pool})
    dists = {}
    for i in range(n_doors):
        dists[f"initial{i}"] = optuna.distributions.FloatDistribution(0.0, 1.0)
        dists[f"delay{i}"] = optuna.distributions.FloatDistribution(0.0, float(max_delay))
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="maximize", sampler=optuna.samplers.TPESampler(seed=int(seed)))
    study.enqueue_trial({**{f"initial{i}": 1.0 for i in range(n_doors)}, **{f"delay{i}": 0.0 for i in range(n_doors)}})
    table = []
    with _episode_bar(trials * len(sel), "schedule search", progress) as tick:
        for _ in range(trials):
            tr = study.ask(dists)
            # rounded, so that the JSON and the episode keys hold the numbers that ran
            kw = {"delays": [round(tr.params[f"delay{i}"], 3) for i in range(n_doors)],
                  "initial": [round(tr.params[f"initial{i}"], 3) for i in range(n_doors)]}
            eps = evaluate_episodes([(env_kwargs, ("schedule", kw), s) for s in sel], on_episode=tick, **where)
            st = summarize(eps)
            finished = st["J"] is not None and not st["n_unfinished"]
            censored = [e["flow_censored"] for e in eps if e.get("flow_censored") is not None]
            study.tell(tr, st["J"] if finished else (sum(censored) / len(censored) if censored else 0.0))
            table.append({**kw, "J": st["J"], "J_ci": st["J_ci"], "n_unfinished": st["n_unfinished"]})
    ok = [r for r in table if r["J"] is not None and not r["n_unfinished"]]
    if not ok:
        raise ValueError("no schedule finished on every selection seed; raise --door-time-limit")
    best = max(ok, key=lambda r: r["J"])  # the first of equal J
    return {"delays": best["delays"], "initial": best["initial"], "seeds": sel, "trials": trials,
            "episodes": trials * len(sel), "max_delay": float(max_delay), "table": table}


def _compare_doors_per_door(env_kwargs: dict, n_doors: int, *, controllers: Sequence[str], seeds: int,
                            select_seeds: int, levels: Sequence[float] | None, openings: Sequence[float] | None,
                            threshold: dict | None, ppo_model, progress: bool, t0: float,
                            schedule: dict | None = None, **where: Any) -> dict:
    """:func:`compare_doors` for a scene without a single door width (see there). ``schedule``:
    ``{"trials", "max_delay", "seed"}`` of the ``schedule`` controller's search (:func:`select_schedule`)."""
    schedule = {"trials": 60, "max_delay": 10.0, **(schedule or {})}
    from .config import DEFAULT_STATIC_LEVELS

    fresh = list(range(DOOR_COMPARE_SEED_BASE, DOOR_COMPARE_SEED_BASE + seeds))
    _check_disjoint_seeds(list(range(select_seeds)), fresh)
    out: dict[str, Any] = {"env": env_kwargs, "seeds": fresh, "n_doors": n_doors}
    th = dict(threshold or {})
    init = th.pop("initial", "best-static")
    needs_static = "best-static" in controllers or ("density-threshold" in controllers and init == "best-static")
    if openings is not None:
        if len(openings) != n_doors:
            raise ValueError(f"best_static_openings must be {n_doors} openings (one per door), got {len(openings)}")
        openings = [float(v) for v in openings]
    elif needs_static:
        # selection seeds: training crowds' range [0, DOOR_EVAL_SEED_BASE), never an evaluation seed
        sel = list(range(select_seeds))
        chosen = select_static_openings(env_kwargs, n_doors, list(levels or DEFAULT_STATIC_LEVELS), sel,
                                        progress=progress, **where)
        openings = chosen["openings"]
        out["best_static_selection"] = chosen
    out["best_static_openings"] = openings
    specs: dict[str, tuple[str, dict]] = {}
    for c in controllers:
        if c == "always-open":
            specs[c] = ("always-open", {})
        elif c == "best-static":
            specs[c] = ("best-static", {"opening": list(openings)})
        elif c == "density-threshold":
            if init == "best-static":
                if openings is None:
                    raise ValueError("--threshold-initial best-static needs the best-static controller or "
                                     "--best-static-openings")
                start: Any = list(openings)
            elif init == "open":
                start = None
            else:
                start = float(init)
            specs[c] = ("density-threshold-per-door", {**th, "initial": start})
        elif c == "schedule":
            sel = list(range(select_seeds))
            chosen = select_schedule(env_kwargs, n_doors, schedule["trials"], sel, schedule["max_delay"],
                                     seed=schedule.get("seed", 0), progress=progress, **where)
            out["schedule_selection"] = chosen
            specs[c] = ("schedule", {"delays": chosen["delays"], "initial": chosen["initial"]})
        elif c == "ppo":
            specs.update(_ppo_specs(ppo_model, env_kwargs, fresh))
    return _door_table(out, env_kwargs, specs, fresh, progress, t0, **where)


def _lost_crowds(eps: Sequence[dict], base: Sequence[dict]) -> int:
    """The crowds on which ``eps`` did not finish and the best static opening did."""
    fin = {e["seed"] for e in base if e["finished"]}
    return sum(1 for e in eps if e["seed"] in fin and not e["finished"])


def _pooled_row(name: str, per_model: Sequence[Sequence[dict]], base: Sequence[dict] | None) -> dict:
    """One row for several trained models (training seeds) on the same fresh seeds: means with the
    two-level interval of :func:`two_level_ci` (which model training found, which crowds), and the
    paired differences against ``base`` the same way. A crowd on which any model left J (or t_e)
    undefined (unfinished) is left out for every model, so each column is one crowd; ``n`` counts
    the values used."""
    seeds = [e["seed"] for e in per_model[0]]
    if any([e["seed"] for e in eps] != seeds for eps in per_model):
        raise ValueError("the pooled models must be played on the same crowds in the same order")

    def mat(key):
        return [[e[key] for e in eps] for eps in per_model]

    def two(values):
        a = [[math.nan if v is None else float(v) for v in row] for row in values]
        m, ci = two_level_ci(a)
        used = sum(1 for j in range(len(seeds)) if all(math.isfinite(r[j]) for r in a)) * len(a)
        return m, ci, used

    row: dict[str, Any] = {"controller": name, "spec": {"models": len(per_model)},
                           "n": sum(len(e) for e in per_model),
                           "n_unfinished": sum(1 for eps in per_model for e in eps if not e["finished"]),
                           "n_errors": sum(1 for eps in per_model for e in eps if e.get("error"))}
    for key, src in (("J", "flow"), ("t_e", "t_e"), ("overlap", "mean_overlap"), ("return", "return"),
                     ("rho", "mean_inner_density"), ("opening", "mean_opening")):
        row[key], row[f"{key}_ci"], _ = two(mat(src))
    if base is not None:
        bs = {e["seed"]: e for e in base}
        for out_key, src in (("dJ_vs_best_static", "flow"), ("dJ_censored_vs_best_static", "flow_censored"),
                             ("dt_e_vs_best_static", "t_e"), ("doverlap_vs_best_static", "mean_overlap")):
            diffs = [[None if e.get(src) is None or e["seed"] not in bs or bs[e["seed"]].get(src) is None
                      else e[src] - bs[e["seed"]][src] for e in eps] for eps in per_model]
            m, ci, n = two(diffs)
            row[out_key] = {"mean": m, "ci": ci, "n": n}
        row["unfinished_where_best_static_finished"] = sum(_lost_crowds(eps, base) for eps in per_model)
    return row


@contextlib.contextmanager
def _episode_bar(total: int, desc: str, progress: bool):
    """A tqdm bar over door episodes (stored ones count at once), or a no-op."""
    if not progress:
        yield None
        return
    from tqdm.auto import tqdm

    with tqdm(total=total, desc=desc, unit="episode", file=sys.stderr, dynamic_ncols=True) as bar:
        yield lambda _ep: bar.update()


def episode_store_of(store) -> Path | None:
    """The door episodes' store beside the results store ``store`` (a path or a
    :class:`~evacgym.runs.store.ResultStore`): ``runs.sqlite`` -> ``runs.episodes.sqlite``."""
    path = getattr(store, "path", store)
    if path is None:
        return None
    path = Path(path)
    return path.with_name(f"{path.stem}.episodes.sqlite")


def _where(executor) -> dict:
    """Run door episodes where the design simulations run (same pool or Dask client)."""
    from ...runs.executors import DaskExecutor, PersistentLocalExecutor

    if isinstance(executor, PersistentLocalExecutor):
        return {"pool": executor._get()}
    if isinstance(executor, DaskExecutor):
        return {"client": executor.client}
    return {"workers": 0}


# ------------------------------------------------------------------------------- summaries
def design_summary(by_layout: dict, reps: int = 2000) -> dict:
    """Across layouts, per searcher and budget fraction: how close the re-evaluated designs come to the
    grid optimum, with ``rliable``'s aggregate statistics.

    * **score** of a run: its design's re-evaluated ``J`` over the grid optimum's (both on the same
      fresh seeds); **regret** ``1 − score``. Aggregates: the interquartile mean over all runs (searcher
      seeds × layouts) and the mean, each with a 95 % stratified-bootstrap interval (strata: layouts),
      :func:`evacgym.runs.stats.stratified_bootstrap_ci`.
    * **within CI**: a run's re-evaluated ``J`` is at least the lower end of the grid optimum's 95 %
      interval.
    * With absolute budgets (``budget_unit`` ``"designs"``) the curves are keyed by ``designs`` instead
      of ``fraction``, and where a family has no reference grid the optimum is the best re-evaluated
      recommendation by ``J`` over every searcher (:func:`best_found`). ``budget_to_ci``: per searcher and layout, the smallest budget from which on the
      searcher's mean re-evaluated ``J`` (over its seeds) stays within the optimum's interval
      (``budget_to_ci_all``: every seed's does), as simulations and as a fraction of the full grid's
      simulations (``52 · k``) and of the reference grid's (``52 · reference seeds``).
    """
    import numpy as np

    from ...runs.stats import stratified_bootstrap_ci

    layouts = list(by_layout)
    searchers = list(dict.fromkeys(n for res in by_layout.values() for n in res["searchers"]))
    absolute = all(res.get("budget_unit") == "designs" for res in by_layout.values())
    axis = "designs" if absolute else "fraction"

    def x_of(r: dict):
        return r["designs"] if absolute else round(r["fraction"], 9)

    fractions = sorted({x_of(r) for res in by_layout.values() for r in res["table"]})
    ci_rows, curves = [], []
    for layout in layouts:
        res = by_layout[layout]
        opt = _optimum(res)
        lo = opt["J"] - (opt["J_ci"] or 0.0)
        pr = res["problem"]
        sizes = [len(v) for v in pr["lattice"].values()] if "lattice" in pr else [len(pr["d_grid"]), len(pr["w_grid"])]
        ref_sims = len(res["reference"]["seeds"]) * math.prod(sizes)
        for name in searchers:
            rows = sorted((r for r in res["table"] if r["searcher"] == name), key=lambda r: r["budget"])
            if not rows:
                continue
            ok_mean = [r["J"] is not None and r["J"] >= lo for r in rows]
            ok_all = [all(x["J"] is not None and x["J"] >= lo for x in r["runs"]) for r in rows]

            def first_stay(ok):
                for i in range(len(ok)):
                    if all(ok[i:]):
                        return rows[i]["budget"]
                return None

            rec = {"layout": layout, "searcher": name, "optimum_J": opt["J"], "optimum_ci_low": lo,
                   "grid_budget": res["grid_budget"], "reference_simulations": ref_sims,
                   "within_ci": {str(r["budget"]): sum(1 for x in r["runs"] if x["J"] is not None and x["J"] >= lo)
                                 / len(r["runs"]) for r in rows}}
            for key, ok in (("budget_to_ci", ok_mean), ("budget_to_ci_all", ok_all)):
                b = first_stay(ok)
                rec[key] = b
                rec[f"{key}_fraction"] = None if b is None else b / res["grid_budget"]
                rec[f"{key}_fraction_of_reference"] = None if b is None or not ref_sims else b / ref_sims
                if absolute:
                    rec[f"{key}_designs"] = None if b is None else b // pr["k"]
            ci_rows.append(rec)
    for name in searchers:
        for f in fractions:
            strata, within = [], []
            for layout in layouts:
                res = by_layout[layout]
                opt = _optimum(res)
                lo = opt["J"] - (opt["J_ci"] or 0.0)
                row = next((r for r in res["table"] if r["searcher"] == name and abs(x_of(r) - f) < 1e-6), None)
                if row is None:
                    continue
                strata.append([x["J"] / opt["J"] for x in row["runs"] if x["J"] is not None])
                within += [x["J"] is not None and x["J"] >= lo for x in row["runs"]]
            strata = [g for g in strata if g]
            if not strata:
                continue
            rec = {"searcher": name, axis: f, "n_runs": sum(len(g) for g in strata),
                   "within_ci": float(np.mean(within))}
            for stat, fn in (("iqm", None), ("mean", np.mean)):
                kw = {} if fn is None else {"statistic": lambda a: float(np.mean(a))}
                m, l, h = stratified_bootstrap_ci(strata, reps=reps, seed=0, **kw)
                rec[f"score_{stat}"], rec[f"score_{stat}_ci"] = m, [l, h]
            curves.append(rec)
    out = {"layouts": layouts, "searchers": searchers, "fractions": fractions, "budget_to_ci": ci_rows,
           "curves": curves, "bootstrap_reps": reps}
    if absolute:
        out = {"layouts": layouts, "searchers": searchers, "budget_unit": "designs", "designs": fractions,
               "optimum": {lay: "reference" if "J_optimum" in by_layout[lay]["reference"] else "best found"
                           for lay in layouts},
               "budget_to_ci": ci_rows, "curves": curves, "bootstrap_reps": reps}
    return out


def _optimum(res: dict) -> dict:
    """The optimum a layout's runs are scored against: the reference grid's best by ``J``, re-evaluated,
    or (no reference) the best re-evaluated recommendation by ``J`` (:func:`best_found`)."""
    ref = res["reference"]
    if "J_optimum" in ref:
        return ref["J_optimum"]["reeval"]
    best = (res.get("best_found") or {}).get("by_J")
    if best is None:
        raise ValueError("design_summary: a layout has neither a reference grid nor a re-evaluated recommendation")
    return best.get("confirmed", best)

