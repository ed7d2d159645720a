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

**Designs** (``VestibuleDesign-v0``): every searcher of :mod:`evacgym.agents.searchers` (grid,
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

**Door control** (``DoorControl-v1``, doors of width ``--door-w`` when fully open, each of
``--door-layout``): always-open, the best static opening (selected on ``--door-select-seeds``
selection seeds among ``w_grid / door_w``, or given by ``--best-static-w``), the density-threshold
controller and trained PPO policies (``--door-ppo a.zip,b.zip,…`` from ``evacgym train door-control``,
one per training seed, pooled in one more row with the two-level interval), all on the same fresh seeds
``DOOR_COMPARE_SEED_BASE + i`` (2 000 000 on: neither the trainer's training seeds, below 1 000 000,
nor its held-out evaluation seeds, 1 000 000 on; asserted): ``J``, time to 90 %, mean overlap, with 95 %
intervals, and ``ΔJ`` paired against the best static design.

Output (``--out``, each file written atomically): ``compare.json`` (everything; ``design`` and
``doors`` keyed by layout), ``compare.md`` (tables), ``compare.png`` (per layout: designs: best-found
reward in the search, re-evaluated ``J`` and reward against simulations spent; doors: ``J``, time to
90 % and overlap per controller), ``summary.png`` (the IQM score and the share of runs within the
optimum's interval against the budget), and ``runs.sqlite`` (every simulation; a rerun resumes from it).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Sequence

from ..._cliargs import step_arg

__all__ = ["add_arguments", "run", "compare_designs", "compare_doors", "budgets_from_fractions"]

#: Door-control comparison seeds start here (training uses [0, 1e6), its evaluation 1e6 + i).
from ..._seeds import DOOR_COMPARE_SEED_BASE  # noqa: E402  (one place for seeds)

SEARCHER_NAMES = ("grid", "random", "cma", "tpe", "ppo", "sac")
CONTROLLER_NAMES = ("always-open", "best-static", "density-threshold", "ppo")


# ------------------------------------------------------------------------------------ helpers
def _atomic_write(path: Path, text: str) -> None:
    from ..._fileio import atomic_write_text

    atomic_write_text(path, text)  # atomic, with the mode the umask implies (mkstemp alone gives 0600)


def _ci(values) -> dict:
    from ...runs.stats import mean_ci

    return mean_ci(values)


def _fmt(m, ci=None, spec=".2f") -> str:
    if m is None:
        return "–"
    if ci is None or (isinstance(ci, float) and not math.isfinite(ci)):
        return format(m, spec)
    return f"{format(m, spec)} ± {format(ci, spec.replace('+', ''))}"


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


def _parse_list(name: str, text: str, allowed: Sequence[str]) -> list[str]:
    items = [x.strip() for x in text.split(",") if x.strip()]
    bad = [x for x in items if x not in allowed]
    if not items or bad:
        raise ValueError(f"{name} must be a comma-separated subset of {', '.join(allowed)}, got {text!r}")
    return items


def _parse_floats(name: str, text: str) -> list[float]:
    try:
        vals = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ValueError(f"{name} must be comma-separated numbers, got {text!r}") from None
    if not vals:
        raise ValueError(f"{name} must not be empty")
    return vals


# ------------------------------------------------------------------------------------ designs
def compare_designs(problem, evaluator, *, searchers: Sequence[str], budgets: Sequence[int], searcher_seeds: int,
                    reeval_seeds: int, reference_seeds: int, batch: int = 4, seed: int = 0,
                    progress: bool = True) -> dict:
    """Run the design comparison (see the module doc); returns a JSON-ready dict."""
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
            for key in ("J", "overlap", "reward", "dJ"):
                mats = [p["_values"][key] for p in per]
                if any(m is None for m in mats):
                    row[key], row[f"{key}_ci"] = None, None
                    continue
                row[key], row[f"{key}_ci"] = two_level_ci(mats)
            for p in per:
                del p["_values"]
            row["runs"] = per
            rows.append(row)
    out["table"] = rows
    out["runs"] = [dict(r.to_dict(), label=list(lab)) for lab, r in zip(labels, runs)]
    out["simulations_executed"] = evaluator.runs_executed
    out["reference_runs"] = len(evaluator.reference_seeds)
    out["wall_s"] = time.perf_counter() - t0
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


def _design_text(rec: dict, spec: str = "g") -> str:
    """``(d, w)`` of a record, or ``(name=value, …)`` for a family other than the paper's."""
    if "design" in rec:
        return "(" + ", ".join(f"{k}={format(v, spec)}" for k, v in rec["design"].items()) + ")"
    return f"({format(rec['d'], spec)}, {format(rec['w'], spec)})"


def _recommendation_at(run, budget: int):
    """The run's recommendation at ``budget`` (the last checkpoint at or below it)."""
    if budget in run.recommendations:
        return run.recommendations[budget]
    below = [c for c in run.recommendations if c <= budget]
    return run.recommendations[max(below)] if below else run.design


def _design_markdown(res: dict) -> str:
    p = res["problem"]
    paired = p.get("reference", "paired") is not None
    reward = (f"{p['flow_weight']:g}·(J/J₀ − 1) − {p['overlap_weight']:g}·(O/O₀ − 1)" if paired else
              f"{p['flow_weight']:g}·J − {p['overlap_weight']:g}·O/D")
    lines = [f"### Design searchers ({p['layout']}, N = {p['n_agents']}, v_d = {p['v_d']:g} m/s, dt = {p['dt']:g} s, "
             f"k = {p['k']} initial condition(s) per evaluation, reward = {reward})", ""]
    sizes = [len(p["d_grid"]), len(p["w_grid"])] if "lattice" not in p else [len(v) for v in p["lattice"].values()]
    dlabel = "(d, w)" if "params" not in p else "(" + ", ".join(p["params"]) + ")"
    ref = res["reference"]
    fresh = res["reeval"]["seeds"]
    nv = res["reeval"].get("no_vestibule")
    lines.append(f"Full grid budget: {res['grid_budget']} simulations ({' × '.join(map(str, sizes))} designs × k). "
                 f"Re-evaluation on {len(fresh)} fresh initial conditions ({fresh[0]}…{fresh[-1]}), disjoint from "
                 f"every seed seen in the searches (asserted).")
    if nv:
        lines.append(f"No vestibule on the fresh seeds: J₀ = {nv['J']:.2f} p/s, overlap {nv['overlap']:.4f} m.")
    lines.append("")
    if "J_optimum" in ref:
        jo, ro = ref["J_optimum"], ref["reward_optimum"]
        lines += [
            "| reference (full grid, %d seeds) | design %s | in-sample | re-evaluated J [p/s] | overlap [m] | reward |"
            % (len(ref["seeds"]), dlabel),
            "|---|---|---|---|---|---|",
            f"| grid optimum by J{' (grid_search)' if 'params' not in p else ''} | {_design_text(jo)} | "
            f"J = {_fmt(jo['J'])}"
            + (f" [{jo['ci'][0]:.2f}, {jo['ci'][1]:.2f}]" if jo["ci"][0] is not None else "")
            + f" | {_fmt(jo['reeval']['J'], jo['reeval']['J_ci'])} | "
            f"{_fmt(jo['reeval']['overlap'], jo['reeval']['overlap_ci'], '.4f')} | "
            f"{_fmt(jo['reeval']['reward'], jo['reeval']['reward_ci'], '+.3f')} |",
            f"| grid optimum by reward | {_design_text(ro)} | reward = {ro['reward']:+.3f} | "
            f"{_fmt(ro['reeval']['J'], ro['reeval']['J_ci'])} | "
            f"{_fmt(ro['reeval']['overlap'], ro['reeval']['overlap_ci'], '.4f')} | "
            f"{_fmt(ro['reeval']['reward'], ro['reeval']['reward_ci'], '+.3f')} |", ""]
    n_seeds = res["searcher_seeds"]
    lines += [f"Searchers ({n_seeds} searcher seed(s) each; ± is the 95 % interval over searcher seeds and fresh "
              "seeds together; ΔJ is paired by fresh seed with the grid optimum by J):", "",
              f"| searcher | budget (sims) | designs found {dlabel} per seed | re-evaluated J [p/s] | ΔJ vs grid optimum "
              "| overlap [m] | reward | best in-search reward |",
              "|---|---|---|---|---|---|---|---|"]
    for r in res["table"]:
        des = "; ".join(_design_text(x, ".2f") for x in r["runs"])
        best_in = [x["best_in_search_reward"] for x in r["runs"] if x["best_in_search_reward"] is not None]
        lines.append(
            f"| {r['searcher']} | {r['simulations']} ({100 * r['fraction']:.0f} %) | {des} | {_fmt(r['J'], r['J_ci'])} | "
            f"{_fmt(r['dJ'], r['dJ_ci'], '+.2f')} | {_fmt(r['overlap'], r['overlap_ci'], '.4f')} | "
            f"{_fmt(r['reward'], r['reward_ci'], '+.3f')} | "
            f"{_fmt(sum(best_in) / len(best_in), None, '+.3f') if best_in else '–'} |")
    lines.append("")
    lines.append(f"Simulations run: {res['simulations_executed']} (cache misses; each searcher is charged for every "
                 f"simulation it asked for), plus {res['reference_runs']} no-vestibule reference runs; "
                 f"{res['wall_s']:.0f} s.")
    return "\n".join(lines) + "\n"


def _plot(result: dict, path: Path) -> None:
    """Write ``compare.png``: a row of three panels for the designs and/or one for the door controllers
    (whichever parts ``result`` holds), atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    parts = [(k, res) for k in ("design", "doors") if k in result for res in result[k].values()]
    if not parts:
        raise ValueError("nothing to plot: the result has neither a design nor a doors part")
    fig, grid = plt.subplots(len(parts), 3, figsize=(15, 4.4 * len(parts)), squeeze=False)
    for row, (part, res) in zip(grid, parts):
        (_plot_design if part == "design" else _plot_doors)(res, row)
    fig.tight_layout()
    from ..._fileio import atomic_savefig

    atomic_savefig(fig, path)


def _plot_doors(res: dict, axes: Sequence[Any]) -> None:
    """Door controllers on the fresh seeds: J [p/s], time to 90 % [s] and mean overlap [m], 95 % intervals."""
    import numpy as np

    rows = res["table"]
    names = [r["controller"] for r in rows]
    x = np.arange(len(rows))
    for ax, key, title in ((axes[0], "J", "flow J [p/s]"), (axes[1], "t_e", "time to 90 % [s]"),
                           (axes[2], "overlap", "mean overlap [m]")):
        y = [np.nan if r[key] is None else r[key] for r in rows]
        e = [r[f"{key}_ci"] or 0.0 for r in rows]
        ax.bar(x, y, yerr=e, capsize=4, color="tab:blue", alpha=0.75)
        ax.set_xticks(x, names, rotation=15)
        ax.set_title(title)
        ax.grid(alpha=0.3, axis="y")
    e = res["env"]
    axes[1].set_xlabel(f"door control ({e['layout']}, d = {e['d']:g}, w = {e['w']:g}, N = {e['n_agents']}), "
                       f"{len(res['seeds'])} fresh seeds; best static w* = {res['best_static_w']}")


def _plot_design(res: dict, axes: Sequence[Any]) -> None:
    """Searchers: best in-search reward, re-evaluated J and reward against simulations spent."""
    import matplotlib.pyplot as plt
    import numpy as np

    colors = dict(zip(SEARCHER_NAMES, plt.rcParams["axes.prop_cycle"].by_key()["color"]))
    budgets = res["budgets"]
    for name in res["searchers"]:
        c = colors.get(name)
        runs = [r for r in res["runs"] if r["searcher"] == name]
        if name == "grid":
            xs, ys = [], []
            for b in budgets:
                vals = [max(h["reward"] for h in r["history"]) for r in runs if r["budget"] == b and r["history"]]
                if vals:
                    xs.append(b)
                    ys.append(float(np.mean(vals)))
            axes[0].plot(xs, ys, "s--", color=c, label=name)
        else:
            grid = np.arange(1, max(budgets) + 1)
            curves = []
            for r in runs:
                sp = np.array([h["spent"] for h in r["history"]])
                best = np.maximum.accumulate(np.array([h["reward"] for h in r["history"]]))
                idx = np.searchsorted(sp, grid, side="right") - 1
                curves.append(np.where(idx >= 0, best[np.clip(idx, 0, None)], np.nan))
            if curves:
                axes[0].plot(grid, np.nanmean(np.array(curves), axis=0), color=c, label=name)
        rows = [r for r in res["table"] if r["searcher"] == name]
        jitter = 1.0 + 0.015 * (SEARCHER_NAMES.index(name) - 2.5) if name in SEARCHER_NAMES else 1.0
        for ax, key in ((axes[1], "J"), (axes[2], "reward")):
            x = [r["simulations"] * jitter for r in rows]
            y = [r[key] for r in rows]
            e = [r[f"{key}_ci"] or 0.0 for r in rows]
            ax.errorbar(x, y, yerr=e, marker="o", capsize=3, color=c, label=name)
    ref = res["reference"]
    if "J_optimum" in ref:
        for ax, key, what in ((axes[1], "J", ref["J_optimum"]), (axes[2], "reward", ref["reward_optimum"])):
            m, ci = what["reeval"][key], what["reeval"][f"{key}_ci"] or 0.0
            ax.axhline(m, color="k", lw=1, ls="--", label=f"grid optimum {_design_text(what)}")
            ax.axhspan(m - ci, m + ci, color="k", alpha=0.08)
        axes[0].axhline(ref["reward_optimum"]["reward"], color="k", lw=1, ls="--", label="full grid, in-sample")
    nv = res["reeval"].get("no_vestibule")
    if nv:
        axes[1].axhline(nv["J"], color="grey", lw=1, ls=":", label="no vestibule")
    axes[0].set_title("best reward found in the search (in-sample)")
    axes[1].set_title("re-evaluated J of the chosen design [p/s]")
    axes[2].set_title("re-evaluated reward of the chosen design")
    for ax in axes:
        ax.set_xlabel("simulations spent")
        ax.set_xscale("log")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("reward")
    axes[1].legend(fontsize=7, loc="lower right")
    p = res["problem"]
    axes[1].set_xlabel(f"simulations spent — {p['layout']}, N = {p['n_agents']}, v_d = {p['v_d']:g} m/s, "
                       f"k = {p['k']}, {res['searcher_seeds']} searcher seed(s), "
                       f"{len(res['reeval']['seeds'])} fresh seeds")


# -------------------------------------------------------------------------------------- doors
def compare_doors(env_kwargs: dict, *, controllers: Sequence[str], seeds: int, select_seeds: int,
                  w_grid: Sequence[float], best_static_w: float | None = None, threshold: dict | None = None,
                  ppo_model: str | None = None, progress: bool = True, **where: Any) -> dict:
    """Door controllers on the same fresh seeds (see the module doc); returns a JSON-ready dict.
    ``where``: where episodes run (see :func:`evacgym.agents.door_controllers.evaluate_episodes`)."""
    from ...agents.door_controllers import DOOR_EVAL_SEED_BASE, evaluate_episodes, paired_difference, summarize
    from ...envs.door_control import DoorControlEnv
    from ...training.config import env_kwargs_of

    t0 = time.perf_counter()
    env = DoorControlEnv(**env_kwargs)  # validates
    W = env.w
    env_kwargs = {**env_kwargs, "dt": env.dt}  # the env's default step when none was given
    env.close()
    # Fresh crowds: above the training seeds [0, DOOR_EVAL_SEED_BASE) and the trainer's held-out
    # evaluation seeds (DOOR_EVAL_SEED_BASE + i), so that no controller was tuned or selected on them.
    fresh = list(range(DOOR_COMPARE_SEED_BASE, DOOR_COMPARE_SEED_BASE + seeds))
    assert DOOR_COMPARE_SEED_BASE >= 2 * DOOR_EVAL_SEED_BASE
    out: dict[str, Any] = {"env": env_kwargs, "seeds": fresh}
    # -- best static opening, chosen on selection seeds (never the evaluation seeds)
    needs_static = "best-static" in controllers or (
        "density-threshold" in controllers and (threshold or {}).get("initial", "best-static") == "best-static")
    if needs_static and best_static_w is None:
        sel = list(range(select_seeds))
        assert not set(sel) & set(fresh), "selection seeds overlap the evaluation seeds"
        cands = sorted({float(w) for w in w_grid if 0 < w <= W + 1e-9} | {W})
        if progress:
            print(f"best static: {len(cands)} door widths on {len(sel)} selection seeds", file=sys.stderr, flush=True)
        eps = evaluate_episodes([(env_kwargs, ("static", {"opening": min(1.0, w / W)}), s) for w in cands for s in sel],
                                **where)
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
            models = [ppo_model] if isinstance(ppo_model, str) else list(ppo_model or [])
            for i, model in enumerate(models):
                cfg = Path(model).parent / "config.json"
                name = "ppo" if len(models) == 1 else f"ppo-{i}"
                if cfg.exists():
                    saved = json.loads(cfg.read_text())
                    assert not set(saved.get("eval_seeds", [])) & set(fresh), "PPO was evaluated on the comparison seeds"
                    trained_env = env_kwargs_of(saved) if "env" in saved else saved.get("env_kwargs", {})
                    diff = {k: (trained_env.get(k), v) for k, v in env_kwargs.items() if trained_env.get(k) != v}
                    if diff:
                        raise ValueError(f"--door-ppo {model} was trained on another DoorControl-v1 configuration: "
                                         f"{diff} (trained, here)")
                    if len(models) > 1 and "seed" in saved:
                        name = f"ppo-seed{saved['seed']}"
                specs[name] = ("ppo", {"model": str(model)})
    if progress:
        print(f"door control: {', '.join(specs)} on {len(fresh)} fresh seeds", file=sys.stderr, flush=True)
    flat = evaluate_episodes([(env_kwargs, spec, s) for spec in specs.values() for s in fresh], **where)
    episodes = {c: flat[i * len(fresh):(i + 1) * len(fresh)] for i, c in enumerate(specs)}
    rows = []
    base = episodes.get("best-static")
    for c, eps in episodes.items():
        s = summarize(eps)
        row = {"controller": c, "spec": specs[c][1], **s}
        if base is not None and c != "best-static":
            row["dJ_vs_best_static"] = paired_difference(eps, base, "flow")
            row["dt_e_vs_best_static"] = paired_difference(eps, base, "t_e")
            row["doverlap_vs_best_static"] = paired_difference(eps, base, "mean_overlap")
        rows.append(row)
    ppo_names = [c for c in episodes if c.startswith("ppo-")]
    if len(ppo_names) > 1:
        rows.append(_pooled_row(f"ppo ({len(ppo_names)} seeds)", [episodes[c] for c in ppo_names], base))
    out["table"] = rows
    out["episodes"] = episodes
    out["wall_s"] = time.perf_counter() - t0
    return out


def _pooled_row(name: str, per_model: Sequence[Sequence[dict]], base: Sequence[dict] | None) -> dict:
    """One row for several trained models (training seeds) on the same fresh seeds: means with the
    two-level interval of :func:`two_level_ci` (which model training found, which crowds), and the
    paired differences against ``base`` the same way. Unfinished episodes leave J and t_e out."""
    def mat(key):
        return [[e[key] for e in eps] for eps in per_model]

    def two(values):
        vals = [[v for v in row if v is not None] for row in values]
        n = min(len(r) for r in vals)
        return two_level_ci([r[:n] for r in vals]) if n else (None, None)

    row: dict[str, Any] = {"controller": name, "spec": {"models": len(per_model)},
                           "n": sum(len(e) for e in per_model),
                           "n_unfinished": sum(1 for eps in per_model for e in eps if not e["finished"]),
                           "n_errors": sum(1 for eps in per_model for e in eps if e.get("error"))}
    for key, src in (("J", "flow"), ("t_e", "t_e"), ("overlap", "mean_overlap"), ("return", "return"),
                     ("rho", "mean_inner_density"), ("opening", "mean_opening")):
        row[key], row[f"{key}_ci"] = two(mat(src))
    if base is not None:
        bs = {e["seed"]: e for e in base}
        for out_key, src in (("dJ_vs_best_static", "flow"), ("dt_e_vs_best_static", "t_e"),
                             ("doverlap_vs_best_static", "mean_overlap")):
            diffs = [[None if e[src] is None or bs[e["seed"]][src] is None else e[src] - bs[e["seed"]][src]
                      for e in eps if e["seed"] in bs] for eps in per_model]
            m, ci = two(diffs)
            row[out_key] = {"mean": m, "ci": ci, "n": sum(1 for r in diffs for v in r if v is not None)}
    return row


def _doors_markdown(res: dict) -> str:
    e = res["env"]
    lines = [f"### Door control ({e['layout']}, d = {e['d']:g}, doors up to w = {e['w']:g}, N = {e['n_agents']}, "
             f"v_d = {e['v_d']:g} m/s, dt = {e['dt']:g} s)", "",
             f"{len(res['seeds'])} fresh seeds ({res['seeds'][0]}…{res['seeds'][-1]}); best static door width "
             f"w* = {res['best_static_w']:g}"
             + (f" (chosen on {len(res['best_static_selection']['seeds'])} selection seeds)"
                if "best_static_selection" in res else " (given)") + ". ± are 95 % t intervals; Δ are paired by seed "
             "against the best static design.", "",
             "| controller | J [p/s] | time to 90 % [s] | mean overlap [m] | mean opening | ΔJ vs best static | "
             "Δt₉₀ vs best static | unfinished |",
             "|---|---|---|---|---|---|---|---|"]
    for r in res["table"]:
        dj = r.get("dJ_vs_best_static")
        dt = r.get("dt_e_vs_best_static")
        lines.append(f"| {r['controller']} | {_fmt(r['J'], r['J_ci'])} | {_fmt(r['t_e'], r['t_e_ci'])} | "
                     f"{_fmt(r['overlap'], r['overlap_ci'], '.4f')} | {_fmt(r['opening'], None)} | "
                     f"{_fmt(dj['mean'], dj['ci'], '+.2f') if dj else '–'} | "
                     f"{_fmt(dt['mean'], dt['ci'], '+.2f') if dt else '–'} | {r['n_unfinished']} |")
    lines.append("")
    lines.append(f"{res['wall_s']:.0f} s.")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------- CLI
def add_arguments(p: argparse.ArgumentParser) -> None:
    from ...training.train_door_control import add_env_arguments

    p.add_argument("--part", default="all", choices=["all", "design", "doors"], help="what to compare (default all)")
    p.add_argument("--out", default="runs/compare", help="output folder (default runs/compare)")
    p.add_argument("--workers", type=int, default=None, help="local worker processes (default or 0: this process, each generation one batch on all cores)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address, or 'local' for a LocalCluster")
    p.add_argument("--store", default=None, help="results store (default OUT/runs.sqlite); reruns resume from it")
    p.add_argument("--no-progress", action="store_true")
    g = p.add_argument_group("design problem (VestibuleDesign-v0, or Design-v0 for any other scene family)")
    g.add_argument("--layout", "--family", dest="layout", default="one-door,two-door",
                   help="comma-separated registered scene families, each compared on its own (default "
                        "one-door,two-door); --family is the same option")
    g.add_argument("--lattice", action="append", default=None, metavar="NAME=VALUES",
                   help="the reference grid's values of one family parameter, e.g. radius=0.3,0.6 or "
                        "offset=-1:1:0.5 (repeatable; default: the schema's lattice, the default value "
                        "for a parameter without a step)")
    g.add_argument("--n-agents", type=int, default=200, help="agents (default 200, the paper's)")
    g.add_argument("--vd", type=float, default=6.0, help="desired speed [m/s] (6)")
    g.add_argument("--dt", type=step_arg(), default=None,
                   help="engine step [s], dividing the 0.5 s sample interval (default: the env's, the engine's DEFAULT_DT)")
    g.add_argument("--time-limit", type=float, default=60.0, help="simulated time limit per run [s] (60)")
    g.add_argument("--k", type=int, default=2, help="initial conditions per design evaluation (2)")
    g.add_argument("--seed-pool", type=int, default=10,
                   help="search initial conditions: range(seed_pool) (10, the reference grid's seeds)")
    g.add_argument("--resolution", type=float, default=1.0,
                   help="design lattice [agent diameters]: 1 (default) rounds designs to whole diameters, the "
                        "paper's design space, so every search evaluation is a stored reference-grid run; "
                        "0 searches the continuous box")
    g.add_argument("--overlap-weight", type=float, default=0.5, help="reward weight of the overlap penalty (0.5)")
    g.add_argument("--flow-weight", type=float, default=1.0, help="reward weight of the flow gain (1)")
    s = p.add_argument_group("searchers")
    s.add_argument("--searchers", default=",".join(SEARCHER_NAMES), help=f"subset of {','.join(SEARCHER_NAMES)}")
    s.add_argument("--budgets", default="0.05,0.1,0.25,0.5,1",
                   help="fractions of the full grid's simulations (0.05,0.1,0.25,0.5,1)")
    s.add_argument("--searcher-seeds", type=int, default=3, help="seeds per searcher (3)")
    s.add_argument("--seed", type=int, default=0, help="first searcher seed (0)")
    s.add_argument("--batch", type=int, default=4, help="designs per generation (random, TPE, PPO/SAC envs; 4)")
    s.add_argument("--reeval-seeds", type=int, default=10, help="fresh initial conditions for re-evaluation (10)")
    s.add_argument("--reference-seeds", type=int, default=10,
                   help="initial conditions of the reference full grid (10; 0 = no reference)")
    add_env_arguments(p, prefix="door-", layouts=True)
    dg = p.add_argument_group("door controllers")
    dg.add_argument("--controllers", default=",".join(CONTROLLER_NAMES), help=f"subset of {','.join(CONTROLLER_NAMES)}")
    dg.add_argument("--door-seeds", type=int, default=10, help="fresh evaluation seeds (10)")
    dg.add_argument("--door-select-seeds", type=int, default=5, help="seeds that choose the best static opening (5)")
    dg.add_argument("--best-static-w", type=float, default=None, help="skip the selection: best static door width")
    dg.add_argument("--door-ppo", default=None,
                    help="comma-separated model.zip files from 'evacgym train door-control' (same env options), "
                         "one per training seed; '{layout}' in a path is replaced by each door layout")
    dg.add_argument("--rho-target", type=float, default=2.5, help="density-threshold target [agents/m²] (2.5)")
    dg.add_argument("--rho-band", type=float, default=0.5, help="half-width of its dead band (0.5)")
    dg.add_argument("--threshold-step", type=float, default=0.25, help="opening change per decision (0.25)")
    dg.add_argument("--threshold-min", type=float, default=0.2, help="smallest opening (0.2)")
    dg.add_argument("--threshold-initial", default="best-static",
                    help="opening at the start: 'best-static' (default), 'open', or a number in [0, 1]")


def _door_plan(args: argparse.Namespace) -> tuple[dict, dict]:
    """The doors part's inputs, checked before anything runs: ``({layout: (env kwargs, models)},
    threshold)``. Each layout's DoorControl-v1 is built once (its own checks, one-line errors
    naming the value); the PPO models must exist and fit that env."""
    from ...envs.door_control import DoorControlEnv
    from ...training.train_door_control import env_kwargs_from

    door_layouts = _parse_list("--door-layout", args.door_layout, _door_families())
    init = args.threshold_initial
    if init not in ("best-static", "open"):
        try:
            f = float(init)
        except ValueError:
            f = math.nan
        if not 0.0 <= f <= 1.0:
            raise ValueError(f"--threshold-initial must be 'best-static', 'open' or a number in [0, 1], "
                             f"got {init!r}")
    threshold = {"target": args.rho_target, "band": args.rho_band, "step": args.threshold_step,
                 "f_min": args.threshold_min, "initial": init}
    plan = {}
    for layout in door_layouts:
        env_kwargs = {**env_kwargs_from(args, prefix="door-"), "layout": layout}
        try:
            env = DoorControlEnv(**env_kwargs)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"door options ({layout}): {exc}") from None
        full = {**env_kwargs, "dt": env.dt}
        env.close()
        models = [m.strip().replace("{layout}", layout) for m in (args.door_ppo or "").split(",") if m.strip()]
        for m in models:
            if not Path(m).is_file():
                raise ValueError(f"--door-ppo: no model file {m}")
            _check_ppo_config(m, full)
        plan[layout] = (env_kwargs, models)
    return plan, threshold


def _check_ppo_config(model: str, env_kwargs: dict) -> None:
    """``ValueError`` if the model's ``config.json`` (next to it) names another env configuration."""
    from ...training.config import env_kwargs_of

    cfg = Path(model).parent / "config.json"
    if not cfg.exists():
        return
    try:
        saved = json.loads(cfg.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"--door-ppo {model}: cannot read {cfg}: {exc}") from None
    trained_env = env_kwargs_of(saved) if "env" in saved else saved.get("env_kwargs", {})
    diff = {k: (trained_env.get(k), v) for k, v in env_kwargs.items() if trained_env.get(k) != v}
    if diff:
        raise ValueError(f"--door-ppo {model} was trained on another DoorControl-v1 configuration: "
                         f"{diff} (trained, here)")


