"""Cell lists: which agents, and which walls, can interact with an agent.

The plane is covered by a uniform grid of square cells no smaller than the interaction cutoff,
so every interacting pair lies in the same or an adjacent cell. Agents outside the grid are
clamped into its border cells, which stays correct (a clamped agent is still compared against
all agents of the neighbouring cells by true distance). Walls are assigned once per geometry to
every cell they come within the wall cutoff of, so an agent only looks at walls listed for its
own cell.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

__all__ = ["Grid", "make_grid", "wall_cells", "build_cells", "cell_of"]


@dataclass(frozen=True)
class Grid:
    """A uniform grid: origin ``(x0, y0)`` [m], square cells of side ``size`` [m], ``nx × ny``."""

    x0: float
    y0: float
    size: float
    nx: int
    ny: int

    @property
    def n_cells(self) -> int:
        return self.nx * self.ny


def make_grid(bounds: tuple[float, float, float, float], cell_size: float, margin: float) -> Grid:
    """Grid covering ``bounds = (xmin, xmax, ymin, ymax)`` grown by ``margin`` on every side."""
    xmin, xmax, ymin, ymax = bounds
    xmin, ymin = xmin - margin, ymin - margin
    nx = max(1, math.ceil((xmax + margin - xmin) / cell_size))
    ny = max(1, math.ceil((ymax + margin - ymin) / cell_size))
    return Grid(xmin, ymin, float(cell_size), int(nx), int(ny))


@nb.njit(cache=True, error_model="numpy")
def _point_segment(px, py, x0, y0, dx, dy):
    l2 = dx * dx + dy * dy
    t = 0.0 if l2 == 0.0 else min(1.0, max(0.0, ((px - x0) * dx + (py - y0) * dy) / l2))
    return math.hypot(px - x0 - t * dx, py - y0 - t * dy)


@nb.njit(cache=True, error_model="numpy")
def _segment_rect_distance(x0, y0, x1, y1, xmin, xmax, ymin, ymax):
    """Distance between segment ``(x0, y0)–(x1, y1)`` and rectangle ``[xmin, xmax] × [ymin, ymax]``."""
    # Liang–Barsky clip: does the segment enter the rectangle?
    t0, t1, dx, dy = 0.0, 1.0, x1 - x0, y1 - y0
    inside = True
    for k in range(4):
        if k == 0:
            p, q = -dx, x0 - xmin
        elif k == 1:
            p, q = dx, xmax - x0
        elif k == 2:
            p, q = -dy, y0 - ymin
        else:
            p, q = dy, ymax - y0
        if p == 0.0:
            if q < 0.0:
                inside = False
                break
        else:
            r = q / p
            if p < 0.0:
                t0 = max(t0, r)
            else:
                t1 = min(t1, r)
            if t0 > t1:
                inside = False
                break
    if inside:
        return 0.0
    best = math.inf
    for px, py in ((x0, y0), (x1, y1)):
        best = min(best, math.hypot(max(xmin - px, 0.0, px - xmax), max(ymin - py, 0.0, py - ymax)))
    for cx, cy in ((xmin, ymin), (xmin, ymax), (xmax, ymin), (xmax, ymax)):
        best = min(best, _point_segment(cx, cy, x0, y0, dx, dy))
    return best


@nb.njit(cache=True, error_model="numpy")
def _wall_cells(walls, gx0, gy0, size, nx, ny, cutoff, start, index, fill):
    """Count (``fill=False``) or list (``fill=True``, ``start`` already prefix-summed) walls per cell."""
    cursor = start.copy()
    for k in range(walls.shape[0]):
        x0, y0, x1, y1 = walls[k, 0], walls[k, 1], walls[k, 2], walls[k, 3]
        # Only cells inside the segment's cutoff-grown bounding box can qualify.
        lo_x = max(int(math.floor((min(x0, x1) - cutoff - gx0) / size)), 0)
        hi_x = min(int(math.floor((max(x0, x1) + cutoff - gx0) / size)), nx - 1)
        lo_y = max(int(math.floor((min(y0, y1) - cutoff - gy0) / size)), 0)
        hi_y = min(int(math.floor((max(y0, y1) + cutoff - gy0) / size)), ny - 1)
        for cy in range(lo_y, hi_y + 1):
            for cx in range(lo_x, hi_x + 1):
                d = _segment_rect_distance(x0, y0, x1, y1, gx0 + cx * size, gx0 + (cx + 1) * size,
                                           gy0 + cy * size, gy0 + (cy + 1) * size)
                if d < cutoff:
                    c = cy * nx + cx
                    if fill:
                        index[cursor[c]] = k
                        cursor[c] += 1
                    else:
                        start[c + 1] += 1


def wall_cells(walls: np.ndarray, grid: Grid, cutoff: float) -> tuple[np.ndarray, np.ndarray]:
    """CSR lists of the walls within ``cutoff`` of each cell: ``(start (n_cells+1,), index)``.

    Cell ``c = cy * nx + cx`` holds walls ``index[start[c]:start[c+1]]`` in increasing order.
    """
    walls = np.ascontiguousarray(walls, dtype=np.float64).reshape(-1, 4)
    start = np.zeros(grid.n_cells + 1, dtype=np.int64)
    none = np.zeros(0, dtype=np.int64)
    args = (walls, float(grid.x0), float(grid.y0), float(grid.size), int(grid.nx), int(grid.ny), float(cutoff))
    _wall_cells(*args, start, none, False)
    start = np.cumsum(start)
    index = np.zeros(int(start[-1]), dtype=np.int64)
    _wall_cells(*args, start, index, True)
    return start, index


@nb.njit(cache=True, error_model="numpy", inline="always")
def cell_of(x: float, y: float, gx0: float, gy0: float, inv_size: float, nx: int, ny: int) -> int:
    """Flat index of the (clamped) cell holding point ``(x, y)``."""
    cx = int(math.floor((x - gx0) * inv_size))
    cy = int(math.floor((y - gy0) * inv_size))
    cx = min(max(cx, 0), nx - 1)
    cy = min(max(cy, 0), ny - 1)
    return cy * nx + cx


@nb.njit(cache=True, error_model="numpy")
def build_cells(
    x: np.ndarray,
    y: np.ndarray,
    n: int,
    gx0: float,
    gy0: float,
    inv_size: float,
    nx: int,
    ny: int,
    cell_start: np.ndarray,
    cell_items: np.ndarray,
    agent_cell: np.ndarray,
) -> None:
    """Counting sort of agents ``0..n-1`` into cells (O(n + cells), no allocation).

    On return cell ``c`` holds agents ``cell_items[cell_start[c]:cell_start[c+1]]`` in increasing
    index order, and ``agent_cell[i]`` is agent ``i``'s cell.
    """
    n_cells = nx * ny
    for c in range(n_cells + 1):
        cell_start[c] = 0
    for i in range(n):
        c = cell_of(x[i], y[i], gx0, gy0, inv_size, nx, ny)
        agent_cell[i] = c
        cell_start[c + 1] += 1
    for c in range(n_cells):
        cell_start[c + 1] += cell_start[c]
    # Fill using cell_start as running cursor, then shift back.
    for i in range(n):
        c = agent_cell[i]
        cell_items[cell_start[c]] = i
        cell_start[c] += 1
    for c in range(n_cells, 0, -1):
        cell_start[c] = cell_start[c - 1]
    cell_start[0] = 0
