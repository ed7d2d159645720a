"""Argument types shared by the ``evacgym`` subcommands: bounded numbers with one-line errors.

argparse turns the ``ArgumentTypeError`` these raise into a one-line usage error naming the flag
(exit 2). A utility module (it imports only the other utility modules: the ranges and their text
are :mod:`evacgym._checks`', the largest seed :mod:`evacgym._seeds`'), so every layer may use it.
"""

from __future__ import annotations

import argparse
import math
import re
from typing import Callable

from ._checks import int_range, interval, within
from ._seeds import MAX_SEED

__all__ = ["MAX_SEED", "SAMPLE_INTERVAL", "real_arg", "int_arg", "step_arg", "check_step"]

#: The measurements' sample interval [s] (``evacgym.sfm.simulate``'s default): a measured run's step
#: must divide it.
SAMPLE_INTERVAL = 0.5
#: Largest step the engine accepts [s].
MAX_STEP = 0.05
_STEP_EXAMPLES = "1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 2.5e-3, 5e-3, 0.01"


def real_arg(low: float, high: float, *, low_open: bool = False, high_open: bool = False,
             unit: str = "") -> Callable[[str], float]:
    """An argparse ``type``: a finite float in the interval (ends open as asked); argparse turns
    the ``ArgumentTypeError`` into a one-line usage error naming the flag (exit 2)."""
    rng = interval(low, high, low_open=low_open, high_open=high_open, unit=unit)

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number in {rng}, got {text!r}") from None
        if not math.isfinite(v) or not within(v, low, high, low_open=low_open, high_open=high_open):
            raise argparse.ArgumentTypeError(f"must be a number in {rng}, got {text!r}")
        return v

    parse.__name__ = "number"
    return parse


def int_arg(low: int, high: int | float = math.inf) -> Callable[[str], int]:
    """An argparse ``type``: an integer in ``[low, high]`` (decimal digits with an optional sign;
    no upper end by default)."""
    rng = int_range(low, high)

    def parse(text: str) -> int:
        t = text.strip()
        if not re.fullmatch(r"[+-]?[0-9]+", t):
            raise argparse.ArgumentTypeError(f"expected an integer {rng}, got {text!r}")
        v = int(t)
        if not low <= v <= high:
            raise argparse.ArgumentTypeError(f"must be an integer {rng}, got {text!r}")
        return v

    parse.__name__ = "integer"
    return parse


def check_step(dt: float, flag: str = "--dt") -> float:
    """``dt`` [s] if it is a step of a measured run: in ``(0, 0.05]`` and dividing the 0.5 s sample
    interval; ``ValueError`` naming ``flag`` and the allowed values otherwise."""
    allowed = (f"a step in (0, {MAX_STEP:g}] s that divides the {SAMPLE_INTERVAL:g} s sample interval "
               f"(e.g. {_STEP_EXAMPLES})")
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or not 0 < dt <= MAX_STEP:
        raise ValueError(f"{flag} must be {allowed}, got {dt!r}")
    k = round(SAMPLE_INTERVAL / dt)
    if k < 1 or abs(k * dt - SAMPLE_INTERVAL) > 1e-9 * SAMPLE_INTERVAL:
        raise ValueError(f"{flag} must be {allowed}, got {dt:g}")
    return float(dt)


def step_arg() -> Callable[[str], float]:
    """An argparse ``type``: a time step [s] of a measured run (see :func:`check_step`)."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a time step in (0, {MAX_STEP:g}] s, got {text!r}") from None
        try:
            return check_step(v, "it")
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc).replace("it must be", "must be", 1)) from None

    parse.__name__ = "time step"
    return parse
