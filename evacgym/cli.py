"""The ``evacgym`` command.

Each subcommand lives in the module that owns its work and provides
``add_arguments(parser)`` and ``run(args) -> int``; this file only dispatches.
Bad arguments print a one-line error and exit with status 2 (argparse's usage errors, and any
``ValueError`` a subcommand raises while checking its inputs). A run that fails (the engine's
:class:`~evacgym.sfm.SimulationError`, an unwritable or full output, a corrupt store) prints a
one-line error and exits with status 1. ``EVACGYM_TRACEBACK=1`` shows the full traceback instead.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: subcommand -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "simulate": ("evacgym.evaluation.simulate_cli", "run one evacuation and print its measurements"),
    "sweep": ("evacgym.evaluation.sweep_cli", "run a parameter sweep into a results store"),
    "reproduce": ("evacgym.evaluation.reproduce", "reproduce the paper's figures and report"),
    "bench": ("evacgym.evaluation.bench", "engine throughput benchmark"),
    "batch-bench": ("evacgym.evaluation.batch_bench", "many evacuations as one batch vs one after another"),
    "accuracy": ("evacgym.evaluation.accuracy", "work-precision study of integrators and steps"),
    "stress": ("evacgym.evaluation.stress", "numerical stability stress tests"),
    "compare": ("evacgym.evaluation.compare", "compare design searchers and door controllers"),
    "contextual": ("evacgym.evaluation.contextual", "benchmark a contextual design policy against per-crowd searches"),
    "calibrate": ("evacgym.evaluation.calibrate", "fit the paper's unstated choices (readings) to target observables"),
    "train": ("evacgym.training.cli", "train RL agents (design, door-control, pedestrians)"),
    "view": ("evacgym.viewer", "write an HTML page of a plan and its evacuation"),
}


from ._cliargs import MAX_SEED, int_arg, real_arg  # noqa: E402,F401  (argument types of the subcommands)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="evacgym", description="Social-force evacuation engine, RL environments and studies.")
    from . import __version__

    parser.add_argument("--version", action="version", version=f"evacgym {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, (module, help_) in COMMANDS.items():
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.startswith("evacgym"):
                continue  # command not built yet
            raise
        p = sub.add_parser(name, help=help_, description=(mod.__doc__ or help_).strip().splitlines()[0])
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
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
