"""Numba kernels behind :mod:`evacgym.envs.pedestrians`: observations, route frames, a rasteriser.

Everything here works on the engine's public, compacted per-slot arrays (``Simulation.active()``)
and its public geometry (``Simulation.walls``, ``Simulation.door_segments``,
``Layout.door_arrays()``); nothing reads engine internals.

Observation of one agent (``obs_dim = 6 + 5 K + 3 L`` floats, see :func:`obs_layout`)::

    0-1   target point of its route, relative, / target_scale         (frame, see below)
    2-3   own velocity / v_d
    4     stage / n_stages                                            (0 in the room)
    5     own overlap o_i / R
    6..   K nearest neighbours within r_sense, nearest first, each:
            present (1/0), dx / r_sense, dy / r_sense, dvx / v_d, dvy / v_d   (j minus i)
    ..    L nearest wall segments within r_sense, nearest first, each:
            present (1/0), dx / r_sense, dy / r_sense                 (closest point of the segment)

``frame = 1`` ("route frame") rotates every vector so that the agent's routed desired direction
``ê_d`` is +x; ``frame = 0`` keeps the room's axes. Absent neighbours or walls are all zeros.
Values are clipped to the observation box (velocities and the target are the only ones that can
exceed it, in a jam or far from the door).

The neighbour search is brute force over the active slots, ``O(N²)`` per call: about 0.1 ms at
``N = 200``, negligible next to one control interval of physics.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from ..sfm.forces import closest_on_segment
from ..sfm.routing import door_target

__all__ = ["obs_layout", "obs_bounds", "build_observations", "route_targets", "rasterise", "ObsAgents", "ObsSizes",
           "ObsScales"]

#: Scale of the target vector [m] (the room is 20 m across).
TARGET_SCALE = 10.0


def obs_layout(k_neighbours: int, n_walls: int) -> dict[str, slice]:
    """Named slices of the observation vector."""
    nb_end = 6 + 5 * k_neighbours
    return {
        "target": slice(0, 2),
        "velocity": slice(2, 4),
        "stage": slice(4, 5),
        "overlap": slice(5, 6),
        "neighbours": slice(6, nb_end),
        "walls": slice(nb_end, nb_end + 3 * n_walls),
    }


def obs_bounds(k_neighbours: int, n_walls: int, v_bound: float, target_bound: float,
               overlap_bound: float) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` float32 arrays of the observation box."""
    dim = 6 + 5 * k_neighbours + 3 * n_walls
    low = np.zeros(dim, dtype=np.float32)
    high = np.zeros(dim, dtype=np.float32)
    low[0:2], high[0:2] = -target_bound, target_bound
    low[2:4], high[2:4] = -v_bound, v_bound
    low[4], high[4] = 0.0, 1.0
    low[5], high[5] = 0.0, overlap_bound
    for k in range(k_neighbours):
        b = 6 + 5 * k
        low[b], high[b] = 0.0, 1.0
        low[b + 1:b + 3], high[b + 1:b + 3] = -1.0, 1.0
        low[b + 3:b + 5], high[b + 3:b + 5] = -2.0 * v_bound, 2.0 * v_bound
    w0 = 6 + 5 * k_neighbours
    for k in range(n_walls):
        b = w0 + 3 * k
        low[b], high[b] = 0.0, 1.0
        low[b + 1:b + 3], high[b + 1:b + 3] = -1.0, 1.0
    return low, high


@nb.njit(cache=True, inline="always")
def _target_point(px, py, stage, door_seg, door_stage, radius, rule):
    """Target point of the nearest door of ``stage`` (the rule of ``routing.desired_direction``)."""
    best = math.inf
    bx = px
    by = py
    for k in range(door_seg.shape[0]):
        if door_stage[k] != stage:
            continue
        tx, ty = door_target(px, py, door_seg[k, 0], door_seg[k, 1], door_seg[k, 2], door_seg[k, 3], radius, rule)
        d2 = (tx - px) * (tx - px) + (ty - py) * (ty - py)
        if d2 < best:
            best = d2
            bx = tx
            by = ty
    return bx, by


@nb.njit(cache=True)
def route_targets(x, y, stage, door_seg, door_nrm, door_stage, n_stages, radius, rule, out):
    """Fill ``out (n, 4)`` with each slot's target point and unit direction ``ê_d``.

    Slots already evacuated (``stage >= n_stages``) get their own position and ``(0, 0)``.
    """
    for i in range(x.shape[0]):
        if stage[i] >= n_stages:
            out[i, 0] = x[i]
            out[i, 1] = y[i]
            out[i, 2] = 0.0
            out[i, 3] = 0.0
            continue
        tx, ty = _target_point(x[i], y[i], stage[i], door_seg, door_stage, radius, rule)
        dx = tx - x[i]
        dy = ty - y[i]
        d2 = dx * dx + dy * dy
        if d2 > 1e-18:
            inv = 1.0 / math.sqrt(d2)
            ex = dx * inv
            ey = dy * inv
        else:  # on the target point: as the engine, use the door normal of the first door of the stage
            ex = 1.0
            ey = 0.0
            for k in range(door_seg.shape[0]):
                if door_stage[k] == stage[i]:
                    ex = door_nrm[k, 0]
                    ey = door_nrm[k, 1]
                    break
        out[i, 0] = tx
        out[i, 1] = ty
        out[i, 2] = ex
        out[i, 3] = ey


