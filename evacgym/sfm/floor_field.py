"""Floor field: the walking distance to the nearest open exit around the walls, and its direction.

For plans where "head for the nearest door of your stage" is not enough (rooms off a corridor, an
L-shaped room, a pillar in the way), the desired direction is the negative gradient of the walking
time ``T`` to the exits: the solution of the eikonal equation ``|∇T| = 1 / F`` with ``T = 0`` on the
exit lines, computed by the fast marching method (first-order upwind, Sethian 1996) on a square
grid of spacing ``h``.

* Walls are impassable: grid cells whose centre lies within ``h`` of a wall segment are blocked
  (a band at least two cells wide, so no front leaks through a zero-thickness wall).
* Near walls the speed is lower (``F = wall_speed`` for cells within ``clearance`` of a wall, 1
  elsewhere), so paths keep a body's width off wall ends and corners instead of grazing them; a
  centre pushed into that band still has a finite ``T`` and a gradient that leads out and on.
* The direction field is ``−∇T / |∇T|`` by central differences over finite neighbours, and
  :meth:`FloorField.direction` interpolates it bilinearly at a point.

All lengths are metres. The kernels are numba; :func:`build_floor_field` takes a
:class:`~evacgym.sfm.geometry.Layout` (its exits are the targets) or explicit wall and target
segment arrays, so a door leaf that moves only needs a rebuild with the new walls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

__all__ = ["FloorField", "build_floor_field", "field_direction", "DEFAULT_SPACING", "FIELD_SPACING"]

#: Default grid spacing [m].
DEFAULT_SPACING = 0.05
#: Spacing of the field a :class:`~evacgym.sfm.simulate.Simulation` builds with ``routing="field"``
#: [m]: a tenth of an agent's radius would cost 4× the build for no visible change of the paths.
FIELD_SPACING = 0.1

_FAR, _TRIAL, _KNOWN = 0, 1, 2


@nb.njit(cache=True, inline="always")
def _seg_dist2(px, py, x0, y0, x1, y1):
    sx = x1 - x0
    sy = y1 - y0
    l2 = sx * sx + sy * sy
    t = 0.0 if l2 == 0.0 else ((px - x0) * sx + (py - y0) * sy) / l2
    t = min(1.0, max(0.0, t))
    dx = x0 + t * sx - px
    dy = y0 + t * sy - py
    return dx * dx + dy * dy


@nb.njit(cache=True)
def _rasterise(speed, ox, oy, h, walls, block, clearance, wall_speed):
    """Set ``speed`` to 0 within ``block`` of a wall and to ``wall_speed`` within ``clearance``."""
    nx, ny = speed.shape
    reach = max(block, clearance)
    for w in range(walls.shape[0]):
        x0, y0, x1, y1 = walls[w, 0], walls[w, 1], walls[w, 2], walls[w, 3]
        i0 = max(0, int(math.floor((min(x0, x1) - reach - ox) / h)))
        i1 = min(nx - 1, int(math.ceil((max(x0, x1) + reach - ox) / h)))
        j0 = max(0, int(math.floor((min(y0, y1) - reach - oy) / h)))
        j1 = min(ny - 1, int(math.ceil((max(y0, y1) + reach - oy) / h)))
        for i in range(i0, i1 + 1):
            px = ox + i * h
            for j in range(j0, j1 + 1):
                d2 = _seg_dist2(px, oy + j * h, x0, y0, x1, y1)
                if d2 <= block * block:
                    speed[i, j] = 0.0
                elif d2 < clearance * clearance and speed[i, j] > wall_speed:
                    speed[i, j] = wall_speed


@nb.njit(cache=True, inline="always")
def _sift_up(hk, hi, pos, k):
    """Move heap entry ``k`` up to its place; ``pos[cell]`` follows every move."""
    key = hk[k]
    idx = hi[k]
    while k > 0:
        p = (k - 1) >> 1
        if hk[p] <= key:
            break
        hk[k] = hk[p]
        hi[k] = hi[p]
        pos[hi[k]] = k
        k = p
    hk[k] = key
    hi[k] = idx
    pos[idx] = k


@nb.njit(cache=True, inline="always")
def _sift_down(hk, hi, pos, n, k):
    """Move heap entry ``k`` down to its place in a heap of ``n`` entries."""
    key = hk[k]
    idx = hi[k]
    while True:
        a = 2 * k + 1
        if a >= n:
            break
        b = a + 1
        c = b if (b < n and hk[b] < hk[a]) else a
        if key <= hk[c]:
            break
        hk[k] = hk[c]
        hi[k] = hi[c]
        pos[hi[k]] = k
        k = c
    hk[k] = key
    hi[k] = idx
    pos[idx] = k


@nb.njit(cache=True)
def _solve(T, state, speed, i, j, h):
    """First-order upwind update of cell ``(i, j)`` from its known neighbours."""
    nx, ny = T.shape
    a = math.inf
    if i > 0 and state[i - 1, j] == _KNOWN:
        a = T[i - 1, j]
    if i < nx - 1 and state[i + 1, j] == _KNOWN:
        a = min(a, T[i + 1, j])
    b = math.inf
    if j > 0 and state[i, j - 1] == _KNOWN:
        b = T[i, j - 1]
    if j < ny - 1 and state[i, j + 1] == _KNOWN:
        b = min(b, T[i, j + 1])
    c = h / speed[i, j]
    if a > b:
        a, b = b, a
    if b == math.inf or b - a >= c:
        return a + c
    return 0.5 * (a + b + math.sqrt(2.0 * c * c - (b - a) * (b - a)))


@nb.njit(cache=True)
def _march(T, state, speed, h):
    """Fast marching from the known (seed) cells.

    The trial cells are a binary min-heap keyed by ``T`` with decrease-key (``pos`` maps a cell to
    its heap entry), so each cell is in the heap at most once. A cell's ``T`` is the smallest of its
    upwind updates, one each time a neighbour becomes known, whatever the heap's order among equal
    keys: the arrays are those of the textbook heap with stale entries, bit for bit (tested against
    a ``heapq`` reference), at half its cost."""
    nx, ny = T.shape
    size = nx * ny
    hk = np.empty(size)
    hi = np.empty(size, dtype=np.int64)
    pos = np.full(size, -1, dtype=np.int64)
    seeds = np.empty(size, dtype=np.int64)
    m = 0
    for i in range(nx):
        for j in range(ny):
            if state[i, j] == _KNOWN:
                seeds[m] = i * ny + j
                m += 1
    n = 0
    q = 0
    while True:
        if q < m:  # the seeds first, in grid order, then the heap
            idx = seeds[q]
            q += 1
        elif n > 0:
            idx = hi[0]
            pos[idx] = -1
            n -= 1
            if n > 0:
                hk[0] = hk[n]
                hi[0] = hi[n]
                pos[hi[0]] = 0
                _sift_down(hk, hi, pos, n, 0)
            state[idx // ny, idx % ny] = _KNOWN
        else:
            break
        i = idx // ny
        j = idx - i * ny
        for d in range(4):  # relax the four neighbours of the newly known cell
            a = i + (1 if d == 0 else (-1 if d == 1 else 0))
            b = j + (1 if d == 2 else (-1 if d == 3 else 0))
            if 0 <= a < nx and 0 <= b < ny and state[a, b] != _KNOWN and speed[a, b] > 0.0:
                t = _solve(T, state, speed, a, b, h)
                if t < T[a, b]:
                    T[a, b] = t
                    state[a, b] = _TRIAL
                    c = a * ny + b
                    k = pos[c]
                    if k < 0:
                        k = n
                        n += 1
                    hk[k] = t
                    hi[k] = c
                    _sift_up(hk, hi, pos, k)


@nb.njit(cache=True)
def _seed_targets(T, state, speed, ox, oy, h, targets, width):
    """Cells within ``width`` of a target segment start with ``T`` = their distance to it."""
    nx, ny = T.shape
    for k in range(targets.shape[0]):
        x0, y0, x1, y1 = targets[k, 0], targets[k, 1], targets[k, 2], targets[k, 3]
        i0 = max(0, int(math.floor((min(x0, x1) - width - ox) / h)))
        i1 = min(nx - 1, int(math.ceil((max(x0, x1) + width - ox) / h)))
        j0 = max(0, int(math.floor((min(y0, y1) - width - oy) / h)))
        j1 = min(ny - 1, int(math.ceil((max(y0, y1) + width - oy) / h)))
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                if speed[i, j] <= 0.0:
                    continue
                d = math.sqrt(_seg_dist2(ox + i * h, oy + j * h, x0, y0, x1, y1))
                if d <= width and d < T[i, j]:
                    T[i, j] = d
                    state[i, j] = _KNOWN


@nb.njit(cache=True, inline="always")
def _difference(lo, t, hi, h):
    """dT/dx at a cell of value ``t`` from its neighbours ``lo``, ``hi`` (``inf``: a wall or off the
    grid): central where both are finite, one-sided where one is, 0 where neither."""
    if math.isfinite(lo) and math.isfinite(hi):
        return (hi - lo) / (2.0 * h)
    if math.isfinite(hi):
        return (hi - t) / h
    if math.isfinite(lo):
        return (t - lo) / h
    return 0.0


@nb.njit(cache=True)
def _directions(T, h, ex, ey):
    """``−∇T/|∇T|`` per cell by central (or one-sided) differences over finite neighbours."""
    nx, ny = T.shape
    for i in range(nx):
        for j in range(ny):
            t = T[i, j]
            if not math.isfinite(t):
                ex[i, j] = 0.0
                ey[i, j] = 0.0
                continue
            gx = _difference(T[i - 1, j] if i > 0 else math.inf, t, T[i + 1, j] if i < nx - 1 else math.inf, h)
            gy = _difference(T[i, j - 1] if j > 0 else math.inf, t, T[i, j + 1] if j < ny - 1 else math.inf, h)
            norm = math.sqrt(gx * gx + gy * gy)
            if norm > 0.0:
                ex[i, j] = -gx / norm
                ey[i, j] = -gy / norm
            else:
                ex[i, j] = 0.0
                ey[i, j] = 0.0


@nb.njit(cache=True, inline="always")
def field_direction(px, py, ox, oy, h, ex, ey):
    """Bilinear interpolation of the unit direction field at ``(px, py)`` (renormalised); cells
    with no direction (walls, unreachable) do not count. ``(0, 0)`` where no corner has one."""
    nx, ny = ex.shape
    fx = (px - ox) / h
    fy = (py - oy) / h
    i = int(math.floor(fx))
    j = int(math.floor(fy))
    i = min(max(i, 0), nx - 2)
    j = min(max(j, 0), ny - 2)
    tx = min(1.0, max(0.0, fx - i))
    ty = min(1.0, max(0.0, fy - j))
    sx = 0.0
    sy = 0.0
    for di in range(2):
        wx = tx if di == 1 else 1.0 - tx
        for dj in range(2):
            wy = ty if dj == 1 else 1.0 - ty
            sx += wx * wy * ex[i + di, j + dj]
            sy += wx * wy * ey[i + di, j + dj]
    norm = math.sqrt(sx * sx + sy * sy)
    if norm > 0.0:
        return sx / norm, sy / norm
    return 0.0, 0.0


@dataclass(frozen=True)
class FloorField:
    """A computed floor field on the grid ``x = ox + i h``, ``y = oy + j h``.

    Attributes:
        ox, oy: the grid's origin [m]; h: its spacing [m].
        time: ``T`` per cell [m of walking at unit speed]; ``inf`` in walls and where no exit is reached.
        ex, ey: the unit direction field ``−∇T / |∇T|`` (0 where ``T`` is not finite).
    """

    ox: float
    oy: float
    h: float
    time: np.ndarray
    ex: np.ndarray
    ey: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.time.shape

    def direction(self, x: float, y: float) -> tuple[float, float]:
        """The interpolated unit desired direction at ``(x, y)`` [m]."""
        return field_direction(float(x), float(y), self.ox, self.oy, self.h, self.ex, self.ey)

    def distance(self, x: float, y: float) -> float:
        """``T`` of the grid cell nearest ``(x, y)``."""
        i = int(round((x - self.ox) / self.h))
        j = int(round((y - self.oy) / self.h))
        if not (0 <= i < self.time.shape[0] and 0 <= j < self.time.shape[1]):
            return math.inf
        return float(self.time[i, j])


def build_floor_field(layout=None, *, walls: np.ndarray | None = None, targets: np.ndarray | None = None,
                      bounds: tuple[float, float, float, float] | None = None, spacing: float = DEFAULT_SPACING,
                      clearance: float = 0.23, wall_speed: float = 0.2, margin: float = 1.0) -> FloorField:
    """Fast-marching floor field of a layout (its exits are the targets) or of explicit arrays.

    Args:
        layout: a :class:`~evacgym.sfm.geometry.Layout`; or give ``walls`` and ``targets``
            (``(M, 4)`` segment arrays ``x0, y0, x1, y1``) and ``bounds``.
        bounds: ``(xmin, xmax, ymin, ymax)`` of the grid [m] (default: the layout's, plus ``margin``).
        spacing: grid spacing ``h`` [m], in ``[0.005, 1]``.
        clearance: the band along walls where the speed is ``wall_speed`` [m] (default R).
        wall_speed: relative speed in that band, in ``(0, 1]`` (1: plain walking distance).
        margin: extra grid around the layout's bounds [m].
    """
    if not (isinstance(spacing, (int, float)) and 0.005 <= spacing <= 1.0):
        raise ValueError(f"spacing must be in [0.005, 1] m, got {spacing!r}")
    if not (isinstance(clearance, (int, float)) and 0.0 <= clearance <= 5.0):
        raise ValueError(f"clearance must be in [0, 5] m, got {clearance!r}")
    if not (isinstance(wall_speed, (int, float)) and 0.0 < wall_speed <= 1.0):
        raise ValueError(f"wall_speed must be in (0, 1], got {wall_speed!r}")
    if layout is not None:
        walls = layout.wall_array() if walls is None else walls
        if targets is None:
            targets = np.array([d.segment.as_array() for d in layout.exits])
        if bounds is None:
            x0, x1, y0, y1 = layout.bounds()
            bounds = (x0 - margin, x1 + margin, y0 - margin, y1 + margin)
    if walls is None or targets is None or bounds is None:
        raise ValueError("give a layout, or walls, targets and bounds")
    walls = np.ascontiguousarray(walls, dtype=np.float64).reshape(-1, 4)
    targets = np.ascontiguousarray(targets, dtype=np.float64).reshape(-1, 4)
    if not len(targets):
        raise ValueError("a floor field needs at least one target (an open exit)")
    if not (np.isfinite(walls).all() and np.isfinite(targets).all() and np.isfinite(bounds).all()):
        raise ValueError("walls, targets and bounds must be finite")
    xmin, xmax, ymin, ymax = map(float, bounds)
    h = float(spacing)
    nx = int(math.ceil((xmax - xmin) / h)) + 1
    ny = int(math.ceil((ymax - ymin) / h)) + 1
    if nx * ny > 50_000_000:
        raise ValueError(f"the grid would hold {nx * ny} cells (> 5e7): raise spacing")
    speed = np.ones((nx, ny))
    _rasterise(speed, xmin, ymin, h, walls, h, float(clearance), float(wall_speed))
    T = np.full((nx, ny), math.inf)
    state = np.zeros((nx, ny), dtype=np.int8)
    _seed_targets(T, state, speed, xmin, ymin, h, targets, 1.5 * h)
    if not (state == _KNOWN).any():
        raise ValueError("no exit cell is free of walls at this spacing: lower spacing")
    _march(T, state, speed, h)
    ex = np.zeros_like(T)
    ey = np.zeros_like(T)
    _directions(T, h, ex, ey)
    return FloorField(xmin, ymin, h, T, ex, ey)
