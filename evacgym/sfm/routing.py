"""Routing: the desired direction ``ê_d`` of each agent (SPEC §2).

An agent in stage ``s`` heads for the nearest door of stage ``s`` (re-evaluated every step);
crossing a door moves it to the next stage, so its target jumps past the door line at once.
After the exit it walks straight on along the exit's normal until it is removed.

Rules (``ROUTING_RULES``):

* ``"nearest"`` (default, used by the paper reproduction): the point of the door segment closest to
  the agent, clamped to stay ``R`` inside each jamb so the body fits; a door narrower than ``2R``
  is aimed at its centre.
* ``"centre"``: the door centre.

"Nearest door" is the door whose target point is closest.
"""

from __future__ import annotations

import math

import numba as nb

__all__ = ["ROUTING_RULES", "routing_code", "desired_direction"]

ROUTING_RULES = ("nearest", "centre")


def routing_code(rule: str) -> int:
    """Integer code of a routing rule for the kernels."""
    if rule not in ROUTING_RULES:
        raise ValueError(f"routing must be one of {ROUTING_RULES}, got {rule!r}")
    return ROUTING_RULES.index(rule)


@nb.njit(cache=True, inline="always")
def door_target(px, py, x0, y0, x1, y1, margin, rule):
    """Target point on door ``(x0, y0)–(x1, y1)`` for an agent at ``(px, py)``."""
    sx = x1 - x0
    sy = y1 - y0
    length = math.sqrt(sx * sx + sy * sy)
    if rule == 1 or length <= 2.0 * margin:
        return x0 + 0.5 * sx, y0 + 0.5 * sy
    ux = sx / length
    uy = sy / length
    t = (px - x0) * ux + (py - y0) * uy
    t = min(length - margin, max(margin, t))
    return x0 + t * ux, y0 + t * uy


@nb.njit(cache=True, inline="always")
def desired_direction(px, py, stage, last_door, door_seg, door_nrm, door_stage, n_stages, radius, rule):
    """Unit vector ``ê_d`` for an agent at ``(px, py)`` in ``stage``.

    ``last_door`` is the exit crossed (used once ``stage == n_stages``).
    """
    if stage >= n_stages:
        return door_nrm[last_door, 0], door_nrm[last_door, 1]
    best = math.inf
    ex = 0.0
    ey = 0.0
    for k in range(door_seg.shape[0]):
        if door_stage[k] != stage:
            continue
        tx, ty = door_target(px, py, door_seg[k, 0], door_seg[k, 1], door_seg[k, 2], door_seg[k, 3], radius, rule)
        dx = tx - px
        dy = ty - py
        d2 = dx * dx + dy * dy
        if d2 < best:
            best = d2
            if d2 > 1e-18:
                inv = 1.0 / math.sqrt(d2)
                ex = dx * inv
                ey = dy * inv
            else:
                ex = door_nrm[k, 0]
                ey = door_nrm[k, 1]
    return ex, ey
