"""Routing: the desired direction ``ê_d`` of each agent (SPEC §2).

An agent in stage ``s`` heads for the nearest door of stage ``s`` (re-evaluated every step);
crossing a door moves it to the next stage, so its target jumps past the door line at once.
After the exit it walks straight on along the exit's normal until it is removed.

Rules (``ROUTING_RULES``):

* ``"nearest"`` (default, used by the paper reproduction): the point of the door segment closest to
  the agent, clamped to stay ``R`` inside each jamb so the body fits; a door narrower than ``2R``
  is aimed at its centre.
* ``"centre"``: the door centre.
* ``"field"``: down the floor field (:mod:`evacgym.sfm.floor_field`): the negative gradient of the
  walking distance to the nearest exit around the walls, for plans where the nearest door of a
  stage is not the way out. Where the field has no direction (off its grid) the ``"nearest"`` rule
  applies. The paper's scenes keep ``"nearest"`` by default.

"Nearest door" is the door whose target point is closest.

The kernels read a per-door geometry table (:func:`door_geometry`: end point, direction, unit
direction and length, computed once per door line) and the doors of each stage as a CSR list
(:func:`stage_doors`), so an agent only looks at the doors of its own stage and no square root
of a door length is taken per agent and step. The arithmetic is that of :func:`door_target`.
"""

from __future__ import annotations

import math

import numba as nb

import numpy as np

__all__ = ["ROUTING_RULES", "FIELD_RULE", "routing_code", "desired_direction", "door_geometry", "stage_doors",
           "G_X0", "G_Y0", "G_SX", "G_SY", "G_UX", "G_UY", "G_LEN"]

# Columns of the door geometry table.
G_X0, G_Y0, G_SX, G_SY, G_UX, G_UY, G_LEN = range(7)

ROUTING_RULES = ("nearest", "centre", "field")
#: Code of the floor-field rule in the kernels.
FIELD_RULE = 2


def routing_code(rule: str) -> int:
    """Integer code of a routing rule for the kernels."""
    if rule not in ROUTING_RULES:
        raise ValueError(f"routing must be one of {ROUTING_RULES}, got {rule!r}")
    return ROUTING_RULES.index(rule)


@nb.njit(cache=True, error_model="numpy", inline="always")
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


@nb.njit(cache=True, error_model="numpy")
def door_geometry(door_seg: np.ndarray, out: np.ndarray) -> None:
    """Fill ``out`` (K, 7) with ``x0, y0, sx, sy, ux, uy, length`` of each door line [m]."""
    for k in range(door_seg.shape[0]):
        x0 = door_seg[k, 0]
        y0 = door_seg[k, 1]
        sx = door_seg[k, 2] - x0
        sy = door_seg[k, 3] - y0
        length = math.sqrt(sx * sx + sy * sy)
        out[k, G_X0] = x0
        out[k, G_Y0] = y0
        out[k, G_SX] = sx
        out[k, G_SY] = sy
        out[k, G_UX] = sx / length
        out[k, G_UY] = sy / length
        out[k, G_LEN] = length


def stage_doors(door_stage: np.ndarray, n_stages: int) -> np.ndarray:
    """The doors of each stage, in door order, as one CSR array: entries ``0..n_stages`` are the
    offsets, stage ``s``'s doors are ``sd[n_stages + 1 + q]`` for ``q`` in ``sd[s]..sd[s + 1] - 1``."""
    door_stage = np.asarray(door_stage)
    doors = [np.nonzero(door_stage == s)[0] for s in range(n_stages)]
    offsets = np.concatenate([[0], np.cumsum([len(d) for d in doors])])
    return np.concatenate([offsets, *doors]).astype(np.int64)


@nb.njit(cache=True, error_model="numpy", inline="always")
def desired_direction(px, py, stage, last_door, geo, door_nrm, sd, n_stages, radius, rule):
    """Unit vector ``ê_d`` for an agent at ``(px, py)`` in ``stage``.

    ``geo`` is the :func:`door_geometry` table, ``sd`` the :func:`stage_doors` list;
    ``last_door`` is the exit crossed (used once ``stage == n_stages``).
    """
    if stage >= n_stages:
        return door_nrm[last_door, 0], door_nrm[last_door, 1]
    best = math.inf
    ex = 0.0
    ey = 0.0
    for q in range(sd[stage], sd[stage + 1]):
        k = sd[n_stages + 1 + q]
        x0 = geo[k, G_X0]
        y0 = geo[k, G_Y0]
        length = geo[k, G_LEN]
        if rule == 1 or length <= 2.0 * radius:
            tx = x0 + 0.5 * geo[k, G_SX]
            ty = y0 + 0.5 * geo[k, G_SY]
        else:
            ux = geo[k, G_UX]
            uy = geo[k, G_UY]
            t = (px - x0) * ux + (py - y0) * uy
            t = min(length - radius, max(radius, t))
            tx = x0 + t * ux
            ty = y0 + t * uy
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
