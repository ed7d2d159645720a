"""The ``evacgym`` command.

Each subcommand lives in the module that owns its work and provides
``add_arguments(parser)`` and ``run(args) -> int``; this file only dispatches, and imports only the
module of the subcommand it runs (``evacgym simulate`` loads no study).
Bad arguments print a one-line error and exit with status 2 (argparse's usage errors, and any
``ValueError`` a subcommand raises while checking its inputs). A run that fails (the engine's
:class:`~evacgym.sfm.SimulationError`, an unwritable or full output, a corrupt store) prints a
one-line error and exits with status 1. ``EVACGYM_TRACEBACK=1`` shows the full traceback instead.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Iterable, Sequence

#: subcommand -> (module, one-line help). The module provides ``add_arguments(parser)`` and
#: ``run(args) -> int``; it is imported only when its subcommand is chosen (or its parser is built).
COMMANDS: dict[str, tuple[str, str]] = {
    "simulate": ("evacgym.runs.simulate_cli", "run one evacuation and print its measurements"),
    "sweep": ("evacgym.runs.sweep_cli", "run a parameter sweep into a results store"),
    "reproduce": ("evacgym.studies.reproduce", "reproduce the paper's figures and report"),
    "bench": ("evacgym.studies.verify.bench", "engine throughput benchmark"),
    "batch-bench": ("evacgym.studies.verify.batch_bench", "many evacuations as one batch vs one after another"),
    "accuracy": ("evacgym.studies.verify.accuracy", "work-precision study of integrators and steps"),
    "stress": ("evacgym.studies.verify.stress", "numerical stability stress tests"),
    "compare": ("evacgym.studies.compare", "compare design searchers and door controllers"),
    "frontier": ("evacgym.studies.frontier", "the flow–overlap front of a design family (multi-objective samplers)"),
    "contextual": ("evacgym.studies.contextual", "benchmark a contextual design policy against per-crowd searches"),
    "calibrate": ("evacgym.studies.calibrate", "fit the paper's unstated choices (readings) to target observables"),
    "train": ("evacgym.training.cli", "train RL agents (design, door-control, pedestrians)"),
    "view": ("evacgym.viewer", "write an HTML page of a plan and its evacuation"),
}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser(commands: Iterable[str] | None = None) -> argparse.ArgumentParser:
    """The ``evacgym`` parser. Only the subcommands in ``commands`` (default: all) get their
    arguments, which imports their modules; the others are listed with their one-line help."""
    parser = _Parser(prog="evacgym", description="Social-force evacuation engine, RL environments and studies.")
    from . import __version__

    parser.add_argument("--version", action="version", version=f"evacgym {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    chosen = set(COMMANDS) if commands is None else set(commands)
    for name, (module, help_) in COMMANDS.items():
        if name not in chosen:
            sub.add_parser(name, help=help_, description=help_)
            continue
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.startswith("evacgym"):
                continue  # command not built yet
            raise
        doc = sys.modules[mod.run.__module__].__doc__ or mod.__doc__ or help_
        p = sub.add_parser(name, help=help_, description=doc.strip().splitlines()[0])
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def _command_of(argv: Sequence[str]) -> str | None:
    """The subcommand named in ``argv`` (the first word that is not an option: the top-level
    options take no value), or ``None``."""
    return next((a for a in argv if not a.startswith("-")), None)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser([c] if (c := _command_of(argv)) in COMMANDS else [])
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    import os
    import sqlite3

    from .sfm.errors import SimulationError

    if os.environ.get("EVACGYM_TRACEBACK"):
        return int(args._run(args) or 0)
    try:
        return int(args._run(args) or 0)
    except SimulationError as exc:  # a run left the model's physical regime: a result, not a bug
        print(f"evacgym {args.command}: simulation failed: {_one_line(exc)}", file=sys.stderr)
        return 1
    except ValueError as exc:  # bad input (checked before running)
        print(f"evacgym {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except (OSError, sqlite3.Error) as exc:  # unwritable or full disk, corrupt database
        what = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        where = f" ({exc.filename})" if isinstance(exc, OSError) and exc.filename else ""
        print(f"evacgym {args.command}: error: {what}{where}", file=sys.stderr)
        return 1


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


if __name__ == "__main__":
    sys.exit(main())
