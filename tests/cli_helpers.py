"""Running ``evacgym`` in the test process, as the console script would, with its output captured."""

from __future__ import annotations

import contextlib
import io
import os
from dataclasses import dataclass
from pathlib import Path

from evacgym.cli import main


@dataclass
class Ran:
    returncode: int
    stdout: str
    stderr: str


def cli(args: list[str], cwd: Path | None = None) -> Ran:
    """Run ``evacgym ARGS`` in this process (argparse's exits included) from ``cwd``."""
    out, err = io.StringIO(), io.StringIO()
    old = os.getcwd()
    if cwd is not None:
        os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                rc = main(args)
            except SystemExit as exc:  # argparse's usage errors
                rc = exc.code
    finally:
        os.chdir(old)
    return Ran(int(rc or 0), out.getvalue(), err.getvalue())
