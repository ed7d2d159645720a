"""The flow–overlap front of a design family (``evacgym frontier``, issue 25 item 2).

The design env's reward weighs flow against overlap with one pair of weights
(:func:`evacgym.envs.rewards.design_reward`); a designer wants the trade-off. For each family
(``--family``, any registered family with design parameters, ``Design-v0``'s box), Optuna's
multi-objective samplers (``nsga2``: NSGA-II, ``motpe``: multi-objective TPE) maximise the mean flow
``J`` [p/s] and minimise the mean overlap ``O`` [m] of each design over ``k`` initial conditions
drawn from ``range(seed_pool)`` (as the searchers of :mod:`evacgym.agents.searchers` draw them),
``--sampler-seeds`` seeds each, at the budgets ``--budgets`` (numbers of designs; an anytime run to
the largest, its first ``n`` designs are its run at budget ``n``).

At each budget a run's *front* is its non-dominated designs in the search. Every front design is then
**re-evaluated on fresh initial conditions** ``REEVAL_SEED_BASE + i``, which no search saw (asserted),
all on the same seeds. A run's **hypervolume** at a budget is the area its re-evaluated front points
dominate up to the reference point ``(J = 0, O = O_ref)``, ``O_ref`` = 1.1 × the largest re-evaluated
overlap of any design of the family in the study (stated in the JSON): one number per run, then a
mean with a 95 % t interval over the sampler seeds per sampler and budget. The *pooled front* is the
non-dominated set of every re-evaluated front design at the largest budget.

The **weighted-sum optimum** of the design env: a single-objective searcher (``--weighted``, default
``tpe``) maximises the env's reward (``flow_weight``, ``overlap_weight``) with the same budget and
seeds; its recommendation, re-evaluated on the fresh seeds, is marked on the front, with whether the
pooled front dominates it. The front point of highest re-evaluated reward is reported too.

Everything simulated goes through one :class:`~evacgym.agents.design_problem.DesignEvaluator` with a
results store (default ``OUT/runs.sqlite``): the samplers are seeded, so a rerun asks for the same
designs and simulates nothing. :func:`run` computes (writing only the store); :mod:`.report` writes
``frontier.json``, ``frontier.md`` and ``frontier.png`` atomically.
"""

from __future__ import annotations

import math
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

__all__ = ["Config", "SAMPLERS", "run", "front_of", "hypervolume_2d", "run_front"]

#: sampler name -> what it is
SAMPLERS = {"nsga2": "NSGA-II (optuna.samplers.NSGAIISampler)",
            "motpe": "multi-objective TPE (optuna.samplers.TPESampler)"}


