"""``evacgym frontier``: the options (:func:`add_arguments`) and the command (:func:`run`): every output
path and option is checked before any simulation; then :func:`evacgym.studies.frontier.study.run`,
the files (:func:`evacgym.studies.frontier.report.write`) and the tables on stdout."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from ..._cliargs import step_arg
from . import report, study

__all__ = ["add_arguments", "run", "main"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    d = study.Config()
    p.add_argument("--family", default=d.family, help=f"comma-separated design families ({d.family})")
    p.add_argument("--out", default=d.out, help=f"output folder ({d.out})")
    p.add_argument("--workers", type=int, default=None, help="local worker processes (default or 0: this process)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address, or 'local'")
    p.add_argument("--store", default=None, help="results store (default OUT/runs.sqlite); reruns resume from it")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--n-agents", type=int, default=d.n_agents, help=f"agents ({d.n_agents})")
    p.add_argument("--vd", type=float, default=d.vd, help=f"desired speed [m/s] ({d.vd:g})")
    p.add_argument("--dt", type=step_arg(), default=None, help="engine step [s] (default: the env's)")
    p.add_argument("--time-limit", type=float, default=d.time_limit, help=f"simulated time limit [s] ({d.time_limit:g})")
    p.add_argument("--k", type=int, default=d.k, help=f"initial conditions per design evaluation ({d.k})")
    p.add_argument("--seed-pool", type=int, default=d.seed_pool, help=f"search initial conditions: range(seed_pool) ({d.seed_pool})")
    p.add_argument("--resolution", type=float, default=d.resolution,
                   help="design lattice [the parameters' units]; 0 (default) searches the continuous box")
    p.add_argument("--overlap-weight", type=float, default=d.overlap_weight,
                   help=f"the env reward's overlap weight, for the weighted-sum optimum ({d.overlap_weight:g})")
    p.add_argument("--flow-weight", type=float, default=d.flow_weight, help=f"its flow weight ({d.flow_weight:g})")
    p.add_argument("--samplers", default=d.samplers, help=f"subset of {','.join(study.SAMPLERS)} ({d.samplers})")
    p.add_argument("--budgets", default=d.budgets, help=f"numbers of designs, each on --k initial conditions ({d.budgets})")
    p.add_argument("--sampler-seeds", type=int, default=d.sampler_seeds, help=f"seeds per sampler ({d.sampler_seeds})")
    p.add_argument("--seed", type=int, default=d.seed, help=f"first sampler seed ({d.seed})")
    p.add_argument("--batch", type=int, default=d.batch, help=f"designs asked at a time ({d.batch})")
    p.add_argument("--population", type=int, default=d.population, help=f"NSGA-II population ({d.population})")
    p.add_argument("--reeval-seeds", type=int, default=d.reeval_seeds, help=f"fresh initial conditions ({d.reeval_seeds})")
    p.add_argument("--weighted", default=d.weighted,
                   help=f"single-objective searcher for the env's weighted-sum optimum, or 'none' ({d.weighted})")


def command_line() -> str | None:
    return "evacgym frontier " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["frontier"] else None


def run(args: argparse.Namespace) -> int:
    """Run ``evacgym frontier``; 0 on success (bad input raises a one-line ``ValueError``)."""
    from ..._fileio import check_writable

    out = Path(args.out)
    for name in report.OUTPUT_NAMES:
        check_writable(out / name, "--out")
    if args.store:
        check_writable(args.store, "--store")
    given = vars(args)
    config = study.Config(**{f.name: given[f.name] for f in dataclasses.fields(study.Config) if f.name in given},
                          command_line=command_line())
    out.mkdir(parents=True, exist_ok=True)
    result = study.run(config)
    written = report.write(result, out)
    print(report.markdown(result))
    print("written: " + ", ".join(str(x) for x in written))
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m evacgym.studies.frontier``."""
    from .._standalone import standalone_main

    return standalone_main("frontier", study.__doc__, add_arguments, run, argv)