@nb.njit(cache=True, inline="always")
def _clip(v, lo, hi):
    return min(hi, max(lo, v))


class ObsAgents(NamedTuple):
    """The active slots observed (``Simulation.active()``), each ``(n,)``; ``overlap`` is ``o_i`` [m]."""

    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    stage: np.ndarray
    overlap: np.ndarray


class ObsSizes(NamedTuple):
    """Integer settings: the layout's stages, neighbours and walls observed, and the frame
    (1 = route frame, ``ê_d`` along +x; 0 = room axes)."""

    n_stages: int
    k_nb: int
    n_wall_obs: int
    frame: int


class ObsScales(NamedTuple):
    """Scales and bounds: sensing radius [m], desired speed [m/s], agent radius [m], and the
    velocity, target and overlap bounds of the observation box."""

    r_sense: float
    v_d: float
    radius: float
    v_bound: float
    target_bound: float
    overlap_bound: float


@nb.njit(cache=True)
def build_observations(agents, route, walls, sizes, scales, out):
    """Fill ``out (n, 6 + 5 k_nb + 3 n_wall_obs)`` (float32) with the observation of every slot.

    Args:
        agents: :class:`ObsAgents` (``x, y, vx, vy, stage, overlap``), each ``(n,)``.
        route: ``(n, 4)`` from :func:`route_targets`.
        walls: ``(M, 4)`` wall segments [m].
        sizes: :class:`ObsSizes` (``n_stages, k_nb, n_wall_obs, frame``).
        scales: :class:`ObsScales` (``r_sense, v_d, radius, v_bound, target_bound, overlap_bound``).
    """
    x, y, vx, vy, stage, overlap = agents
    n_stages, k_nb, n_wall_obs, frame = sizes
    r_sense, v_d, radius, v_bound, target_bound, overlap_bound = scales
    n = x.shape[0]
    n_walls = walls.shape[0]
    rs2 = r_sense * r_sense
    inv_rs = 1.0 / r_sense
    inv_v = 1.0 / v_d
    nb_d2 = np.empty(max(k_nb, 1))
    nb_j = np.empty(max(k_nb, 1), dtype=np.int64)
    w_d2 = np.empty(max(n_wall_obs, 1))
    w_x = np.empty(max(n_wall_obs, 1))
    w_y = np.empty(max(n_wall_obs, 1))
    w0 = 6 + 5 * k_nb
    for i in range(n):
        for c in range(out.shape[1]):
            out[i, c] = 0.0
        xi = x[i]
        yi = y[i]
        if frame == 1 and stage[i] < n_stages:
            ca = route[i, 2]
            sa = route[i, 3]
        else:
            ca = 1.0
            sa = 0.0
        # target, velocity, stage, overlap
        dx = route[i, 0] - xi
        dy = route[i, 1] - yi
        out[i, 0] = _clip((ca * dx + sa * dy) / TARGET_SCALE, -target_bound, target_bound)
        out[i, 1] = _clip((-sa * dx + ca * dy) / TARGET_SCALE, -target_bound, target_bound)
        out[i, 2] = _clip((ca * vx[i] + sa * vy[i]) * inv_v, -v_bound, v_bound)
        out[i, 3] = _clip((-sa * vx[i] + ca * vy[i]) * inv_v, -v_bound, v_bound)
        out[i, 4] = min(stage[i], n_stages) / n_stages
        out[i, 5] = _clip(overlap[i] / radius, 0.0, overlap_bound)
        # K nearest neighbours (insertion into a sorted list of at most k_nb)
        cnt = 0
        if k_nb > 0:
            for j in range(n):
                if j == i:
                    continue
                ddx = x[j] - xi
                ddy = y[j] - yi
                d2 = ddx * ddx + ddy * ddy
                if d2 >= rs2:
                    continue
                if cnt == k_nb and d2 >= nb_d2[cnt - 1]:
                    continue
                p = cnt if cnt < k_nb else k_nb - 1
                while p > 0 and nb_d2[p - 1] > d2:
                    nb_d2[p] = nb_d2[p - 1]
                    nb_j[p] = nb_j[p - 1]
                    p -= 1
                nb_d2[p] = d2
                nb_j[p] = j
                if cnt < k_nb:
                    cnt += 1
        for q in range(cnt):
            j = nb_j[q]
            b = 6 + 5 * q
            ddx = x[j] - xi
            ddy = y[j] - yi
            dvx = vx[j] - vx[i]
            dvy = vy[j] - vy[i]
            out[i, b] = 1.0
            out[i, b + 1] = _clip((ca * ddx + sa * ddy) * inv_rs, -1.0, 1.0)
            out[i, b + 2] = _clip((-sa * ddx + ca * ddy) * inv_rs, -1.0, 1.0)
            out[i, b + 3] = _clip((ca * dvx + sa * dvy) * inv_v, -2.0 * v_bound, 2.0 * v_bound)
            out[i, b + 4] = _clip((-sa * dvx + ca * dvy) * inv_v, -2.0 * v_bound, 2.0 * v_bound)
        # L nearest wall segments: their closest points
        cnt = 0
        if n_wall_obs > 0:
            for w in range(n_walls):
                px, py = closest_on_segment(xi, yi, walls[w, 0], walls[w, 1], walls[w, 2], walls[w, 3])
                ddx = px - xi
                ddy = py - yi
                d2 = ddx * ddx + ddy * ddy
                if d2 >= rs2:
                    continue
                if cnt == n_wall_obs and d2 >= w_d2[cnt - 1]:
                    continue
                p = cnt if cnt < n_wall_obs else n_wall_obs - 1
                while p > 0 and w_d2[p - 1] > d2:
                    w_d2[p] = w_d2[p - 1]
                    w_x[p] = w_x[p - 1]
                    w_y[p] = w_y[p - 1]
                    p -= 1
                w_d2[p] = d2
                w_x[p] = ddx
                w_y[p] = ddy
                if cnt < n_wall_obs:
                    cnt += 1
        for q in range(cnt):
            b = w0 + 3 * q
            out[i, b] = 1.0
            out[i, b + 1] = _clip((ca * w_x[q] + sa * w_y[q]) * inv_rs, -1.0, 1.0)
            out[i, b + 2] = _clip((-sa * w_x[q] + ca * w_y[q]) * inv_rs, -1.0, 1.0)


