"""``evacgym reproduce``: run the sweeps the paper needs, then write its figures and REPORT.md.

``evacgym reproduce --quick --out DIR`` (coarse grid, few seeds) or ``--full`` (the paper's 30 seeds
per point on the full grid). Runs go into ``DIR/runs.sqlite``; re-running the same command resumes
(finished runs are skipped). Then ``DIR/*.png`` (the figures listed at the end of SPEC §6, with 95 %
confidence intervals) and ``DIR/REPORT.md`` (one row per line of the SPEC §6 table: the paper's
value, ours with its uncertainty, agrees yes/no; plus the grid-search optimum of each layout).

Every grid value can be overridden (``--d``, ``--w``, ``--seeds``, ``--n``, ``--dt``, ...), e.g. to
shrink a test run. The time step defaults to the engine's default (``evacgym.sfm.simulate``).

The package splits the command: :mod:`~evacgym.studies.reproduce.config` (:class:`Config`, the
:class:`Plan` and its presets), this module (:func:`plan_tasks` and :func:`run`, which runs or
resumes the sweep and analyses it, writing nothing but the store), :mod:`~evacgym.studies.reproduce.analysis`
(the SPEC §6 checks), :mod:`~evacgym.studies.reproduce.report` (:func:`write`: figures, report, estimate)
and :mod:`~evacgym.studies.reproduce.cli` (arguments and the command).
"""

from __future__ import annotations

import os
import random
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .analysis import PAPER, TOL, analyse  # noqa: F401  (re-exported)
from .config import PRESETS, Config, Plan, plan_from_args  # noqa: F401  (re-exported)
from .report import _reading_lines, _validation_line, figure_files, make_figures, write, write_report  # noqa: F401

__all__ = ["Plan", "PRESETS", "Config", "Result", "plan_tasks", "analyse", "write_report", "make_figures",
           "figure_files", "estimate", "estimate_cost", "piece", "run", "write", "reproduce", "plan_from_args"]


@dataclass
class Result:
    """What :func:`run` found: the plan's runs in the store (``rows``), their aggregated ``points``
    (:func:`evacgym.runs.stats.aggregate`), the SPEC §6 ``analysis`` (:func:`analyse`) and the
    sweep's report; for an estimate only ``estimate`` (the content of ``estimate.json``).
    ``wall_time_s`` is the time :func:`run` took [s]; ``left`` how many of the plan's runs are
    still missing from the store afterwards (a ``--max-runs`` piece, failures, ``--report-only``)."""

    plan: Plan
    out: Path
    command: str
    rows: list[dict]
    points: list[dict]
    analysis: dict | None
    sweep: Any
    sweep_line: str
    wall_time_s: float
    estimate: dict | None = None
    left: int = 0


def plan_tasks(plan: Plan) -> list:
    """The sweep tasks of ``plan`` (duplicates removed)."""
    from ...runs.sweep import Grid, SweepSpec
    from .analysis import layouts

    none, one, two = layouts()
    seeds = list(range(plan.seed_base, plan.seed_base + plan.seeds))
    seeds_l = list(range(plan.seed_base, plan.seed_base + plan.seeds_large))
    dt = [plan.dt] if plan.dt else None
    opts = {"reading": plan.reading} if plan.reading else {}
    common = dict(n_agents=[plan.n], seeds=seeds, dt=dt, time_limit=plan.time_limit, options=opts)
    large = dict(n_agents=[plan.n_large], seeds=seeds_l, dt=dt, time_limit=plan.time_limit_large,
                 v_d=[plan.main_vd], options=opts)
    grids = [
        Grid(layouts=[one], d=plan.d, w=plan.w_one, v_d=plan.v_d, **common),
        Grid(layouts=[two], d=plan.d, w=plan.w_two, v_d=plan.v_d, **common),
        Grid(layouts=[none], none_w=[4.0], v_d=sorted(set(plan.v_d) | set(plan.none_vd)), **common),
        Grid(layouts=[none], none_w=plan.none_w, v_d=plan.none_vd, **common),
    ]
    if plan.seeds_large > 0 and plan.n_large > 0:
        grids += [
            Grid(layouts=[one, two], d=plan.d_large, w=plan.w_large, **large),
            Grid(layouts=[none], none_w=[4.0], **large),
        ]
    return SweepSpec(grids).tasks()


