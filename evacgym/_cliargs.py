"""Argument types shared by the ``evacgym`` subcommands: bounded numbers with one-line errors.

argparse turns the ``ArgumentTypeError`` these raise into a one-line usage error naming the flag
(exit 2). A utility module (it imports no other evacgym module), so every layer may use it.
"""

from __future__ import annotations

import argparse
import math
from typing import Callable

__all__ = ["MAX_SEED", "SAMPLE_INTERVAL", "real_arg", "int_arg", "step_arg", "check_step"]

#: Largest seed a results store can hold (SQLite's signed 64-bit INTEGER).
MAX_SEED = 2**63 - 1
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
    lo, hi = ("(" if low_open else "["), (")" if high_open else "]")
    rng = f"{lo}{low:g}, {high:g}{hi}" + (f" {unit}" if unit else "")

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number in {rng}, got {text!r}") from None
        if not math.isfinite(v) or (v <= low if low_open else v < low) or (v >= high if high_open else v > high):
            raise argparse.ArgumentTypeError(f"must be a number in {rng}, got {text!r}")
        return v

    parse.__name__ = "number"
    return parse


def int_arg(low: int, high: int) -> Callable[[str], int]:
    """An argparse ``type``: an integer in ``[low, high]`` (decimal digits only)."""

    def parse(text: str) -> int:
        t = text.strip()
        if not (t.lstrip("+-").isdigit()):
            raise argparse.ArgumentTypeError(f"expected an integer in [{low}, {high}], got {text!r}")
        v = int(t)
        if not low <= v <= high:
            raise argparse.ArgumentTypeError(f"must be an integer in [{low}, {high}], got {text!r}")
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
