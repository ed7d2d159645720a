"""Verlet (neighbour) lists with a skin, built from a cell list, and cell-order sorting.

A *half* list holds each candidate pair ``(i, j)``, ``j > i``, once, in row ``i``: pairs whose
centres were closer than ``R_i + R_j + cutoff + skin`` when the list was built. As long as no agent
has moved more than ``skin / 2`` since, every pair closer than ``R_i + R_j + cutoff`` is in the
list, so the forces equal those of an all-pairs evaluation (up to summation order). The engine
rebuilds the list only when an agent moved farther (tracked during the drift), when agents are
removed, or when the geometry changes.

Pairs are numbered ``k = 0..P-1`` row by row. Newton's third law is applied by scattering each
pair's force to both agents in increasing ``k`` (the parallel engine computes the pair forces in
parallel and scatters them in the same order, so the forces are bitwise identical whatever the
thread count).

Sorting agents by cell at a rebuild (``reorder``) puts neighbours close in memory; it permutes the
slots (``ids`` keep the identity).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .neighbours import build_cells

__all__ = ["build_half_list", "permute_slots", "LIST_OK", "LIST_OVERFLOW"]

LIST_OK, LIST_OVERFLOW = 0, 1


@nb.njit(cache=True, error_model="numpy")
def build_half_list(n, x, y, rad, reach, gx0, gy0, inv_size, nx, ny, cell_start, cell_items, agent_cell,
                    nb_start, nb_j, xref, yref):
    """Fill the half list ``nb_start (n+1), nb_j`` for agents ``0..n-1``.

    ``reach`` is ``cutoff + skin`` (surface gap) [m]; the grid cells must be at least
    ``2 R_max + reach`` wide. Records the build positions in ``xref, yref``. Returns the number of
    pairs; if it exceeds ``len(nb_j)`` nothing past the capacity is written and the caller must
    grow ``nb_j`` and build again.
    """
    build_cells(x, y, n, gx0, gy0, inv_size, nx, ny, cell_start, cell_items, agent_cell)
    cap = nb_j.shape[0]
    p = 0
    for i in range(n):
        nb_start[i] = p
        xi = x[i]
        yi = y[i]
        ri = rad[i]
        xref[i] = xi
        yref[i] = yi
        c = agent_cell[i]
        cx = c % nx
        cy = c // nx
        for oy in range(-1, 2):
            yy = cy + oy
            if yy < 0 or yy >= ny:
                continue
            for ox in range(-1, 2):
                xx = cx + ox
                if xx < 0 or xx >= nx:
                    continue
                cc = yy * nx + xx
                for kk in range(cell_start[cc], cell_start[cc + 1]):
                    j = cell_items[kk]
                    if j <= i:
                        continue
                    dx = xi - x[j]
                    dy = yi - y[j]
                    rl = ri + rad[j] + reach
                    if dx * dx + dy * dy < rl * rl:
                        if p < cap:
                            nb_j[p] = j
                        p += 1
        # Keep each row sorted by j: the pair order (hence summation order) then does not depend
        # on the cell scan order.
        if p <= cap:
            lo = nb_start[i]
            for a in range(lo + 1, p):
                v = nb_j[a]
                b = a - 1
                while b >= lo and nb_j[b] > v:
                    nb_j[b + 1] = nb_j[b]
                    b -= 1
                nb_j[b + 1] = v
    nb_start[n] = p
    return p


@nb.njit(cache=True, error_model="numpy")
def permute_slots(n, order, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, wall_side, fbuf, ibuf, wbuf):
    """Reorder slots ``0..n-1`` so that new slot ``s`` holds old slot ``order[s]``."""
    for arr in (x, y, vx, vy, fx, fy, rad):
        for s in range(n):
            fbuf[s] = arr[order[s]]
        for s in range(n):
            arr[s] = fbuf[s]
    for arr in (ids, stage, last_door):
        for s in range(n):
            ibuf[s] = arr[order[s]]
        for s in range(n):
            arr[s] = ibuf[s]
    nw = wall_side.shape[1]
    for s in range(n):
        for w in range(nw):
            wbuf[s, w] = wall_side[order[s], w]
    for s in range(n):
        for w in range(nw):
            wall_side[s, w] = wbuf[s, w]


def list_capacity(n: int, reach: float, radius: float) -> int:
    """Initial half-list capacity for ``n`` agents: the pairs of a packing at 8 agents/m²."""
    per = 0.5 * 8.0 * math.pi * (2 * radius + reach) ** 2
    return max(64, int(n * per) + 64)


def empty_int(n: int) -> np.ndarray:
    return np.zeros(max(n, 1), dtype=np.int64)
