"""``evacgym compare``: the options (:func:`add_arguments`) and the command (:func:`run`): it checks
every output path and builds the :class:`~evacgym.studies.compare.config.Config` (every option
checked) before any simulation, runs :func:`evacgym.studies.compare.study.run`, writes the files
(:func:`evacgym.studies.compare.report.write`) and prints the tables."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..._cliargs import step_arg
from . import report, study
from .config import ALL_CONTROLLERS, ALL_SEARCHERS, CONTROLLER_NAMES, LAYOUTS, SEARCHER_NAMES, Config

__all__ = ["add_arguments", "run", "main", "command_line"]


def command_line() -> str | None:
    """The shell command of this process if it is ``evacgym compare …`` (recorded in the outputs)."""
    return "evacgym compare " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["compare"] else None


def add_arguments(p: argparse.ArgumentParser) -> None:
    from ...training.train_door_control import add_env_arguments

    p.add_argument("--part", default="all", choices=["all", "design", "doors"], help="what to compare (default all)")
    p.add_argument("--out", default="runs/compare", help="output folder (default runs/compare)")
    p.add_argument("--workers", type=int, default=None, help="local worker processes (default or 0: this process, each generation one batch on all cores)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address, or 'local' for a LocalCluster")
    p.add_argument("--store", default=None, help="results store (default OUT/runs.sqlite); reruns resume from it")
    p.add_argument("--no-progress", action="store_true")
    g = p.add_argument_group("design problem (VestibuleDesign-v1 under --reading, or Design-v0 for any other scene family)")
    g.add_argument("--layout", "--family", dest="layout", default=",".join(LAYOUTS),
                   help=f"comma-separated registered scene families, each compared on its own (default "
                        f"{','.join(LAYOUTS)}); --family is the same option")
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
    g.add_argument("--reading", default="auto",
                   help="reading of the paper's unstated choices the design runs use: 'auto' (default: the paper's "
                        "reading, evacgym.sfm.readings.PAPER_READING, on the paper's families; the engine's options "
                        "on others), 'none', a name (spec, paper-literal, exit-slip) or a reading JSON file")
    s = p.add_argument_group("searchers")
    s.add_argument("--searchers", default=",".join(SEARCHER_NAMES), help=f"subset of {','.join(ALL_SEARCHERS)} (default {','.join(SEARCHER_NAMES)})")
    s.add_argument("--budgets", default="0.05,0.1,0.25,0.5,1",
                   help="fractions in (0, 1] of the full grid's simulations (0.05,0.1,0.25,0.5,1), or whole "
                        "numbers of designs >= 2, each evaluated on --k initial conditions (e.g. 100,300,1000: "
                        "absolute budgets, for a family whose lattice is one design or too large to run)")
    s.add_argument("--searcher-seeds", type=int, default=3, help="seeds per searcher (3)")
    s.add_argument("--seed", type=int, default=0, help="first searcher seed (0)")
    s.add_argument("--batch", type=int, default=4, help="designs per generation (random, TPE, PPO/SAC envs; 4)")
    s.add_argument("--reeval-seeds", type=int, default=10, help="fresh initial conditions for re-evaluation (10)")
    s.add_argument("--reference-seeds", type=int, default=10,
                   help="initial conditions of the reference full grid (10; 0 = no reference)")
    add_env_arguments(p, prefix="door-", layouts=True)
    dg = p.add_argument_group("door controllers")
    dg.add_argument("--controllers", default=",".join(CONTROLLER_NAMES),
                    help=f"subset of {','.join(ALL_CONTROLLERS)} (default {','.join(CONTROLLER_NAMES)}; "
                         "schedule: the best open-loop release schedule, building only)")
    dg.add_argument("--door-seeds", type=int, default=10, help="fresh evaluation seeds (10)")
    dg.add_argument("--door-select-seeds", type=int, default=5, help="seeds that choose the best static opening (5)")
    dg.add_argument("--best-static-w", type=float, default=None, help="skip the selection: best static door width")
    dg.add_argument("--door-static-levels", default=None, metavar="F,F,...",
                    help="scenes with several doors and no single door width (building): each door's openings "
                         "in the grid the best static opening is selected on, levels ** doors designs (default "
                         "0.4,0.6,0.8,1: 64 designs for building's 3 doors)")
    dg.add_argument("--best-static-openings", default=None, metavar="F,F,...",
                    help="such a scene: skip the selection, one opening in (0, 1] per door")
    dg.add_argument("--door-schedule-trials", type=int, default=60,
                    help="TPE trials of the schedule controller's search, each on every selection seed (60)")
    dg.add_argument("--door-schedule-max-delay", type=float, default=None,
                    help="largest release delay of the schedule search [s] (default: 10 or half the "
                         "--door-time-limit, the smaller)")
    dg.add_argument("--door-ppo", default=None,
                    help="comma-separated model.zip files from 'evacgym train door-control' (same env options), "
                         "one per training seed; '{layout}' in a path is replaced by each door layout")
    dg.add_argument("--rho-target", type=float, default=2.5, help="density-threshold target [agents/m²] (2.5)")
    dg.add_argument("--rho-band", type=float, default=0.5, help="half-width of its dead band (0.5)")
    dg.add_argument("--threshold-step", type=float, default=0.25, help="opening change per decision (0.25)")
    dg.add_argument("--threshold-min", type=float, default=0.2, help="smallest opening (0.2)")
    dg.add_argument("--threshold-initial", default="best-static",
                    help="opening at the start: 'best-static' (default), 'open', or a number in [0, 1]")


def run(args: argparse.Namespace) -> int:
    """Run ``evacgym compare`` on parsed arguments; 0 on success (bad input raises a one-line ``ValueError``)."""
    from ..._fileio import check_writable

    out = Path(args.out)
    # every output path and both parts' options before any simulation: the design part may take hours
    for name in report.output_names(args.part):
        check_writable(out / name, "--out")
    if args.store:
        check_writable(args.store, "--store")
    if args.part != "design":  # the door episodes' store beside the results store
        check_writable(study.episode_store_of(Path(args.store) if args.store else out / "runs.sqlite"), "--store")
    config = Config.from_args(args, command_line=command_line())
    out.mkdir(parents=True, exist_ok=True)
    result = study.run(config)
    written = report.write(result, out)
    print(report.markdown(result))
    print("written: " + ", ".join(str(x) for x in written))
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m evacgym.studies.compare``: the command without the ``evacgym`` dispatcher."""
    from .._standalone import standalone_main

    return standalone_main("compare", study.__doc__, add_arguments, run, argv)
