"""``python -m evacgym.studies.<command>``: a study command without the ``evacgym`` dispatcher."""

from __future__ import annotations

import argparse
from typing import Callable


def standalone_main(command: str, doc: str | None, add_arguments: Callable[[argparse.ArgumentParser], None],
                    run: Callable[[argparse.Namespace], int], argv: list[str] | None = None) -> int:
    """Parse ``argv`` for ``evacgym COMMAND`` and run it; bad input is one line and exit 2, as the
    ``evacgym`` dispatcher prints it."""
    parser = argparse.ArgumentParser(prog=f"evacgym {command}", description=(doc or "").splitlines()[0] if doc else None)
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except ValueError as exc:
        parser.exit(2, f"{parser.prog}: error: {exc}\n")
    return 2  # unreachable: parser.exit raises SystemExit
