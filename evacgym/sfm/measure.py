"""The paper's measurements (Sec. 3, SPEC §5), taken at sample times.

* overlap of agent ``i``: ``o_i = Σ_j (R_ij − r_ij)⁺`` over agents and walls in contact;
* density in a region: agents inside (not yet evacuated) per square metre;
* blocking cluster at a site (Sec. 2.2, Eq. 5): the contact graph of the agents upstream of the
  site's line, within ``band`` metres of it, plus two virtual nodes for the site's two sides; an
  agent joins a side when it touches (distance ``< R_i + touch_tol``) a wall piece of that side,
  i.e. the wall within ``JAMB_WINDOW`` (2R) of the jamb. A blocking cluster exists when the two
  sides are connected; the shortest chain (breadth-first, in agents) is the minimal cluster and
  its size is reported.

The cell lists built by the last force evaluation are reused, so a sample costs O(N).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .forces import closest_on_segment
from .geometry import BlockingSite
from .neighbours import build_cells

__all__ = ["overlaps", "blocking_cluster", "site_arrays", "sites_arrays", "observe", "BLOCK_KINDS"]

#: Blocking-cluster kinds, in report order.
BLOCK_KINDS = ("exit", "vestibule_door", "inside_vestibule")


@nb.njit(cache=True, error_model="numpy", nogil=True)
def overlaps(n, x, y, rad, cell_start, cell_items, agent_cell, nx, ny, walls, cw_start, cw_idx, out):
    """Fill ``out[i] = Σ_j (R_ij − r_ij)⁺`` over agents and walls touching agent ``i`` [m]."""
    for i in range(n):
        total = 0.0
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
                for k in range(cell_start[cc], cell_start[cc + 1]):
                    j = cell_items[k]
                    if j == i:
                        continue
                    rij = rad[i] + rad[j]
                    r = math.hypot(x[i] - x[j], y[i] - y[j])
                    if r < rij:
                        total += rij - r
        for k in range(cw_start[c], cw_start[c + 1]):
            w = cw_idx[k]
            qx, qy = closest_on_segment(x[i], y[i], walls[w, 0], walls[w, 1], walls[w, 2], walls[w, 3])
            r = math.hypot(x[i] - qx, y[i] - qy)
            if r < rad[i]:
                total += rad[i] - r
        out[i] = total


def site_arrays(site: BlockingSite) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(line (4,), normal (2,), pieces (P, 4), piece_side (P,))`` of a site for the kernel."""
    pieces = list(site.side_a) + list(site.side_b)
    side = [0] * len(site.side_a) + [1] * len(site.side_b)
    return (
        site.line.as_array(),
        np.array(site.normal, dtype=np.float64),
        np.array([p.as_array() for p in pieces], dtype=np.float64),
        np.array(side, dtype=np.int64),
    )


@nb.njit(cache=True, error_model="numpy", inline="always")
def _touches(i, x, y, rad, pieces, piece_side, side, tol):
    for p in range(pieces.shape[0]):
        if piece_side[p] != side:
            continue
        qx, qy = closest_on_segment(x[i], y[i], pieces[p, 0], pieces[p, 1], pieces[p, 2], pieces[p, 3])
        if math.hypot(x[i] - qx, y[i] - qy) < rad[i] + tol:
            return True
    return False


@nb.njit(cache=True, error_model="numpy", nogil=True)
def blocking_cluster(n, x, y, rad, stage, n_stages, line, normal, pieces, piece_side, band, contact_tol, touch_tol):
    """Size (agents) of the minimal blocking cluster at a site, or 0 if there is none."""
    ax = line[0]
    ay = line[1]
    lx = line[2] - ax
    ly = line[3] - ay
    length = math.hypot(lx, ly)
    ux = lx / length
    uy = ly / length
    cand = np.empty(n, dtype=np.int64)
    m = 0
    for i in range(n):
        if stage[i] >= n_stages:
            continue
        s = (x[i] - ax) * normal[0] + (y[i] - ay) * normal[1]
        if s > rad[i] or s < -band:
            continue
        lat = (x[i] - ax) * ux + (y[i] - ay) * uy
        if lat < -band or lat > length + band:
            continue
        cand[m] = i
        m += 1
    if m == 0:
        return 0
    depth = np.full(m, -1, dtype=np.int64)
    queue = np.empty(m, dtype=np.int64)
    head = 0
    tail = 0
    for a in range(m):
        if _touches(cand[a], x, y, rad, pieces, piece_side, 0, touch_tol):
            depth[a] = 1
            queue[tail] = a
            tail += 1
    while head < tail:
        a = queue[head]
        head += 1
        i = cand[a]
        if _touches(i, x, y, rad, pieces, piece_side, 1, touch_tol):
            return depth[a]
        for b in range(m):
            if depth[b] >= 0:
                continue
            j = cand[b]
            if math.hypot(x[i] - x[j], y[i] - y[j]) < rad[i] + rad[j] + contact_tol:
                depth[b] = depth[a] + 1
                queue[tail] = b
                tail += 1
    return 0