def run(args: argparse.Namespace) -> int:
    from ..._fileio import check_writable
    from ...runs.executors import make_search_executor

    out = Path(args.out)
    # every output path and both parts' options before any simulation: the design part may take hours
    names = ["compare.json", "compare.md", "compare.png"] + (["summary.png"] if args.part != "doors" else [])
    for name in names:
        check_writable(out / name, "--out")
    if args.store:
        check_writable(args.store, "--store")
    if args.part in ("all", "design"):
        _lattices(args, _parse_list("--layout", args.layout, _design_families()))
        _parse_floats("--budgets", args.budgets)
    if args.part in ("all", "doors"):
        _door_plan(args)
    out.mkdir(parents=True, exist_ok=True)
    progress = not args.no_progress
    searchers = _parse_list("--searchers", args.searchers, SEARCHER_NAMES)
    controllers = _parse_list("--controllers", args.controllers, CONTROLLER_NAMES)
    for name in ("searcher_seeds", "reeval_seeds", "door_seeds", "door_select_seeds", "batch"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if args.reference_seeds < 0:
        raise ValueError(f"--reference-seeds must be >= 0, got {args.reference_seeds}")
    config = {"command": "evacgym compare " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["compare"] else None,
              "args": {k: v for k, v in vars(args).items() if not k.startswith("_")
                       and not (k in _LATER_ARGS and v is None)}}
    result: dict[str, Any] = {"config": config}
    md = ["# evacgym compare", ""]
    if config["command"]:
        md += [f"`{config['command']}`", ""]
    executor, close_executor = make_search_executor(args.workers, args.scheduler)
    try:
        return _run(args, out, progress, searchers, controllers, config, result, md, executor)
    finally:
        close_executor()


def _where(executor) -> dict:
    """Run door episodes where the design simulations run (same pool or Dask client)."""
    from ...runs.executors import DaskExecutor, PersistentLocalExecutor

    if isinstance(executor, PersistentLocalExecutor):
        return {"pool": executor._get()}
    if isinstance(executor, DaskExecutor):
        return {"client": executor.client}
    return {"workers": 0}


#: The paper's vestibules (the default layouts of both parts).
LAYOUTS = ("one-door", "two-door")
#: Options added after the paper's compare JSON fixture: recorded in ``config.args`` only when given,
#: so that a compare of the paper's scene writes the JSON it always did.
_LATER_ARGS = ("lattice",)


def _design_families() -> tuple[str, ...]:
    """The registered scene families with design parameters (what ``--layout``/``--family`` takes)."""
    from ...sfm.families import families

    return tuple(f.name for f in families() if f.params)


def _door_families() -> tuple[str, ...]:
    """The registered scene families with sliding doors (what ``--door-layout`` takes)."""
    from ...sfm.families import families

    return tuple(f.name for f in families() if f.sliding_doors)


def _lattices(args: argparse.Namespace, layouts: Sequence[str]) -> dict[str, dict[str, list[float]]]:
    """``--lattice NAME=VALUES`` per family: ``{family: {parameter: values}}`` (a family without the
    parameter keeps its lattice; a parameter that no family has is an error)."""
    from ...runs.sweep import parse_values
    from ...sfm import get_family

    given: dict[str, list[float]] = {}
    for item in args.lattice or []:
        name, sep, spec = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ValueError(f"--lattice must be NAME=VALUES, e.g. radius=0.3,0.6, got {item!r}")
        given[name] = [float(v) for v in parse_values(f"--lattice {name}", spec)]
    out = {}
    for layout in layouts:
        fam = get_family(layout)
        out[layout] = {n: v for n, v in given.items() if n in fam.param_names}
    unused = [n for n in given if not any(n in out[lay] for lay in layouts)]
    if unused:
        raise ValueError(f"--lattice: no family of --family {','.join(layouts)} has parameter(s) {unused}")
    return out


def _run(args, out, progress, searchers, controllers, config, result, md, executor) -> int:
    from ...agents.design_problem import DesignProblem
    from ...envs.design import PAPER_W_GRID
    from ...agents.design_problem import DesignEvaluator
    from ...training.train_design import write_json

    if args.resolution < 0:
        raise ValueError(f"--resolution must be 0 (continuous) or a number in (0, 12] agent diameters, "
                         f"got {args.resolution}")
    if args.part in ("all", "design"):
        layouts = _parse_list("--layout", args.layout, _design_families())
        lattices = _lattices(args, layouts)
        result["design"] = {}
        for layout in layouts:
            problem = DesignProblem(layout=layout, n_agents=args.n_agents, v_d=args.vd, dt=args.dt,
                                    time_limit=args.time_limit, k=args.k, seed_pool=args.seed_pool,
                                    overlap_weight=args.overlap_weight, flow_weight=args.flow_weight,
                                    resolution=args.resolution or None, lattice=lattices[layout] or None)
            budgets = budgets_from_fractions(_parse_floats("--budgets", args.budgets), problem.grid_budget, problem.k)
            if progress:
                print(f"== design searchers, {layout}", file=sys.stderr, flush=True)
            with DesignEvaluator(problem, executor, store=args.store or (out / "runs.sqlite")) as ev:
                res = compare_designs(problem, ev, searchers=searchers, budgets=budgets,
                                      searcher_seeds=args.searcher_seeds, reeval_seeds=args.reeval_seeds,
                                      reference_seeds=args.reference_seeds, batch=args.batch, seed=args.seed,
                                      progress=progress)
            result["design"][layout] = res
            md.append(_design_markdown(res))
        if args.reference_seeds:
            result["design_summary"] = design_summary(result["design"])
            md.insert(2, _summary_markdown(result["design_summary"]))
    if args.part in ("all", "doors"):
        door_plan, threshold = _door_plan(args)  # checked in run() already; the same values
        result["doors"] = {}
        for layout, (env_kwargs, models) in door_plan.items():
            if progress:
                print(f"== door controllers, {layout}", file=sys.stderr, flush=True)
            res = compare_doors(env_kwargs, controllers=controllers, seeds=args.door_seeds,
                                select_seeds=args.door_select_seeds, w_grid=PAPER_W_GRID,
                                best_static_w=args.best_static_w, threshold=threshold, ppo_model=models or None,
                                progress=progress, **_where(executor))
            result["doors"][layout] = res
            md.append(_doors_markdown(res))
    write_json(out / "compare.json", result)
    _plot(result, out / "compare.png")
    written = [out / "compare.md", out / "compare.json", out / "compare.png"]
    if "design_summary" in result:
        _plot_summary(result["design_summary"], out / "summary.png")
        written.append(out / "summary.png")
    text = "\n".join(md)
    _atomic_write(out / "compare.md", text)
    print(text)
    print("written: " + ", ".join(str(x) for x in written))
    return 0


# ------------------------------------------------------------------------------- summaries
def design_summary(by_layout: dict, reps: int = 2000) -> dict:
    """Across layouts, per searcher and budget fraction: how close the re-evaluated designs come to the
    grid optimum, with ``rliable``'s aggregate statistics.

    * **score** of a run: its design's re-evaluated ``J`` over the grid optimum's (both on the same
      fresh seeds); **regret** ``1 − score``. Aggregates: the interquartile mean over all runs (searcher
      seeds × layouts) and the mean, each with a 95 % stratified-bootstrap interval (strata: layouts),
      :func:`evacgym.runs.stats.stratified_bootstrap_ci`.
    * **within CI**: a run's re-evaluated ``J`` is at least the lower end of the grid optimum's 95 %
      interval. ``budget_to_ci``: per searcher and layout, the smallest budget from which on the
      searcher's mean re-evaluated ``J`` (over its seeds) stays within the optimum's interval
      (``budget_to_ci_all``: every seed's does), as simulations and as a fraction of the full grid's
      simulations (``52 · k``) and of the reference grid's (``52 · reference seeds``).
    """
    import numpy as np

    from ...runs.stats import stratified_bootstrap_ci

    layouts = list(by_layout)
    searchers = list(dict.fromkeys(n for res in by_layout.values() for n in res["searchers"]))
    fractions = sorted({round(r["fraction"], 9) for res in by_layout.values() for r in res["table"]})
    ci_rows, curves = [], []
    for layout in layouts:
        res = by_layout[layout]
        opt = res["reference"]["J_optimum"]["reeval"]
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
                rec[f"{key}_fraction_of_reference"] = None if b is None else b / ref_sims
            ci_rows.append(rec)
    for name in searchers:
        for f in fractions:
            strata, within = [], []
            for layout in layouts:
                res = by_layout[layout]
                opt = res["reference"]["J_optimum"]["reeval"]
                lo = opt["J"] - (opt["J_ci"] or 0.0)
                row = next((r for r in res["table"] if r["searcher"] == name and abs(r["fraction"] - f) < 1e-6), None)
                if row is None:
                    continue
                strata.append([x["J"] / opt["J"] for x in row["runs"] if x["J"] is not None])
                within += [x["J"] is not None and x["J"] >= lo for x in row["runs"]]
            strata = [g for g in strata if g]
            if not strata:
                continue
            rec = {"searcher": name, "fraction": f, "n_runs": sum(len(g) for g in strata),
                   "within_ci": float(np.mean(within))}
            for stat, fn in (("iqm", None), ("mean", np.mean)):
                kw = {} if fn is None else {"statistic": lambda a: float(np.mean(a))}
                m, l, h = stratified_bootstrap_ci(strata, reps=reps, seed=0, **kw)
                rec[f"score_{stat}"], rec[f"score_{stat}_ci"] = m, [l, h]
            curves.append(rec)
    return {"layouts": layouts, "searchers": searchers, "fractions": fractions, "budget_to_ci": ci_rows,
            "curves": curves, "bootstrap_reps": reps}


def _summary_markdown(summ: dict) -> str:
    lines = ["## Summary across layouts", "",
             "Score of a run: its design's re-evaluated J over the grid optimum's, on the same fresh seeds (1 = the "
             "optimum). IQM: interquartile mean over every run (searcher seeds × layouts); [ ] are 95 % "
             "stratified-bootstrap intervals (strata: layouts), as `rliable` computes them. Within CI: share of "
             "runs whose re-evaluated J reaches the lower end of the grid optimum's 95 % interval.", "",
             "| searcher | budget (fraction of the grid) | runs | score IQM | score mean | within CI |",
             "|---|---|---|---|---|---|"]
    for c in summ["curves"]:
        lines.append(f"| {c['searcher']} | {100 * c['fraction']:.0f} % | {c['n_runs']} | "
                     f"{c['score_iqm']:.3f} [{c['score_iqm_ci'][0]:.3f}, {c['score_iqm_ci'][1]:.3f}] | "
                     f"{c['score_mean']:.3f} [{c['score_mean_ci'][0]:.3f}, {c['score_mean_ci'][1]:.3f}] | "
                     f"{100 * c['within_ci']:.0f} % |")
    lines += ["", "Budget from which on the searcher's mean re-evaluated J stays within the grid optimum's 95 % "
              "interval (all seeds: every searcher seed's does), as simulations and as a fraction of the full "
              "grid's simulations (52 · k) and of the reference grid's (52 · reference seeds); – : not within "
              "the largest budget.", "",
              "| searcher | layout | optimum J (CI low) | budget, mean | fraction of grid | fraction of reference | "
              "budget, all seeds | fraction of grid |",
              "|---|---|---|---|---|---|---|---|"]

    def pct(v):
        return "–" if v is None else f"{100 * v:.0f} %"

    for r in summ["budget_to_ci"]:
        lines.append(f"| {r['searcher']} | {r['layout']} | {r['optimum_J']:.2f} ({r['optimum_ci_low']:.2f}) | "
                     f"{r['budget_to_ci'] if r['budget_to_ci'] is not None else '–'} | "
                     f"{pct(r['budget_to_ci_fraction'])} | {pct(r['budget_to_ci_fraction_of_reference'])} | "
                     f"{r['budget_to_ci_all'] if r['budget_to_ci_all'] is not None else '–'} | "
                     f"{pct(r['budget_to_ci_all_fraction'])} |")
    return "\n".join(lines) + "\n"


def _plot_summary(summ: dict, path: Path) -> None:
    """``summary.png``: IQM score (with its bootstrap band) and the share of runs within the optimum's
    interval, against the budget as a fraction of the full grid's simulations, per searcher."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..._fileio import atomic_savefig

    colors = dict(zip(SEARCHER_NAMES, plt.rcParams["axes.prop_cycle"].by_key()["color"]))
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(12, 4.4))
    for name in summ["searchers"]:
        cs = [c for c in summ["curves"] if c["searcher"] == name]
        if not cs:
            continue
        x = [c["fraction"] for c in cs]
        a0.plot(x, [c["score_iqm"] for c in cs], "o-", color=colors.get(name), label=name)
        a0.fill_between(x, [c["score_iqm_ci"][0] for c in cs], [c["score_iqm_ci"][1] for c in cs],
                        color=colors.get(name), alpha=0.15)
        a1.plot(x, [c["within_ci"] for c in cs], "o-", color=colors.get(name), label=name)
    a0.axhline(1.0, color="k", lw=1, ls="--", label="grid optimum")
    a0.set_ylabel("re-evaluated J / grid optimum's J (IQM, 95 % CI)")
    a1.set_ylabel("runs within the optimum's 95 % interval")
    a1.set_ylim(-0.03, 1.03)
    for ax in (a0, a1):
        ax.set_xscale("log")
        ax.set_xlabel(f"simulations, fraction of the full grid's ({', '.join(summ['layouts'])})")
        ax.grid(alpha=0.3)
    a0.legend(fontsize=8)
    fig.tight_layout()
    atomic_savefig(fig, path)


if __name__ == "__main__":  # pragma: no cover
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(parser)
    sys.exit(run(parser.parse_args()))
