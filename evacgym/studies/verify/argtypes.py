"""argparse ``type=`` helpers that reject out-of-range numbers at parse time.

A bad value becomes ``evacgym <cmd>: error: argument --flag: must be a number in (0, 600], got '-1'``
and exit status 2 (argparse names the flag; the range is in the message). The single-value parsers
are those of :mod:`evacgym._cliargs` (one implementation for every subcommand); this module adds
the comma-separated lists.
"""

from __future__ import annotations

import argparse
from typing import Callable, TypeVar

from ..._cliargs import int_arg, real_arg

__all__ = ["bounded_float", "bounded_int", "bounded_floats", "bounded_ints"]

T = TypeVar("T")


def bounded_float(lo: float, hi: float, *, lo_open: bool = False, hi_open: bool = False) -> Callable[[str], float]:
    """A parser of one finite float in the interval ``lo..hi`` (open ends as asked)."""
    return real_arg(lo, hi, low_open=lo_open, high_open=hi_open)


def bounded_int(lo: int, hi: int) -> Callable[[str], int]:
    """A parser of one integer in ``[lo, hi]``."""
    return int_arg(lo, hi)


def _comma_list(one: Callable[[str], T], name: str) -> Callable[[str], list[T]]:
    """A parser of a non-empty comma-separated list, each entry parsed by ``one``."""
    def parse(text: str) -> list[T]:
        vals = [one(v) for v in text.split(",") if v.strip()]
        if not vals:
            raise argparse.ArgumentTypeError("empty list")
        return vals
    parse.__name__ = name
    return parse


def bounded_floats(lo: float, hi: float, *, lo_open: bool = False, hi_open: bool = False) -> Callable[[str], list[float]]:
    """A parser of a non-empty comma-separated list of floats, each in ``lo..hi``."""
    return _comma_list(bounded_float(lo, hi, lo_open=lo_open, hi_open=hi_open), "float list")


def bounded_ints(lo: int, hi: int) -> Callable[[str], list[int]]:
    """A parser of a non-empty comma-separated list of integers, each in ``[lo, hi]``."""
    return _comma_list(bounded_int(lo, hi), "int list")
