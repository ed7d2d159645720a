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


def _segment_rect_distance(seg: np.ndarray, rect: tuple[float, float, float, float]) -> float:
    """Distance between a segment ``(x0, y0, x1, y1)`` and a rectangle ``(xmin, xmax, ymin, ymax)``."""
    x0, y0, x1, y1 = seg
    xmin, xmax, ymin, ymax = rect
    # Liang–Barsky clip: does the segment enter the rectangle?
    t0, t1, dx, dy = 0.0, 1.0, x1 - x0, y1 - y0
    inside = True
    for p, q in ((-dx, x0 - xmin), (dx, xmax - x0), (-dy, y0 - ymin), (dy, ymax - y0)):
        if p == 0:
            if q < 0:
                inside = False
                break
        else:
            r = q / p
            if p < 0:
                t0 = max(t0, r)
            else:
                t1 = min(t1, r)
            if t0 > t1:
                inside = False
                break
    if inside:
        return 0.0

    def point_rect(px: float, py: float) -> float:
        return math.hypot(max(xmin - px, 0.0, px - xmax), max(ymin - py, 0.0, py - ymax))

    def point_seg(px: float, py: float) -> float:
        l2 = dx * dx + dy * dy
        t = 0.0 if l2 == 0 else min(1.0, max(0.0, ((px - x0) * dx + (py - y0) * dy) / l2))
        return math.hypot(px - x0 - t * dx, py - y0 - t * dy)

    corners = [(xmin, ymin), (xmin, ymax), (xmax, ymin), (xmax, ymax)]
    return min([point_rect(x0, y0), point_rect(x1, y1)] + [point_seg(cx, cy) for cx, cy in corners])


def wall_cells(walls: np.ndarray, grid: Grid, cutoff: float) -> tuple[np.ndarray, np.ndarray]:
    """CSR lists of the walls within ``cutoff`` of each cell: ``(start (n_cells+1,), index)``.

    Cell ``c = cy * nx + cx`` holds walls ``index[start[c]:start[c+1]]``.
    """
    lists: list[list[int]] = [[] for _ in range(grid.n_cells)]
    for k, seg in enumerate(walls):
        # Only cells inside the segment's cutoff-grown bounding box can qualify.
        lo_x = int(math.floor((min(seg[0], seg[2]) - cutoff - grid.x0) / grid.size))
        hi_x = int(math.floor((max(seg[0], seg[2]) + cutoff - grid.x0) / grid.size))
        lo_y = int(math.floor((min(seg[1], seg[3]) - cutoff - grid.y0) / grid.size))
        hi_y = int(math.floor((max(seg[1], seg[3]) + cutoff - grid.y0) / grid.size))
        for cy in range(max(lo_y, 0), min(hi_y, grid.ny - 1) + 1):
            for cx in range(max(lo_x, 0), min(hi_x, grid.nx - 1) + 1):
                rect = (
                    grid.x0 + cx * grid.size,
                    grid.x0 + (cx + 1) * grid.size,
                    grid.y0 + cy * grid.size,
                    grid.y0 + (cy + 1) * grid.size,
                )
                if _segment_rect_distance(seg, rect) < cutoff:
                    lists[cy * grid.nx + cx].append(k)
    start = np.zeros(grid.n_cells + 1, dtype=np.int64)
    start[1:] = np.cumsum([len(x) for x in lists])
    index = np.array([k for x in lists for k in x], dtype=np.int64)
    return start, index


@nb.njit(cache=True, inline="always")
def cell_of(x: float, y: float, gx0: float, gy0: float, inv_size: float, nx: int, ny: int) -> int:
    """Flat index of the (clamped) cell holding point ``(x, y)``."""
    cx = int(math.floor((x - gx0) * inv_size))
    cy = int(math.floor((y - gy0) * inv_size))
    cx = min(max(cx, 0), nx - 1)
    cy = min(max(cy, 0), ny - 1)
    return cy * nx + cx


@nb.njit(cache=True)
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
