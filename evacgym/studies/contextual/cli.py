"""``evacgym contextual``: the options (:func:`add_arguments`) and the command (:func:`run`): it builds
the :class:`~evacgym.studies.contextual.config.Config` (every option checked) and checks every output
path before any simulation, runs :func:`evacgym.studies.contextual.study.run` (the outputs are
rewritten after every method, so an interrupted study leaves the methods done so far), writes the
files (:func:`evacgym.studies.contextual.report.write`) and prints the tables."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..._cliargs import int_arg, real_arg, step_arg
from . import report, study
from .config import BUILDING, LAYOUTS, MAX_TIME_LIMIT, METHODS, Config

__all__ = ["add_arguments", "run", "main", "command_line"]


def command_line() -> str | None:
    """The shell command of this process if it is ``evacgym contextual …`` (recorded in the outputs)."""
    return "evacgym contextual " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["contextual"] else None


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="runs/contextual", help="output folder (default runs/contextual)")
    p.add_argument("--workers", type=int_arg(0, 1024), default=2,
                   help="local worker processes (default 2; 0: this process, batches on all cores)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address, or 'local' for a LocalCluster")
    p.add_argument("--store", default=None, help="results store (default OUT/runs.sqlite); reruns resume from it")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--layout", default=LAYOUTS[0], choices=list(LAYOUTS))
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
    p.add_argument("--time-limit", type=real_arg(0, MAX_TIME_LIMIT, low_open=True, unit="s"), default=100.0,
                   help="simulated time limit per run [s] (100)")
    p.add_argument("--seed", type=int_arg(0, 2**31 - 1), default=0, help="seed of contexts, training points, methods (0)")
    p.add_argument("--bootstrap", type=int_arg(100, 1_000_000), default=2000, help="bootstrap replicates (2000)")
    p.add_argument("--ppo-envs", type=int_arg(1, 64), default=4, help="PPO episodes per rollout step (4)")
    p.add_argument("--batch", type=int_arg(1, 64), default=4, help="TPE trials per batch (4)")
    g = p.add_argument_group("--layout building (generated building instances; --vd-range/--n-range unused)")
    g.add_argument("--contexts", default="", help="generator ranges NAME=LOW:HIGH,... of n_agents, width_total, "
                   "room_a, room_b, room_c, depth, corridor [m] (default: the generator's)")
    g.add_argument("--train-contexts", type=int_arg(1, 10_000), default=32, help="training buildings (32)")
    g.add_argument("--v-d", type=real_arg(0, 20, low_open=True, unit="m/s"), default=2.0,
                   help="desired speed [m/s] (2)")
    g.add_argument("--seed-pool", type=int_arg(1, 1000), default=30,
                   help="initial conditions the per-instance searches draw from (30)")


def run(args: argparse.Namespace) -> int:
    """Run ``evacgym contextual`` on parsed arguments; 0 on success (bad input raises a one-line ``ValueError``)."""
    from ..._fileio import check_writable

    config = Config.from_args(args, command_line=command_line())
    out = Path(config.out)
    if config.layout == BUILDING:
        return _run_buildings(config, out)
    for name in report.OUTPUT_NAMES:  # before any simulation
        check_writable(out / name, "--out")
    check_writable(config.store or (out / "runs.sqlite"), "--store")
    out.mkdir(parents=True, exist_ok=True)
    res = study.run(config, on_update=lambda partial: report.write(partial, out))
    written = report.write(res, out)
    print(report.markdown(res))
    print("written: " + ", ".join(str(x) for x in written))
    return 0


def _run_buildings(config: Config, out: Path) -> int:
    from ..._fileio import check_writable

    for name in report.BUILDING_OUTPUT_NAMES:
        check_writable(out / name, "--out")
    check_writable(config.store or (out / "runs.sqlite"), "--store")
    out.mkdir(parents=True, exist_ok=True)
    res = study.run(config, on_update=lambda partial: report.write_buildings(partial, out))
    written = report.write_buildings(res, out)
    print(report.buildings_markdown(res))
    print("written: " + ", ".join(str(x) for x in written))
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m evacgym.studies.contextual``: the command without the ``evacgym`` dispatcher."""
    from .._standalone import standalone_main

    return standalone_main("contextual", study.__doc__, add_arguments, run, argv)