def estimate(plan: Plan, out: str | Path, fraction: float, *, executor: Any = None, workers: int | None = None,
             allow_mixed: bool = False, progress: bool = True) -> dict:
    """Run a seeded random ``fraction`` of the plan's runs (per crowd size) into ``out/runs.sqlite``
    and extrapolate the cost of the whole plan from their wall times; writes nothing else.

    The sampled runs stay in the store, so a later ``reproduce`` skips them. Returns, per crowd size,
    the runs planned and sampled, the mean core-seconds and agent-steps per run; the total
    core-hours and the wall time on ``workers`` processes (default: all cores).
    """
    from ...runs.executors import LocalExecutor
    from ...runs.store import ResultStore
    from ...runs.sweep import run_sweep

    if not (isinstance(fraction, (int, float)) and 0.0 < fraction <= 1.0):
        raise ValueError(f"estimate fraction must be in (0, 1], got {fraction!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tasks = plan_tasks(plan)
    rng = random.Random(plan.seed_base)
    groups: dict[int, list] = {}
    for t in tasks:
        groups.setdefault(t.n_agents, []).append(t)
    sample = {n: rng.sample(g, max(1, round(fraction * len(g)))) for n, g in sorted(groups.items())}
    with ResultStore(out / "runs.sqlite", allow_mixed=allow_mixed) as store:
        run_sweep([t for g in sample.values() for t in g], store, executor or LocalExecutor(), progress=progress,
                  desc=f"estimate {plan.name}")
        rows = {r["key"]: r for r in store.rows()}
    workers = workers or os.cpu_count() or 1
    res: dict[str, Any] = {"plan": plan.name, "fraction": fraction, "runs": len(tasks), "workers": workers,
                           "by_n": {}}
    core_s = 0.0
    for n, g in sample.items():
        got = [rows[t.key] for t in g if t.key in rows and rows[t.key].get("wall_time_s") is not None]
        if not got:
            continue
        mean_s = sum(r["wall_time_s"] for r in got) / len(got)
        steps = [r["agent_steps"] for r in got if r.get("agent_steps")]
        res["by_n"][str(n)] = {"planned": len(groups[n]), "sampled": len(got), "mean_core_s": mean_s,
                               "mean_agent_steps": sum(steps) / len(steps) if steps else None}
        core_s += mean_s * len(groups[n])
    res["core_hours"] = core_s / 3600.0
    res["wall_minutes"] = core_s / workers / 60.0
    return res


def estimate_cost(plan: Plan, out: str | Path, fraction: float, *, executor: Any = None, workers: int | None = None,
                  allow_mixed: bool = False, progress: bool = True) -> dict:
    """:func:`estimate`, then ``out/estimate.json`` written atomically; returns the estimate."""
    from .report import write_estimate

    res = estimate(plan, out, fraction, executor=executor, workers=workers, allow_mixed=allow_mixed,
                   progress=progress)
    write_estimate(res, Path(out))
    return res


def piece(tasks: list, done: set[str], max_runs: int | None) -> list:
    """The tasks of ``tasks`` not in ``done``, in :func:`~evacgym.runs.sweep.run_sweep`'s order (seed
    by seed, the longest first within a seed), cut to the first ``max_runs`` (all: ``None``): a
    piece leaves every point it reached with its lowest seeds, so a partial report is balanced."""
    todo = sorted((t for t in tasks if t.key not in done), key=lambda t: (t.seed, -(t.n_agents * t.time_limit / t.dt)))
    return todo if max_runs is None else todo[:max_runs]


def _sweep(plan: Plan, out: Path, executor: Any, *, allow_mixed: bool, progress: bool,
           run_tasks: bool, max_runs: int | None = None) -> tuple[list[dict], Any, str, int]:
    """Run (or, with ``run_tasks=False``, only read) the plan's runs in ``out/runs.sqlite``, at most
    ``max_runs`` of the missing ones: its rows, the sweep report, the report's sweep line and how
    many of the plan's runs are still missing."""
    from ...runs.store import ResultStore
    from ...runs.sweep import SweepReport, run_sweep

    out.mkdir(parents=True, exist_ok=True)
    tasks = plan_tasks(plan)
    with ResultStore(out / "runs.sqlite", allow_mixed=allow_mixed) as store:
        done = store.done_keys()
        todo = sum(1 for t in tasks if t.key not in done)
        print(f"reproduce ({plan.name}): {len(tasks)} runs, {len(tasks) - todo} already in {out / 'runs.sqlite'}, "
              f"{todo} to run", file=sys.stderr)
        if run_tasks:
            store.check_tasks(tasks)  # the whole plan, not only this piece, must fit the store
            some = tasks if max_runs is None or max_runs >= todo else piece(tasks, done, max_runs)
            rep = run_sweep(some, store, executor, progress=progress, desc=f"reproduce {plan.name}")
        else:
            store.check_tasks(tasks)
            rep = SweepReport(total=len(tasks), skipped=len(tasks) - todo, failed=todo)
        keys = {t.key for t in tasks}
        rows = [r for r in store.rows() if r["key"] in keys]
        left = len(keys - store.done_keys())
    if not run_tasks:
        line = f"report only: {len(tasks) - todo} of {len(tasks)} planned runs are in the store"
    elif max_runs is not None and max_runs < todo:
        line = (f"a piece of at most {max_runs} runs (--max-runs): {rep.line()}; {left} of the plan's "
                f"{len(tasks)} runs still to run (run the same command again to continue)")
    else:
        line = rep.line()
    print(line, file=sys.stderr)
    return rows, rep, line, left


def run(config: Config, executor: Any = None) -> Result:
    """Run (or resume) ``config``'s sweeps into ``config.out/runs.sqlite`` and analyse them; with
    ``config.report_only`` nothing is simulated (the runs already in the store are used, e.g. of an
    interrupted sweep; points then have fewer seeds); with ``config.estimate`` only that fraction of
    the plan is run (:func:`estimate`). Writes no file but the store: :func:`write` writes the outputs.

    ``executor`` defaults to :func:`evacgym.runs.executors.make_executor` of ``config.workers`` and
    ``config.scheduler``.
    """
    from ...runs.executors import make_executor
    from ...runs.stats import aggregate

    t0 = time.perf_counter()
    plan, out = config.plan, Path(config.out)
    executor = executor if executor is not None else make_executor(config.workers, config.scheduler)
    if config.estimate is not None:
        est = estimate(plan, out, config.estimate, executor=executor, workers=config.workers or None,
                       allow_mixed=config.allow_mixed, progress=config.progress)
        return Result(plan, out, config.command, [], [], None, None, "", time.perf_counter() - t0, estimate=est)
    rows, rep, line, left = _sweep(plan, out, executor, allow_mixed=config.allow_mixed, progress=config.progress,
                                   run_tasks=not config.report_only, max_runs=config.max_runs)
    points = aggregate(rows)
    return Result(plan, out, config.command, rows, points, analyse(plan, points, rows), rep, line,
                  time.perf_counter() - t0, left=left)


_run_config = run


def reproduce(plan: Plan, out: str | Path, *, executor: Any = None, allow_mixed: bool = False,
              progress: bool = True, command: str = "evacgym reproduce", run: bool = True) -> dict:
    """:func:`run` then :func:`write` for a ``plan`` (``executor`` default: a
    :class:`~evacgym.runs.executors.LocalExecutor` on all cores; ``run=False``: report only).

    Returns ``{"report": path, "figures": [paths], "result": analysis, "sweep": SweepReport}``.
    """
    from ...runs.executors import LocalExecutor

    res = _run_config(Config(out=Path(out), plan=plan, allow_mixed=allow_mixed, progress=progress,
                              report_only=not run, command=command), executor or LocalExecutor())
    print("reproduce: figures and report", file=sys.stderr)
    *figs, report = write(res)
    return {"report": report, "figures": figs, "result": res.analysis, "sweep": res.sweep}
