"""Argument checks shared by the Gymnasium environments: each raises a ``ValueError`` that names
the parameter and its allowed range."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

__all__ = ["number", "integer", "bounds", "choice", "vector_action", "numeric_array"]


def number(name: str, value, low: float = -math.inf, high: float = math.inf, *,
           low_open: bool = False, high_open: bool = False) -> float:
    """``value`` as a float in ``[low, high]`` (ends open as asked), else ``ValueError``."""
    lo = "(" if low_open else "["
    hi = ")" if high_open else "]"
    rng = f"{lo}{low:g}, {high:g}{hi}"
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number in {rng}, got {value!r}")
    v = float(value)
    ok = math.isfinite(v) or (math.isinf(v) and math.isinf(high) and v > 0 and not high_open)
    ok = ok and (v > low if low_open else v >= low) and (v < high if high_open else v <= high)
    if not ok:
        raise ValueError(f"{name} must be a number in {rng}, got {value!r}")
    return v


def integer(name: str, value, low: int, high: int | float = math.inf) -> int:
    """``value`` as an int in ``[low, high]``, else ``ValueError``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not low <= value <= high:
        raise ValueError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
    return int(value)


def bounds(name: str, value, low: float, high: float, *, integral: bool = False) -> tuple[float, float]:
    """A ``(lo, hi)`` pair with ``low <= lo <= hi <= high``, else ``ValueError``."""
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (low, high) within [{low:g}, {high:g}], got {value!r}") from None
    f = integer if integral else number
    lo = f(f"{name}[0]", lo, low, high)
    hi = f(f"{name}[1]", hi, low, high)
    if hi < lo:
        raise ValueError(f"{name} must have low <= high, got {value!r}")
    return lo, hi


def choice(name: str, value, allowed: Sequence[str]) -> str:
    if value not in allowed:
        raise ValueError(f"{name} must be one of {tuple(allowed)}, got {value!r}")
    return value


def show(value, limit: int = 80) -> str:
    """``repr(value)`` on one line, shortened to ``limit`` characters (for error messages)."""
    try:
        text = " ".join(repr(value).split())
    except Exception:  # noqa: BLE001 - a broken __repr__ must not hide the real error
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def numeric_array(name: str, value, what: str) -> np.ndarray:
    """``value`` as a float64 array if it holds real numbers (integer or float dtype), else
    ``ValueError`` naming ``name``: strings such as ``"0.5"``, booleans, complex numbers (whose
    imaginary part NumPy would drop) and ragged or object input are refused, not converted."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {what}, got {show(value)}") from None
    if raw.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be {what}, got {show(value)} (dtype {raw.dtype})")
    return raw.astype(np.float64)


def vector_action(action, n: int) -> np.ndarray:
    """A continuous action as a float64 array of shape ``(n,)``, clipped to ``[-1, 1]``.

    Malformed input (wrong shape, NaN, a non-numeric dtype: strings, booleans, complex numbers,
    objects) raises ``ValueError``; finite values outside the box are clipped (as Gymnasium's
    continuous control environments do) and ``±inf`` clips too.
    """
    a = numeric_array("action", action, f"an array of {n} numbers in [-1, 1]")
    if a.shape == () and n == 1:
        a = a.reshape(1)
    if a.shape != (n,):
        raise ValueError(f"action must have shape ({n},), got shape {a.shape}")
    if np.isnan(a).any():
        raise ValueError(f"action must not contain NaN, got {show(a.tolist())}")
    return np.clip(a, -1.0, 1.0)
