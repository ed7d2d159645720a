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
from .state import permute_slots

__all__ = ["build_half_list", "split_far_list", "sort_by_cell", "list_capacity"]


@nb.njit(cache=True, error_model="numpy")
def build_half_list(n, agents, geometry, scratch, reach):
    """Fill the half list ``scratch.nb_start (n+1), scratch.nb_j`` for slots ``0..n-1``.

    The cells of the neighbour grid (``geometry.cell_*``) must be at least
    ``2 R_max + reach`` wide; ``reach`` is ``cutoff + skin`` (surface gap) [m]. Records the build
    positions in ``agents.xref, yref``. Returns the number of pairs; if it exceeds
    ``len(scratch.nb_j)`` nothing past the capacity is written and the caller must grow ``nb_j``
    and build again.
    """
    x = agents.x
    y = agents.y
    rad = agents.rad
    xref = agents.xref
    yref = agents.yref
    cell_start = scratch.cell_start
    cell_items = scratch.cell_items
    agent_cell = scratch.agent_cell
    nb_start = scratch.nb_start
    nb_j = scratch.nb_j
    nx = geometry.cell_nx
    ny = geometry.cell_ny
    build_cells(x, y, n, geometry.cell_x0, geometry.cell_y0, geometry.cell_inv, nx, ny, cell_start, cell_items,
                agent_cell)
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
def split_far_list(n, agents, scratch, near_reach, far_from):
    """Multiple time stepping with a far list of its own: split the half list just built (at the
    build positions ``agents.xref, yref``) into

    * the *near* list, kept in ``scratch.nb_start, nb_j`` (compacted in place): pairs whose
      surface gap is below ``near_reach`` [m] (``far_gap1 + skin``), the only ones that can come
      within ``far_gap1`` before the next build, where the near pass starts to see them;
    * the *far* list ``scratch.far_start, far_j``: pairs whose surface gap is above ``far_from``
      [m] (``far_gap0 − skin``), the only ones that can be beyond ``far_gap0`` before the next
      build, where their social force starts to have a far part.

    Both margins get 1e-9 m more against rounding. Each list keeps the half list's pair order, and
    a pair left out of a list is one that list's pass would skip by its own distance test until
    the next build, so both passes give the same sums, bit for bit. Returns the near list's size.
    """
    x = agents.xref
    y = agents.yref
    rad = agents.rad
    nb_start = scratch.nb_start
    nb_j = scratch.nb_j
    far_start = scratch.far_start
    far_j = scratch.far_j
    near_reach = near_reach + 1e-9
    far_from = far_from - 1e-9
    pn = 0
    pf = 0
    lo = nb_start[0]
    for i in range(n):
        hi = nb_start[i + 1]
        nb_start[i] = pn
        far_start[i] = pf
        xi = x[i]
        yi = y[i]
        ri = rad[i]
        for k in range(lo, hi):
            j = nb_j[k]
            dx = xi - x[j]
            dy = yi - y[j]
            r = math.sqrt(dx * dx + dy * dy)
            gap = r - (ri + rad[j])
            if gap > far_from:
                far_j[pf] = j
                pf += 1
            if gap < near_reach:
                nb_j[pn] = j  # pn <= k: in place
                pn += 1
        lo = hi
    nb_start[n] = pn
    far_start[n] = pf
    return pn


@nb.njit(cache=True, error_model="numpy")
def sort_by_cell(n, agents, geometry, scratch):
    """Sort slots ``0..n-1`` by cell (memory locality; ``ids`` keep the identity)."""
    g = geometry
    build_cells(agents.x, agents.y, n, g.cell_x0, g.cell_y0, g.cell_inv, g.cell_nx, g.cell_ny, scratch.cell_start,
                scratch.cell_items, scratch.agent_cell)
    permute_slots(agents, scratch.cell_items, n)


def list_capacity(n: int, reach: float, radius: float) -> int:
    """Initial half-list capacity for ``n`` agents: the pairs of a packing at 8 agents/m²."""
    per = 0.5 * 8.0 * math.pi * (2 * radius + reach) ** 2
    return max(64, int(n * per) + 64)

