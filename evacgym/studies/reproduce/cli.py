"""``evacgym reproduce``'s command line: :func:`add_arguments` and :func:`run` (parse into a
:class:`~evacgym.studies.reproduce.config.Config`, check the outputs, run, write, print)."""

from __future__ import annotations

import argparse
import sys

from ..._cliargs import step_arg
from .config import Config

__all__ = ["add_arguments", "run", "ESTIMATE_FRACTION", "EXIT_MORE"]

#: ``--estimate`` without a value samples this share of the plan.
ESTIMATE_FRACTION = 0.01
#: Exit status of a ``--max-runs`` piece that left runs of the plan to do (no run failed).
EXIT_MORE = 3


def add_arguments(p: argparse.ArgumentParser) -> None:
    m = p.add_mutually_exclusive_group()
    m.add_argument("--quick", action="store_true", help="coarse grid, 3 seeds per point (default)")
    m.add_argument("--full", action="store_true", help="the paper's grid with 30 seeds per point")
    p.add_argument("--out", required=True, help="output folder (store, figures, REPORT.md)")
    p.add_argument("--workers", type=int, default=None, help="local worker processes (default all cores; 0 = serial)")
    p.add_argument("--scheduler", help="Dask scheduler address (tcp://host:port) or 'local'")
    p.add_argument("--allow-mixed", dest="allow_mixed", action="store_true",
                   help="accept a store holding runs of another engine version or dt")
    p.add_argument("--no-progress", dest="no_progress", action="store_true", help="no progress bar")
    p.add_argument("--report-only", dest="report_only", action="store_true",
                   help="run nothing: write figures and report from the runs already in the store")
    p.add_argument("--estimate", type=float, metavar="FRACTION", nargs="?", const=ESTIMATE_FRACTION,
                   help="run only a random FRACTION of the plan (default %(const)g; kept in the store) and print "
                        "the estimated cost of the whole plan")
    p.add_argument("--max-runs", dest="max_runs", type=int, metavar="K",
                   help="run at most K of the plan's missing runs, write the report of what is stored, and exit "
                        f"{EXIT_MORE} while runs are left (run the same command again for the next piece)")
    o = p.add_argument_group("overrides of the preset (e.g. to shrink a test)")
    o.add_argument("--d", help="vestibule widths, e.g. '2,4' or '2:5'")
    o.add_argument("--w", help="vestibule door widths for both layouts")
    o.add_argument("--w-one", dest="w_one", help="1-door widths")
    o.add_argument("--w-two", dest="w_two", help="2-doors total widths")
    o.add_argument("--vd", help="desired speeds for the J(w) figures (the report uses 6 when present)")
    o.add_argument("--seeds", type=int, help="seeds per point (N = --n)")
    o.add_argument("--seed-base", dest="seed_base", type=int, help="first seed (default 0)")
    o.add_argument("--n", type=int, help="agents (default 200)")
    o.add_argument("--none-w", dest="none_w", help="exit widths of the no-vestibule J(w) figure")
    o.add_argument("--none-vd", dest="none_vd", help="desired speeds of the no-vestibule J(w) figure")
    o.add_argument("--n-large", dest="n_large", type=int, help="agents of the large-crowd figure (default 600)")
    o.add_argument("--seeds-large", dest="seeds_large", type=int, help="seeds per point at --n-large (0 skips it)")
    o.add_argument("--d-large", dest="d_large", help="vestibule widths at --n-large")
    o.add_argument("--w-large", dest="w_large", help="door widths at --n-large")
    o.add_argument("--dt", type=step_arg(), help="time step [s], dividing the 0.5 s sample interval "
                                                 "(default: the engine's default)")
    o.add_argument("--reading", help="the reading of the paper's unstated choices the runs use (evacgym.sfm.readings: "
                                     "spec, paper-literal, exit-slip, or a JSON file; 'none': the engine's options; "
                                     "default: the paper's reading, PAPER_READING = exit-slip)")
    o.add_argument("--time-limit", dest="time_limit", type=float, help="simulated time limit [s] (default 300)")
    o.add_argument("--time-limit-large", dest="time_limit_large", type=float,
                   help="time limit at --n-large [s] (default 600)")


def check_outputs(config: Config) -> None:
    """The outputs before any run: the store (not through a link out of ``--out``) and the report
    (or ``estimate.json``) writable; one-line ``ValueError`` otherwise."""
    from ..._fileio import check_link, check_writable

    check_link(config.out / "runs.sqlite", "store")
    check_writable(config.out / ("estimate.json" if config.estimate is not None else "REPORT.md"), "--out")


def run(args: argparse.Namespace) -> int:
    from ...runs.executors import make_executor
    from . import study
    from .report import write

    config = Config.from_args(args)
    check_outputs(config)
    executor = make_executor(config.workers, config.scheduler)
    if config.estimate is not None:
        res = study.run(config, executor)
        path, = write(res)
        est = res.estimate
        print(f"reproduce {config.plan.name}: {est['runs']} runs planned; sampled {est['fraction']:g} of them")
        for n, g in est["by_n"].items():
            print(f"  N = {n}: {g['planned']} runs planned, {g['sampled']} sampled, "
                  f"{g['mean_core_s']:.2f} core-s per run")
        print(f"reproduce {config.plan.name}: {est['runs']} runs ≈ {est['core_hours']:.2f} core-hours, "
              f"≈ {est['wall_minutes']:.1f} min on {est['workers']} workers; wrote {path}")
        return 0
    try:
        res = study.run(config, executor)
    except KeyboardInterrupt:
        print(f"interrupted: finished runs are safe in {config.out / 'runs.sqlite'}; re-run to resume",
              file=sys.stderr)
        return 130
    print("reproduce: figures and report", file=sys.stderr)
    *figs, report = write(res)
    print(f"wrote {report} and {len(figs)} figures to {args.out}")
    from .analysis import NOT_MEASURED

    for r in res.analysis["rows"]:
        tag = "  -" if r["agrees"] == NOT_MEASURED else f"{r['agrees']:>3}"
        print(f"  [{tag}] {r['id']}: {r['quantity']}: {r['ours']}")
    if config.report_only:
        if res.left:
            print(f"  ({res.left} runs of the plan are not in the store yet)")
        return 0
    if not res.sweep.complete:
        return 1
    if res.left:
        print(f"  ({res.left} runs of the plan left: run the same command again to continue)")
        return EXIT_MORE
    return 0