@dataclass(frozen=True)
class Config:
    """The settings of ``evacgym frontier`` (field = flag; units: ``vd`` m/s, ``dt``/``time_limit`` s)."""

    family: str = "free-vestibule"
    out: str = "runs/frontier"
    workers: int | None = None
    scheduler: str | None = None
    store: str | None = None
    no_progress: bool = False
    n_agents: int = 200
    vd: float = 6.0
    dt: float | None = None
    time_limit: float = 60.0
    k: int = 2
    seed_pool: int = 10
    resolution: float = 0.0
    overlap_weight: float = 0.5
    flow_weight: float = 1.0
    samplers: str = "nsga2,motpe"
    budgets: str = "100,300,1000"
    sampler_seeds: int = 3
    seed: int = 0
    batch: int = 10
    population: int = 20
    reeval_seeds: int = 10
    weighted: str = "tpe"
    command_line: str | None = None

    def __post_init__(self) -> None:
        from ..._checks import integer
        from ..compare.config import design_families, parse_budgets, parse_list

        parse_list("--family", self.family, design_families())
        parse_list("--samplers", self.samplers, tuple(SAMPLERS))
        unit, _ = parse_budgets(self.budgets)
        if unit != "designs":
            raise ValueError(f"--budgets must be whole numbers of designs >= 2 (a front has no full grid), "
                             f"got {self.budgets!r}")
        for name, low in (("n_agents", 1), ("k", 1), ("seed_pool", 1), ("seed", 0), ("sampler_seeds", 1),
                          ("batch", 1), ("reeval_seeds", 2), ("population", 2)):
            integer("--" + name.replace("_", "-"), getattr(self, name), low)
        if self.workers is not None:
            integer("--workers", self.workers, 0)
        if self.weighted not in ("none", "random", "cma", "tpe", "gp"):
            raise ValueError(f"--weighted must be one of none, random, cma, tpe, gp, got {self.weighted!r}")
        if not (self.resolution == 0 or 0 < self.resolution <= 12):
            raise ValueError(f"--resolution must be 0 (continuous) or in (0, 12], got {self.resolution}")

    @property
    def families(self) -> list[str]:
        from ..compare.config import design_families, parse_list

        return parse_list("--family", self.family, design_families())

    @property
    def sampler_list(self) -> list[str]:
        from ..compare.config import parse_list

        return parse_list("--samplers", self.samplers, tuple(SAMPLERS))

    @property
    def budget_list(self) -> list[int]:
        from ..compare.config import parse_budgets

        return sorted({int(v) for v in parse_budgets(self.budgets)[1]})

    def record(self) -> dict:
        args = {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "command_line"}
        return {"command": self.command_line, "args": {"command": "frontier", **args}}


# ------------------------------------------------------------------------------------ geometry
def front_of(points: Sequence[tuple[float, float]]) -> list[int]:
    """Indices of the non-dominated points of ``(J, O)`` pairs (maximise ``J``, minimise ``O``), sorted
    by ``O`` ascending; of equal points the first is kept."""
    idx = sorted(range(len(points)), key=lambda i: (points[i][1], -points[i][0], i))
    out, best_j = [], -math.inf
    for i in idx:
        if points[i][0] > best_j:
            out.append(i)
            best_j = points[i][0]
    return out


def hypervolume_2d(points: Sequence[tuple[float, float]], ref: tuple[float, float]) -> float:
    """The area dominated by ``(J, O)`` points (maximise ``J``, minimise ``O``) up to the reference point
    ``ref = (J_ref, O_ref)`` [p/s · m]; points not better than ``ref`` in both add nothing."""
    jr, orf = float(ref[0]), float(ref[1])
    pts = sorted(((float(j), float(o)) for j, o in points if j > jr and o < orf), key=lambda p: (-p[0], p[1]))
    hv, prev_o = 0.0, orf
    for j, o in pts:  # J descending: each point adds the strip below the previous best overlap
        if o < prev_o:
            hv += (j - jr) * (prev_o - o)
            prev_o = o
    return hv


# ------------------------------------------------------------------------------------ the search
def _sampler(name: str, seed: int, population: int):
    import optuna

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # experimental options
        if name == "nsga2":
            return optuna.samplers.NSGAIISampler(seed=seed, population_size=int(population))
        return optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True)


