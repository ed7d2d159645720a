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

Outputs (``--out``, each written atomically after every method, so an interrupted study leaves
the methods done so far): ``contextual.json``, ``contextual.md``, ``contextual.png``; every run
is in ``OUT/runs.sqlite`` (a rerun resumes from it); the trained surrogate is in
``contextual.json`` (``methods.surrogate.policy``, :meth:`SurrogatePolicy.from_dict`).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..._cliargs import int_arg, real_arg, step_arg
from ..._seeds import TRAIN_SEED_BASE
from ...runs.cache import CachedRuns
from ...runs.sweep import Task

__all__ = ["add_arguments", "run", "contextual_study", "test_contexts", "training_points", "bootstrap_regret",
           "TRAIN_SEED_BASE", "COARSE_D", "COARSE_W", "METHODS"]

COARSE_D = (2.0, 3.0, 4.0, 5.0)
COARSE_W = (2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0)
METHODS = ("surrogate", "ppo", "grid", "cma", "tpe")
VD_LIMITS = (1.0, 6.0)   # the env's v_d_bounds
N_LIMITS = (10, 600)     # the env's n_agents_bounds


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
        return self.task(v_d, n, None, 4.0, seed, layout="none")  # the exit door, DS = 4 D (as DesignEvaluator)


def _effective_flow(row: dict, time_limit: float) -> float:
    from ...envs.rewards import effective_flow

    return float(effective_flow(row.get("flow"), bool(row.get("finished")), row.get("evacuated"), time_limit,
                                ok=row.get("status") == "ok"))


