"""Walls looked up by cell: every wall within reach of a point is listed for the point's cell."""

import numpy as np

from evacgym.sfm.forces import closest_on_segment
from evacgym.sfm.neighbours import make_grid, wall_cells


def test_wall_cells_are_complete_and_tight():
    rng = np.random.default_rng(3)
    walls = rng.uniform(0, 20, (25, 4))
    walls[:5, 2] = walls[:5, 0]  # some vertical and horizontal ones
    walls[5:10, 3] = walls[5:10, 1]
    cutoff = 1.23
    grid = make_grid((0, 20, 0, 20), 0.5, 3.0)
    start, index = wall_cells(walls, grid, cutoff)
    diag = grid.size * np.sqrt(2)
    for p in rng.uniform(-2, 22, (4000, 2)):
        cx = int(np.floor((p[0] - grid.x0) / grid.size))
        cy = int(np.floor((p[1] - grid.y0) / grid.size))
        listed = set(index[start[cy * grid.nx + cx]: start[cy * grid.nx + cx + 1]].tolist())
        for k, w in enumerate(walls):
            q = np.array(closest_on_segment(p[0], p[1], *w))
            d = float(np.hypot(*(p - q)))
            if d < cutoff:
                assert k in listed, (p, k, d)
            if k in listed:
                assert d < cutoff + diag
    assert all(np.all(np.diff(index[start[c]:start[c + 1]]) > 0) for c in range(grid.n_cells))
