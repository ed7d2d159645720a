"""``evacgym calibrate``'s command line: :func:`add_arguments` and :func:`run` (parse into a
:class:`~evacgym.studies.calibrate.config.Config`, check the output folder, run, write, print)."""

from __future__ import annotations

import argparse
import os
import pathlib
import sys

from ..._cliargs import int_arg
from ..._fileio import check_writable
from .config import SEARCHERS, Config

__all__ = ["add_arguments", "check_outputs", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--targets", default="paper",
                   help="'paper' (SPEC §6 values), 'paper-landscape' (SPEC §6 and the paper's statements as value "
                        "and shape targets), 'paper-landscape-core' (its part at d = 4 and the bare room, v_d = 6: for "
                        "searching readings), a .json/.toml target file, or a CSV of scene,observable,value,uncertainty")
    p.add_argument("--score-only", action="store_true",
                   help="no search: score --reading on --seeds seeds (from the run store in --out, simulating what "
                        "is missing) and write targets_report.json/.md")
    p.add_argument("--table", default=None, metavar="DIR,DIR,...",
                   help="no run: combine the targets reports of these --score-only folders into one statement x "
                        "reading table, --out/readings_table.{md,json}")
    p.add_argument("--reading", default=None, help="with --score-only: the reading scored (default --base)")
    p.add_argument("--seed-base", dest="seed_base", type=int_arg(0, 10**9), default=0,
                   help="with --score-only: the first seed scored (default 0; above every seed a fitted reading "
                        "saw to score it on fresh seeds)")
    p.add_argument("--base", default="paper-literal", help="reading whose other options stay fixed")
    p.add_argument("--option", action="append", default=[], metavar="NAME=LO:HI|A,B",
                   help="an option to fit: a range (continuous) or values (categorical); repeatable")
    p.add_argument("--searcher", default="tpe", choices=SEARCHERS)
    p.add_argument("--budget", type=int, default=16, help="trials (default 16)")
    p.add_argument("--grid-points", type=int, default=5, help="points per continuous option with --searcher grid")
    p.add_argument("--seeds", type=int, default=4, help="seeds per trial (default 4)")
    p.add_argument("--max-seeds", type=int, default=12, help="most seeds an incumbent gets in the search (default 12)")
    p.add_argument("--final-seeds", type=int, default=20, help="seeds of the final evaluation (default 20)")
    p.add_argument("--top", type=int, default=1, help="best trials evaluated at --final-seeds (default 1)")
    p.add_argument("--compare", default="spec,paper-literal",
                   help="readings evaluated next to the best at --final-seeds (comma-separated; '' for none)")
    p.add_argument("--sens-seeds", type=int, default=6, help="seeds per sensitivity point (0: no table)")
    p.add_argument("--sens-option", action="append", default=[], metavar="NAME=LO:HI|A,B",
                   help="a further option varied (not fitted) in the sensitivity table; repeatable")
    p.add_argument("--name", default="calibrated", help="name of the best reading")
    p.add_argument("--n", type=int, default=200, help="agents (default 200)")
    p.add_argument("--vd", type=float, default=6.0, help="desired speed [m/s] (default 6)")
    p.add_argument("--time-limit", type=float, default=120.0, help="simulated time limit [s] (default 120)")
    p.add_argument("--dt", type=float, default=None, help="time step (default the engine's)")
    p.add_argument("--integrator", default=None, help="integrator (default the engine's)")
    p.add_argument("--workers", type=int, default=1,
                   help="threads for the simulations in this process (default 1); with --scheduler local, the "
                        "LocalCluster's processes")
    p.add_argument("--scheduler", default=None,
                   help="run the simulations on Dask: a scheduler address (tcp://host:port) or 'local' for a "
                        "LocalCluster (as evacgym sweep); the workers must import evacgym and see --out")
    p.add_argument("--seed", type=int, default=0, help="searcher seed")
    p.add_argument("--out", default="calibration", help="output directory (also the run store; resumes)")


def check_outputs(out: pathlib.Path) -> None:
    """The output folder and every file written there: writable, no symlink leading out of it."""
    from .study import CLAIMS_NAME, LOCK_NAME, OUTPUT_NAMES, READINGS_DIR, STORE_NAME, check_inside

    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {str(out)!r} is a file, not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"--out {str(out)!r}: cannot create the folder: {exc.strerror or exc}") from None
    for name in (STORE_NAME, LOCK_NAME, CLAIMS_NAME, READINGS_DIR) + OUTPUT_NAMES:
        check_inside(out, out / name)
    for name in OUTPUT_NAMES + (CLAIMS_NAME,):
        check_writable(out / name, "output")
    store = out / STORE_NAME
    if store.is_dir():
        raise ValueError(f"run store {str(store)!r} is a folder, not a file")
    if store.exists() and not os.access(store, os.R_OK | os.W_OK):
        raise ValueError(f"run store {str(store)!r} is not readable and writable")
    if (out / READINGS_DIR).exists() and not (out / READINGS_DIR).is_dir():
        raise ValueError(f"{str(out / READINGS_DIR)!r} is a file, not a folder")


def run(args: argparse.Namespace) -> int:
    from . import study
    from .report import markdown, write

    if args.table is not None:
        from .table import write_table

        sources = [s for s in args.table.split(",") if s.strip()]
        pj, pm, md = write_table(sources, args.out)
        print(md)
        print(f"wrote {pj}, {pm}")
        return 0
    # Every argument and output path is checked here, before the first simulation.
    config = Config.from_args(args)
    out = config.out
    check_outputs(out)
    try:
        result = study.run(config)
    except study.RunFailure as exc:
        print(f"evacgym calibrate: {exc}", file=sys.stderr)
        return 1
    paths = write(result, out)
    print(markdown(result))
    if result.score_only:
        print(f"wrote {paths[0]}, {paths[1]}")
    else:
        print(f"wrote {paths[0]}, {paths[1]} (use: --reading {paths[1]})")
    return 0
