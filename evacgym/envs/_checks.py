"""Argument checks shared by the Gymnasium environments: each raises a ``ValueError`` that names
the parameter and its allowed range. The scalar checks are :mod:`evacgym._checks`' (one
implementation for every layer); this module adds the array checks of actions and observations."""

from __future__ import annotations

import math

import numpy as np

from .. import _checks as _c

__all__ = ["number", "integer", "bounds", "choice", "vector_action", "numeric_array"]


def number(name: str, value, low: float = -math.inf, high: float = math.inf, *,
           low_open: bool = False, high_open: bool = False) -> float:
    """``value`` as a float in ``[low, high]`` (ends open as asked), else ``ValueError``
    (:func:`evacgym._checks.real`; ``+inf`` only where ``high`` is a closed infinite end)."""
    return _c.real(name, value, low, high, low_open=low_open, high_open=high_open, what="number")


#: ``value`` as an int in ``[low, high]``, else ``ValueError`` (:func:`evacgym._checks.integer`).
integer = _c.integer
#: A ``(lo, hi)`` pair with ``low <= lo <= hi <= high``, else ``ValueError`` (:func:`evacgym._checks.bounds`).
bounds = _c.bounds
#: ``value`` if it is one of ``allowed``, else ``ValueError`` (:func:`evacgym._checks.choice`).
choice = _c.choice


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
