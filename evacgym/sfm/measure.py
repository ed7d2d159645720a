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

__all__ = ["overlaps", "blocking_cluster", "site_arrays", "BLOCK_KINDS"]

#: Blocking-cluster kinds, in report order.
BLOCK_KINDS = ("exit", "vestibule_door", "inside_vestibule")


@nb.njit(cache=True, error_model="numpy")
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


@nb.njit(cache=True, error_model="numpy")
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
