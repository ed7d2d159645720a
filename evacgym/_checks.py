"""Value checks shared by every layer: each raises a one-line ``ValueError`` naming the parameter
and the values it allows.

A utility module (it imports no other evacgym module), so the engine, the environments, the runs
and the commands check their arguments with the same code and the same wording:

* ``{name} must be in {range}, got {value!r}`` for a real number outside its interval;
* ``{name} must be a finite real number in {range}, got {value!r}`` for something that is not a
  real number at all (a string, a bool, a complex number, NaN, ±inf outside the interval);
* ``{name} must be an integer in [low, high], got {value!r}`` (``an integer >= low`` without an
  upper end);
* ``{name} must be one of (...), got {value!r}``.

Real numbers are Python ``int``/``float`` and numpy integer/floating scalars; bools (numpy bools
included) are refused everywhere, although Python counts them as integers. NaN is always refused;
an infinite value is accepted only by an interval closed at that infinity (``[0, inf]`` holds
``inf``, ``[0, inf)`` does not; :func:`real`'s default interval ``[-inf, inf]`` holds both).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

__all__ = ["is_real", "is_integer", "plain_real", "interval", "int_range", "within", "real", "integer", "choice",
           "bounds", "parse_real"]


def is_real(value: object) -> bool:
    """Whether ``value`` is a real number: ``int``, ``float`` or a numpy integer/floating scalar,
    not a bool (``np.bool_`` included) and not complex."""
    return (not isinstance(value, (bool, np.bool_))
            and isinstance(value, (int, float, np.integer, np.floating)))


def is_integer(value: object) -> bool:
    """Whether ``value`` is an ``int`` or a numpy integer scalar (not a bool, not ``3.0``)."""
    return not isinstance(value, (bool, np.bool_)) and isinstance(value, (int, np.integer))


def plain_real(value: object) -> object:
    """A numpy integer/floating scalar as the Python ``int``/``float`` of the same value; anything
    else unchanged (so a stored field never holds a float32 that changes the arithmetic)."""
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    return value


def interval(low: float, high: float, *, low_open: bool = False, high_open: bool = False, unit: str = "",
             fmt: str = "g") -> str:
    """The interval as text, e.g. ``(0, 1e+05] s``; ``fmt`` formats both ends (``"g"``; ``""`` is
    ``str()``, e.g. ``20.0``)."""
    text = f"{'(' if low_open else '['}{low:{fmt}}, {high:{fmt}}{')' if high_open else ']'}"
    return f"{text} {unit}" if unit else text


def within(v: float, low: float, high: float, *, low_open: bool = False, high_open: bool = False) -> bool:
    """Whether the float ``v`` lies in the interval (NaN never does; ``±inf`` only in an interval
    closed at that infinity)."""
    if math.isnan(v):
        return False
    return (v > low if low_open else v >= low) and (v < high if high_open else v <= high)


def real(name: str, value: Any, low: float = -math.inf, high: float = math.inf, *, low_open: bool = False,
         high_open: bool = False, unit: str = "", fmt: str = "g", what: str = "real number") -> float:
    """``value`` as a float if it is a real number in the interval (ends open as asked), else a
    one-line ``ValueError`` naming ``name`` and the interval.

    ``unit`` follows the interval in the message (``"m"``, ``"agent diameters"``); ``fmt`` formats
    its ends (see :func:`interval`); ``what`` names the kind of number in the message for a value
    that is not one (``"real number"``; ``"number"``).
    """
    rng = interval(low, high, low_open=low_open, high_open=high_open, unit=unit, fmt=fmt)
    ok = is_real(value)
    v = float(value) if ok else math.nan
    if not ok or (math.isinf(v) and not within(v, low, high, low_open=low_open, high_open=high_open)) \
            or math.isnan(v):
        finite = "" if math.isinf(low) and not low_open or math.isinf(high) and not high_open else "finite "
        raise ValueError(f"{name} must be a {finite}{what} in {rng}, got {value!r}")
    if not within(v, low, high, low_open=low_open, high_open=high_open):
        raise ValueError(f"{name} must be in {rng}, got {value!r}")
    return v


def int_range(low: int, high: int | float = math.inf) -> str:
    """The integers ``low..high`` as text: ``in [1, 10]``, or ``>= 1`` without an upper end."""
    return f">= {low}" if math.isinf(high) else f"in [{low}, {high}]"


def integer(name: str, value: Any, low: int, high: int | float = math.inf) -> int:
    """``value`` as an int if it is an integer (``int`` or a numpy integer; not a bool, not
    ``3.0``) in ``[low, high]``, else a one-line ``ValueError`` naming ``name`` and the range."""
    if not is_integer(value) or not low <= value <= high:
        raise ValueError(f"{name} must be an integer {int_range(low, high)}, got {value!r}")
    return int(value)


def choice(name: str, value: Any, allowed: Sequence[Any]) -> Any:
    """``value`` if it is one of ``allowed`` (compared with ``==``; an array never matches), else a
    one-line ``ValueError`` listing them."""
    try:
        ok = not isinstance(value, np.ndarray) and value in allowed
    except (TypeError, ValueError):  # an object whose == raises
        ok = False
    if not ok:
        raise ValueError(f"{name} must be one of {tuple(allowed)}, got {value!r}")
    return value


def bounds(name: str, value: Any, low: float, high: float, *, integral: bool = False) -> tuple[float, float]:
    """A ``(lo, hi)`` pair with ``low <= lo <= hi <= high`` (integers if ``integral``), else a
    one-line ``ValueError`` naming ``name`` (its elements as ``name[0]``, ``name[1]``)."""
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (low, high) within [{low:g}, {high:g}], got {value!r}") from None
    if integral:
        lo, hi = integer(f"{name}[0]", lo, low, high), integer(f"{name}[1]", hi, low, high)
    else:
        lo, hi = real(f"{name}[0]", lo, low, high), real(f"{name}[1]", hi, low, high)
    if hi < lo:
        raise ValueError(f"{name} must have low <= high, got {value!r}")
    return lo, hi


def parse_real(name: str, text: Any) -> float:
    """``text`` (a string or a number) as a finite float, else a one-line ``ValueError``
    ``{name}: expected a (finite) number, got ...`` (bools are refused)."""
    if isinstance(text, (bool, np.bool_)):
        raise ValueError(f"{name}: expected a number, got {text!r}")
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name}: expected a finite number, got {text!r}")
    return v
