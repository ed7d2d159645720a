"""Argument types shared by the ``evacgym`` subcommands: bounded numbers with one-line errors.

argparse turns the ``ArgumentTypeError`` these raise into a one-line usage error naming the flag
(exit 2). A utility module (it imports no other evacgym module), so every layer may use it.
"""

from __future__ import annotations

import argparse
import math
from typing import Callable

__all__ = ["MAX_SEED", "real_arg", "int_arg"]

#: Largest seed a results store can hold (SQLite's signed 64-bit INTEGER).
MAX_SEED = 2**63 - 1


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