def sites_arrays(sites) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`site_arrays` of several sites stacked for :func:`observe`: ``(lines (S, 4), normals
    (S, 2), pieces (P, 4), piece_start (S + 1,), piece_side (P,))``."""
    parts = [site_arrays(s) for s in sites]
    start = np.cumsum([0] + [len(p[2]) for p in parts]).astype(np.int64)
    return (np.array([p[0] for p in parts], dtype=np.float64).reshape(-1, 4),
            np.array([p[1] for p in parts], dtype=np.float64).reshape(-1, 2),
            np.concatenate([p[2] for p in parts]).reshape(-1, 4) if parts else np.zeros((0, 4)),
            start, np.concatenate([p[3] for p in parts]).astype(np.int64) if parts else np.zeros(0, dtype=np.int64))


@nb.njit(cache=True, error_model="numpy", nogil=True)
def observe(n, x, y, rad, stage, n_stages, grid, cells, wall_cells, boxes, sites, band):
    """An env's measurements in one call (the GIL released), exactly as ``Simulation.overlaps``,
    ``density`` and ``blocking`` give them: ``(ov, counts, blocks)`` with ``ov`` the overlaps [m]
    of the agents still inside in slot order, ``counts[b]`` the agents inside in box ``b``
    (``boxes`` (B, 4): ``xmin, xmax, ymin, ymax`` [m], bounds included) and ``blocks[s]`` the
    minimal blocking cluster at site ``s`` (:func:`sites_arrays`; ``band`` [m], no tolerances).
    Grouped arguments: ``grid = (x0, y0, 1/size, nx, ny)`` of the agent grid; ``cells =
    (cell_start, cell_items, agent_cell)``, rebuilt here as ``overlaps()`` does; ``wall_cells =
    (walls, start, idx)`` the walls per agent-grid cell; ``sites = (line, normal, pieces, start,
    side)``."""
    gx0, gy0, ginv, gnx, gny = grid
    cell_start, cell_items, agent_cell = cells
    walls, gw_start, gw_idx = wall_cells
    s_line, s_normal, s_pieces, s_start, s_side = sites
    out = np.zeros(n)
    build_cells(x, y, n, gx0, gy0, ginv, gnx, gny, cell_start, cell_items, agent_cell)
    overlaps(n, x, y, rad, cell_start, cell_items, agent_cell, gnx, gny, walls, gw_start, gw_idx, out)
    m = 0
    for i in range(n):
        if stage[i] < n_stages:
            m += 1
    ov = np.empty(m)
    counts = np.zeros(boxes.shape[0], dtype=np.int64)
    m = 0
    for i in range(n):
        if stage[i] < n_stages:
            ov[m] = out[i]
            m += 1
            for b in range(boxes.shape[0]):
                if x[i] >= boxes[b, 0] and x[i] <= boxes[b, 1] and y[i] >= boxes[b, 2] and y[i] <= boxes[b, 3]:
                    counts[b] += 1
    blocks = np.zeros(s_line.shape[0], dtype=np.int64)
    for s in range(s_line.shape[0]):
        p0 = s_start[s]
        p1 = s_start[s + 1]
        blocks[s] = blocking_cluster(n, x, y, rad, stage, n_stages, s_line[s], s_normal[s], s_pieces[p0:p1],
                                     s_side[p0:p1], band, 0.0, 0.0)
    return ov, counts, blocks
