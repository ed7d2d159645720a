"""Per-phase timing kernels for the benchmark: each repeats one phase of the step ``reps`` times
inside numba, so the Python call overhead does not count. They run on a copy of a state."""

from __future__ import annotations

import numba as nb

from . import integrate as _int


@nb.njit(cache=True, error_model="numpy")
def repeat_rebuild(reps, n, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, wall_side, reach, agf, agi,
                   cell_start, cell_items, agent_cell, nb_start, nb_j, xref, yref, fbuf, ibuf, wbuf):
    p = 0
    for _ in range(reps):
        p = _int.rebuild(n, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, wall_side, reach, agf, agi,
                         cell_start, cell_items, agent_cell, nb_start, nb_j, xref, yref, False, fbuf, ibuf, wbuf)
    return p


@nb.njit(cache=True, error_model="numpy")
def repeat_agents(reps, n, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, hc, hs, sf, absolute,
                  walls, cw_start, cw_idx, wgf, wgi, door_geo, door_nrm, stage_doors, n_stages, par, rule,
                  wall_side, k_eval, flag, mode, hstep, udx, udy, wprop, parallel):
    for r in range(reps):
        if parallel:
            _int._agents_parallel(n, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, hc, hs, sf, absolute,
                                  walls, cw_start, cw_idx, wgf, wgi, door_geo, door_nrm, stage_doors, n_stages,
                                  par, rule, wall_side, k_eval + r, flag, mode, hstep, udx, udy, wprop)
        else:
            _int._agents_serial(n, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, hc, hs, sf, absolute,
                                walls, cw_start, cw_idx, wgf, wgi, door_geo, door_nrm, stage_doors, n_stages,
                                par, rule, wall_side, k_eval + r, flag, mode, hstep, udx, udy, wprop)


@nb.njit(cache=True, error_model="numpy")
def repeat_pairs(reps, n, x, y, vx, vy, fx, fy, rad, nb_start, nb_j, pfx, pfy, pc, par,
                 mode, hstep, ci, cj, cfac, ctx, cty, omax, parallel):
    nc = 0
    for _ in range(reps):
        if parallel:
            nc = _int._pairs_parallel(n, x, y, vx, vy, fx, fy, rad, nb_start, nb_j, pfx, pfy,
                                      pc, par, mode, hstep, ci, cj, cfac, ctx, cty, omax)
        else:
            nc = _int._pairs_serial(n, x, y, vx, vy, fx, fy, rad, nb_start, nb_j, par, mode, hstep,
                                    ci, cj, cfac, ctx, cty, omax)
    return nc


@nb.njit(cache=True, error_model="numpy")
def repeat_dissipate(reps, n, vx, vy, udx, udy, wprop, nc, ci, cj, cfac, ctx, cty, edes):
    for r in range(reps):
        _int.dissipate(n, vx, vy, udx, udy, wprop, nc, ci, cj, cfac, ctx, cty, edes, (r % 2) == 0)