# ------------------------------------------------------------------------------------ the study
def contextual_study(*, executor, store, layout: str = "one-door", vd_range=(1.0, 6.0), n_range=(100, 600),
                     n_test: int = 6, budget: int = 240, methods: Sequence[str] = METHODS, reference_seeds: int = 3,
                     reeval_seeds: int = 5, dt: float | None = None, time_limit: float = 100.0, seed: int = 0,
                     bootstrap: int = 2000, ppo_envs: int = 4, batch: int = 4, progress: bool = True,
                     on_update=None) -> dict:
    """Run the study (see the module doc); returns a JSON-ready dict. ``on_update(result)`` is called
    after the reference and after each method (the outputs are written there)."""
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
        if r.get("wall_time_s") is not None and r.get("layout") != "none":
            walls.setdefault(int(r["n_agents"]) // 50 * 50, []).append(float(r["wall_time_s"]))
    result["run_wall_s_by_n"] = {f"{k}-{k + 49}": {"runs": len(v), "median": float(np.median(v)),
                                                   "max": float(np.max(v))} for k, v in sorted(walls.items())}
    result["wall_s"] = time.perf_counter() - t0
    result["simulations_executed"] = sims.executed
    result["simulations_total"] = len({k for k in sims.rows})
    return result


# ------------------------------------------------------------------------------------ outputs
def _pct(x) -> str:
    return "–" if x is None else f"{100 * x:+.1f} %"


def markdown(res: dict) -> str:
    t = res["task"]
    lines = ["## Contextual design benchmark", "",
             f"Layout {t['layout']}, contexts v_d ∈ [{t['vd_range'][0]:g}, {t['vd_range'][1]:g}] m/s × "
             f"N ∈ [{t['n_range'][0]:g}, {t['n_range'][1]:g}], objective J (overlap weight 0), dt = {t['dt']:g} s, "
             f"time limit {t['time_limit']:g} s. Budget S = {res['budget']} simulations per method "
             f"({res['per_context_budget']} per test context for the per-context searches). "
             f"{res['n_test']} held-out test contexts; reference = coarse grid {len(res['coarse_grid']['d'])} × "
             f"{len(res['coarse_grid']['w'])} on {len(res['reference_seeds'])} seeds; every chosen design re-evaluated "
             f"on {len(res['fresh_seeds'])} fresh seeds ({res['fresh_seeds'][0]}…), paired.", ""]
    if res.get("methods"):
        lines += ["| method | mean regret [95 % CI] | contexts within 5 % | mean overlap [m] | training sims | "
                  "test-time sims |", "|---|---|---|---|---|---|"]
        for name in res["method_order"]:
            m = res["methods"].get(name)
            if m is None:
                lines.append(f"| {name} | not run | | | | |")
                continue
            if "skipped" in m:
                lines.append(f"| {name} | skipped: {m['skipped']} | | | | |")
                continue
            lo, hi = m["regret_ci"]
            n_in = round(m["within_5pct"] * res["n_test"])
            lines.append(f"| {name} | {_pct(m['regret'])} [{_pct(lo)}, {_pct(hi)}] | {n_in}/{res['n_test']} | "
                         f"{m['overlap']:.4f} | {m['train_simulations']} | {m['test_simulations']} |")
        lines.append("")
    lines += ["Per test context (fresh-seed mean J [p/s]; regret relative to the grid optimum's J*):", ""]
    names = [n for n in res["method_order"] if n in res["methods"] and "skipped" not in res["methods"][n]]
    head = "| " + " | ".join(["v_d [m/s]", "N", "J0 (no vestibule)", "grid optimum (d, w): J*"]
                             + [f"{n}: (d, w) J, regret" for n in names]) + " |"
    lines += [head, "|" + "---|" * (4 + len(names))]
    for i, r in enumerate(res["reference"]):
        f = r.get("fresh", {})
        cells = [f"{r['context'][0]:g}", f"{r['context'][1]}", f"{f.get('J0', float('nan')):.2f}",
                 f"({r['optimum'][0]:g}, {r['optimum'][1]:g}): {f.get('J', float('nan')):.2f}"]
        for n in names:
            p = res["methods"][n]["per_context"][i]
            cells.append(f"({p['design'][0]:.2f}, {p['design'][1]:.2f}) {p['J']:.2f}, {_pct(p['regret'])}")
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    if "run_wall_s_by_n" in res:
        lines += ["Wall time per run (vestibule runs, this machine): " + "; ".join(
            f"N {k}: median {v['median']:.1f} s, max {v['max']:.1f} s ({v['runs']} runs)"
            for k, v in res["run_wall_s_by_n"].items()), ""]
    lines.append(f"Simulations executed by this invocation: {res.get('simulations_executed')} "
                 f"(cache misses); wall {res.get('wall_s', 0):.0f} s.")
    return "\n".join(lines) + "\n"


def plot(res: dict, path: Path) -> None:
    """``contextual.png``: mean regret ± bootstrap CI per method, and regret per test context."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..._fileio import atomic_savefig

    names = [n for n in res["method_order"] if n in res.get("methods", {}) and "skipped" not in res["methods"][n]]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(13, 4.4))
    for i, n in enumerate(names):
        m = res["methods"][n]
        lo, hi = m["regret_ci"]
        a1.errorbar([i], [100 * m["regret"]], yerr=[[100 * (m["regret"] - lo)], [100 * (hi - m["regret"])]],
                    fmt="o", capsize=5)
    a1.axhline(5, ls="--", c="grey", lw=0.8)
    a1.axhline(0, c="k", lw=0.5)
    a1.set_xticks(range(len(names)), names)
    a1.set_ylabel("mean relative regret [% of J*]")
    a1.set_title(f"S = {res['budget']} simulations per method; bootstrap 95 % CI")
    labels = [f"{r['context'][0]:g} m/s\nN={r['context'][1]}" for r in res["reference"]]
    width = 0.8 / max(1, len(names))
    for i, n in enumerate(names):
        per = [100 * p["regret"] for p in res["methods"][n]["per_context"]]
        a2.bar(np.arange(len(per)) + (i - (len(names) - 1) / 2) * width, per, width, label=n)
    a2.axhline(5, ls="--", c="grey", lw=0.8)
    a2.axhline(0, c="k", lw=0.5)
    a2.set_xticks(range(len(labels)), labels, fontsize=8)
    a2.set_ylabel("regret per test context [%]")
    if names:
        a2.legend(fontsize=8)
    a2.set_title("per held-out context (fresh seeds)")
    fig.tight_layout()
    atomic_savefig(fig, path)


# ------------------------------------------------------------------------------------ CLI
def _range(flag: str, text: str, limits, integral: bool):
    lo_l, hi_l = limits
    what = "integers" if integral else "numbers"
    msg = f"{flag} must be two {what} LOW,HIGH with {lo_l:g} <= LOW < HIGH <= {hi_l:g}, got {text!r}"
    parts = [x.strip() for x in str(text).split(",")]
    if len(parts) != 2:
        raise ValueError(msg)
    try:
        vals = [int(x) if integral else float(x) for x in parts]
    except ValueError:
        raise ValueError(msg) from None
    if not all(math.isfinite(v) for v in vals) or not (lo_l <= vals[0] < vals[1] <= hi_l):
        raise ValueError(msg)
    return tuple(vals)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="runs/contextual", help="output folder (default runs/contextual)")
    p.add_argument("--workers", type=int_arg(0, 1024), default=2,
                   help="local worker processes (default 2; 0: this process, batches on all cores)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address, or 'local' for a LocalCluster")
    p.add_argument("--store", default=None, help="results store (default OUT/runs.sqlite); reruns resume from it")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--layout", default="one-door", choices=["one-door", "two-door"])
    p.add_argument("--vd-range", default="1,6", help="context box of the desired speed [m/s], LOW,HIGH within [1, 6] (1,6)")
    p.add_argument("--n-range", default="100,600", help="context box of the number of agents, LOW,HIGH within [10, 600] (100,600)")
    p.add_argument("--test-contexts", type=int_arg(1, 100), default=6, help="held-out test contexts (6)")
    p.add_argument("--budget", type=int_arg(1, 100_000), default=240,
                   help="simulations per method S (240); per-context searches get S // test-contexts each")
    p.add_argument("--methods", default=",".join(METHODS), help=f"subset of {','.join(METHODS)} (run in this order)")
    p.add_argument("--reference-seeds", type=int_arg(1, 30), default=3, help="seeds of the reference grid (3)")
    p.add_argument("--reeval-seeds", type=int_arg(1, 1000), default=5, help="fresh seeds of the re-evaluation (5)")
    p.add_argument("--dt", type=step_arg(), default=None,
                   help="engine step [s], dividing the 0.5 s sample interval (default: the engine's)")
    p.add_argument("--time-limit", type=real_arg(0, 1e5, low_open=True, unit="s"), default=100.0,
                   help="simulated time limit per run [s] (100)")
    p.add_argument("--seed", type=int_arg(0, 2**31 - 1), default=0, help="seed of contexts, training points, methods (0)")
    p.add_argument("--bootstrap", type=int_arg(100, 1_000_000), default=2000, help="bootstrap replicates (2000)")
    p.add_argument("--ppo-envs", type=int_arg(1, 64), default=4, help="PPO episodes per rollout step (4)")
    p.add_argument("--batch", type=int_arg(1, 64), default=4, help="TPE trials per batch (4)")


def run(args: argparse.Namespace) -> int:
    from ..._fileio import atomic_write_text
    from ...training.train_design import write_json
    from ...runs.executors import make_search_executor
    from ...runs.store import ResultStore

    vd_range = _range("--vd-range", args.vd_range, VD_LIMITS, False)
    n_range = _range("--n-range", args.n_range, N_LIMITS, True)
    methods = [x.strip() for x in args.methods.split(",") if x.strip()]
    if not methods or any(m not in METHODS for m in methods) or len(set(methods)) != len(methods):
        raise ValueError(f"--methods must be a comma-separated subset of {','.join(METHODS)}, got {args.methods!r}")
    if args.budget < max(args.test_contexts, 3):
        raise ValueError(f"--budget must be >= max(--test-contexts, 3) = {max(args.test_contexts, 3)} "
                         f"(each per-context search needs >= 1 simulation, the surrogate >= 3), got {args.budget}")
    if args.test_contexts > n_range[1] - n_range[0] + 1:
        raise ValueError(f"--test-contexts must be <= the number of agent counts in --n-range "
                         f"({n_range[1] - n_range[0] + 1}), got {args.test_contexts}")
    from ..._fileio import check_writable

    out = Path(args.out)
    for name in ("contextual.json", "contextual.md", "contextual.png"):  # before any simulation
        check_writable(out / name, "--out")
    check_writable(args.store or (out / "runs.sqlite"), "--store")
    out.mkdir(parents=True, exist_ok=True)
    command = "evacgym contextual " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["contextual"] else None
    config = {"command": command, "args": {k: v for k, v in vars(args).items() if not k.startswith("_")}}

    def write(res: dict) -> None:
        res = dict(res, config=config)
        write_json(out / "contextual.json", res)
        atomic_write_text(out / "contextual.md", "# evacgym contextual\n\n" + (f"`{command}`\n\n" if command else "")
                          + markdown(res))
        plot(res, out / "contextual.png")

    executor, close_executor = make_search_executor(args.workers, args.scheduler)
    try:
        with ResultStore(args.store or (out / "runs.sqlite")) as store:
            res = contextual_study(executor=executor, store=store, layout=args.layout, vd_range=vd_range,
                                   n_range=n_range, n_test=args.test_contexts, budget=args.budget, methods=methods,
                                   reference_seeds=args.reference_seeds, reeval_seeds=args.reeval_seeds, dt=args.dt,
                                   time_limit=args.time_limit, seed=args.seed, bootstrap=args.bootstrap,
                                   ppo_envs=args.ppo_envs, batch=args.batch, progress=not args.no_progress,
                                   on_update=write)
    finally:
        close_executor()
    write(res)
    print(markdown(res))
    print(f"written: {out / 'contextual.md'}, {out / 'contextual.json'}, {out / 'contextual.png'}")
    return 0