def rasterise(walls: np.ndarray, doors: np.ndarray, x: np.ndarray, y: np.ndarray, colours: np.ndarray,
              bounds: tuple[float, float, float, float], px_per_m: float, radius: float) -> np.ndarray:
    """A ``(H, W, 3)`` uint8 picture: white floor, black walls, green door lines, agents as discs.

    Vectorised numpy (no loop over agents). ``colours`` is ``(n, 3)`` uint8; ``bounds`` is
    ``(xmin, xmax, ymin, ymax)`` [m]; +y points up in the picture.
    """
    xmin, xmax, ymin, ymax = bounds
    w_px = int(math.ceil((xmax - xmin) * px_per_m)) + 1
    h_px = int(math.ceil((ymax - ymin) * px_per_m)) + 1
    img = np.full((h_px, w_px, 3), 255, dtype=np.uint8)

    def to_px(px, py):
        return (np.round((px - xmin) * px_per_m).astype(np.int64),
                np.round((ymax - py) * px_per_m).astype(np.int64))

    def draw_segments(segs, colour, thick):
        if len(segs) == 0:
            return
        length = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
        counts = np.maximum(2, np.ceil(2 * length * px_per_m).astype(np.int64))
        t = np.concatenate([np.linspace(0.0, 1.0, c) for c in counts])
        s = np.repeat(segs, counts, axis=0)
        cx, cy = to_px(s[:, 0] + t * (s[:, 2] - s[:, 0]), s[:, 1] + t * (s[:, 3] - s[:, 1]))
        for ox in range(-thick, thick + 1):
            for oy in range(-thick, thick + 1):
                ix = np.clip(cx + ox, 0, w_px - 1)
                iy = np.clip(cy + oy, 0, h_px - 1)
                img[iy, ix] = colour

    draw_segments(np.asarray(doors, dtype=np.float64).reshape(-1, 4), (60, 170, 60), 0)
    draw_segments(np.asarray(walls, dtype=np.float64).reshape(-1, 4), (0, 0, 0), 1)
    if len(x):
        r_px = max(1.0, radius * px_per_m)
        k = int(math.ceil(r_px))
        oy, ox = np.mgrid[-k:k + 1, -k:k + 1]
        inside = ox * ox + oy * oy <= r_px * r_px
        ox, oy = ox[inside], oy[inside]
        cx, cy = to_px(np.asarray(x), np.asarray(y))
        ix = cx[:, None] + ox[None, :]
        iy = cy[:, None] + oy[None, :]
        ok = (ix >= 0) & (ix < w_px) & (iy >= 0) & (iy < h_px)
        col = np.broadcast_to(np.asarray(colours, dtype=np.uint8)[:, None, :], ix.shape + (3,))
        img[iy[ok], ix[ok]] = col[ok]
    return img