def run_front(problem, evaluator, sampler: str, seed: int, budgets: Sequence[int], *, batch: int,
              population: int) -> dict:
    """One multi-objective run to ``max(budgets)`` designs; returns its history (design, in-search ``J``
    and ``O``, seeds) and the in-search front's indices at each budget."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(directions=["maximize", "minimize"], sampler=_sampler(sampler, seed, population))
    dist = {f"a{i}": optuna.distributions.FloatDistribution(-1.0, 1.0) for i in range(problem.dim)}
    rng = np.random.default_rng([seed, 0xD5])  # as the single-objective searchers draw seeds
    history: list[dict] = []
    fronts: dict[str, list[int]] = {}
    top = max(budgets)
    while len(history) < top:
        nxt = min(b for b in budgets if b > len(history))
        n = min(batch, nxt - len(history))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            trials = [study.ask(dist) for _ in range(n)]
        designs = [problem.clip(*problem.to_design([t.params[a] for a in dist])) for t in trials]
        seeds = [[int(x) for x in rng.choice(problem.seed_pool, size=problem.k, replace=False)] for _ in trials]
        evs = evaluator.evaluate_many([(x, s) for x, s in zip(designs, seeds)])
        for t, x, s, e in zip(trials, designs, seeds, evs):
            study.tell(t, [e.flow, e.mean_overlap])
            history.append({"design": list(x), "J": e.flow, "overlap": e.mean_overlap, "reward": e.reward,
                            "seeds": s})
        if len(history) in budgets:
            pts = [(h["J"], h["overlap"]) for h in history]
            fronts[str(len(history))] = front_of(pts)
    return {"sampler": sampler, "seed": seed, "history": history, "fronts": fronts}


def run(config: Config, executor=None, *, store=None, progress: bool | None = None) -> dict[str, Any]:
    """The study of ``config`` (see the module doc): ``{"config", "families": {family: ...}}``."""
    from ...agents.design_problem import REEVAL_SEED_BASE, DesignEvaluator, DesignProblem
    from ...agents.searchers import make_searcher, run_searches
    from ...runs.executors import make_search_executor

    progress = not config.no_progress if progress is None else bool(progress)
    if store is None:
        store = Path(config.store) if config.store else Path(config.out) / "runs.sqlite"
    if isinstance(store, (str, Path)):
        Path(store).parent.mkdir(parents=True, exist_ok=True)
    close = None
    if executor is None:
        executor, close = make_search_executor(config.workers, config.scheduler)
    budgets = config.budget_list
    result: dict[str, Any] = {"config": config.record(), "families": {}}
    from ...sfm.readings import task_reading  # the paper's reading on the paper's families, as compare

    try:
        for fam in config.families:
            t0 = time.perf_counter()
            problem = DesignProblem(family=fam, n_agents=config.n_agents, v_d=config.vd, dt=config.dt,
                                    time_limit=config.time_limit, k=config.k, seed_pool=config.seed_pool,
                                    overlap_weight=config.overlap_weight, flow_weight=config.flow_weight,
                                    resolution=config.resolution or None, reading=task_reading(fam))
            with DesignEvaluator(problem, executor, store=store) as ev:
                runs = []
                for name in config.sampler_list:
                    for s in range(config.seed, config.seed + config.sampler_seeds):
                        if progress:
                            print(f"== front {fam}: {name} seed {s}, {max(budgets)} designs", file=sys.stderr,
                                  flush=True)
                        runs.append(run_front(problem, ev, name, s, budgets, batch=config.batch,
                                              population=config.population))
                weighted = []
                if config.weighted != "none":
                    if progress:
                        print(f"== weighted-sum optimum {fam}: {config.weighted}", file=sys.stderr, flush=True)
                    kw = {} if config.weighted == "cma" else {"batch": config.batch}
                    jobs = [(make_searcher(config.weighted, problem, s, **kw), max(budgets) * problem.k)
                            for s in range(config.seed, config.seed + config.sampler_seeds)]
                    weighted = run_searches(jobs, ev, parallel=config.batch)
                result["families"][fam] = _reevaluate(problem, ev, runs, weighted, budgets, config, REEVAL_SEED_BASE)
                result["families"][fam]["wall_s"] = time.perf_counter() - t0
    finally:
        if close is not None:
            close()
    return result


def _reevaluate(problem, ev, runs: list[dict], weighted: list, budgets: Sequence[int], config: Config,
                base: int) -> dict:
    """Re-evaluate every front design and the weighted-sum optimum on fresh seeds; hypervolumes."""
    from ...runs.stats import mean_ci

    fresh = list(range(base, base + config.reeval_seeds))
    seen = {s for r in runs for h in r["history"] for s in h["seeds"]}
    seen |= {s for w in weighted for s in w.seeds_seen}
    assert not seen & set(fresh), "re-evaluation seeds overlap seeds seen during the search"
    designs = sorted({tuple(r["history"][i]["design"]) for r in runs for f in r["fronts"].values() for i in f}
                     | {tuple(w.design) for w in weighted})
    executed = ev.runs_executed
    evs = dict(zip(designs, ev.evaluate_many([(x, fresh) for x in designs])))

    def point(x) -> dict:
        e = evs[tuple(x)]
        j, o, r = mean_ci(e.flows), mean_ci(e.overlaps), mean_ci(e.rewards)
        return {**problem.design_fields(x), "J": j["mean"], "J_ci": j["ci"], "overlap": o["mean"],
                "overlap_ci": o["ci"], "reward": r["mean"], "reward_ci": r["ci"]}

    o_ref = 1.1 * max(float(np.mean(e.overlaps)) for e in evs.values())
    o_ref = o_ref if o_ref > 0 else 1e-3
    ref = (0.0, o_ref)
    per_run = []
    for r in runs:
        rec = {"sampler": r["sampler"], "seed": r["seed"], "hypervolume": {}, "front": {},
               "history": r["history"]}
        for b, idx in r["fronts"].items():
            pts = [point(r["history"][i]["design"]) for i in idx]
            rec["front"][b] = pts
            rec["hypervolume"][b] = hypervolume_2d([(p["J"], p["overlap"]) for p in pts], ref)
        per_run.append(rec)
    table = []
    for name in config.sampler_list:
        for b in budgets:
            hv = [r["hypervolume"][str(b)] for r in per_run if r["sampler"] == name]
            c = mean_ci(hv)
            table.append({"sampler": name, "designs": b, "simulations": b * problem.k, "hypervolume": c["mean"],
                          "hypervolume_ci": c["ci"], "runs": len(hv),
                          "front_size": float(np.mean([len(r["front"][str(b)]) for r in per_run
                                                       if r["sampler"] == name]))})
    top = str(max(budgets))
    pool = [p for r in per_run for p in r["front"][top]]
    uniq = list({json_key(p): p for p in pool}.values())
    pooled = [uniq[i] for i in front_of([(p["J"], p["overlap"]) for p in uniq])]
    out: dict[str, Any] = {
        "problem": problem.to_dict(), "budgets": list(budgets), "samplers": config.sampler_list,
        "sampler_seeds": config.sampler_seeds, "reeval": {"seeds": fresh},
        "reference_point": {"J": 0.0, "overlap": o_ref,
                            "rule": "J = 0 p/s; overlap = 1.1 x the largest re-evaluated mean overlap"},
        "table": table, "runs": per_run, "pooled_front": pooled,
        "pooled_hypervolume": hypervolume_2d([(p["J"], p["overlap"]) for p in pooled], ref),
        "best_reward_on_front": max(pooled, key=lambda p: p["reward"]) if pooled else None,
        "reeval_simulations_executed": ev.runs_executed - executed, "simulations_executed": ev.runs_executed,
    }
    if problem.reference is not None and evs:
        e0 = next(iter(evs.values()))
        out["reeval"]["no_vestibule"] = {"J": e0.ref_flow, "overlap": e0.ref_overlap}
    if weighted:
        wpts = [{**point(w.design), "seed": w.seed} for w in weighted]
        for p in wpts:
            p["dominated_by_front"] = any(q["J"] >= p["J"] and q["overlap"] <= p["overlap"]
                                          and (q["J"] > p["J"] or q["overlap"] < p["overlap"]) for q in pooled)
        out["weighted"] = {"searcher": config.weighted, "designs": max(budgets), "points": wpts,
                           "reward": (f"{problem.flow_weight:g}·(J/J₀ − 1) − {problem.overlap_weight:g}·(O/O₀ − 1)"
                                      if problem.reference is not None else
                                      f"{problem.flow_weight:g}·J − {problem.overlap_weight:g}·O/D")}
    return out


def json_key(p: dict) -> str:
    """A design record's identity (its parameter values)."""
    return repr(p.get("design", (p.get("d"), p.get("w"))))
