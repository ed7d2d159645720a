"""argparse ``type=`` helpers that reject out-of-range numbers at parse time.

A bad value becomes ``evacgym <cmd>: error: argument --flag: must be in (0, 600], got -1`` and
exit status 2 (argparse names the flag; the range is in the message).
"""

from __future__ import annotations

import argparse
import math
from typing import Callable


def _range_text(lo: float, hi: float, lo_open: bool, hi_open: bool) -> str:
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def bounded_float(lo: float, hi: float, *, lo_open: bool = False, hi_open: bool = False) -> Callable[[str], float]:
    """A parser of one finite float in the interval ``lo..hi`` (open ends as asked)."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from exc
        if not math.isfinite(v) or (v <= lo if lo_open else v < lo) or (v >= hi if hi_open else v > hi):
            raise argparse.ArgumentTypeError(f"must be in {_range_text(lo, hi, lo_open, hi_open)}, got {text}")
        return v
    parse.__name__ = "float"
    return parse


def bounded_int(lo: int, hi: int) -> Callable[[str], int]:
    """A parser of one integer in ``[lo, hi]``."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from exc
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"must be in [{lo}, {hi}], got {text}")
        return v
    parse.__name__ = "int"
    return parse


def bounded_floats(lo: float, hi: float, *, lo_open: bool = False, hi_open: bool = False) -> Callable[[str], list[float]]:
    """A parser of a non-empty comma-separated list of floats, each in ``lo..hi``."""
    one = bounded_float(lo, hi, lo_open=lo_open, hi_open=hi_open)

    def parse(text: str) -> list[float]:
        vals = [one(v) for v in text.split(",") if v.strip()]
        if not vals:
            raise argparse.ArgumentTypeError("empty list")
        return vals
    parse.__name__ = "float list"
    return parse


def bounded_ints(lo: int, hi: int) -> Callable[[str], list[int]]:
    """A parser of a non-empty comma-separated list of integers, each in ``[lo, hi]``."""
    one = bounded_int(lo, hi)

    def parse(text: str) -> list[int]:
        vals = [one(v) for v in text.split(",") if v.strip()]
        if not vals:
            raise argparse.ArgumentTypeError("empty list")
        return vals
    parse.__name__ = "int list"
    return parse
