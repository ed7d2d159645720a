"""Time integration: velocity Verlet as LAMMPS does it (SPEC §4), the whole step loop in numba.

One step of length ``dt``::

    v ← v + (dt/2) F/m          half kick with the forces of the last step
    x ← x + dt v                drift
    door crossings → stages, evacuation times (interpolated inside the step), removals
                                a centre past a door's line and between its jambs has crossed it
    cell lists, F(x, v)         velocity-dependent forces at the half-step velocity (as LAMMPS)
    v ← v + (dt/2) F/m          second half kick
    guards: NaN/inf, speed bound, wall crossing → error code, the caller raises

Evacuated agents keep walking along the exit normal and are removed (compacted out of the arrays,
so they cost nothing) once their centre is ``removal_distance`` past the exit line. With the
default ``removal_distance`` equal to the agent interaction range, a removed agent is out of
reach of every agent still inside, so removal does not change their forces.
"""

from __future__ import annotations

import math

import numba as nb

from .forces import P_M, P_TAU, P_VD, P_VMAX, agent_interactions, desire_force
from .neighbours import build_cells
from .routing import desired_direction

__all__ = ["ERR_NONE", "ERR_NONFINITE", "ERR_SPEED", "ERR_WALL", "compute_forces", "advance"]

ERR_NONE, ERR_NONFINITE, ERR_SPEED, ERR_WALL = 0, 1, 2, 3

# Layout of the integer counter vector shared with Python.
C_ACTIVE, C_EVAC, C_STEP, C_AGENT_STEPS = 0, 1, 2, 3


@nb.njit(cache=True, inline="always")
def _force_on(i, x, y, vx, vy, rad, ids, stage, last_door, hc, hs, sf, absolute,
              cell_start, cell_items, agent_cell, nx, ny, walls, cw_start, cw_idx,
              door_seg, door_nrm, door_stage, n_stages, par, rule, wall_side, k_eval):
    a = ids[i]
    ex, ey = desired_direction(x[i], y[i], stage[i], last_door[i], door_seg, door_nrm, door_stage,
                               n_stages, rad[i], rule)
    if absolute[a]:
        dxe = hc[a]
        dye = hs[a]
    else:
        dxe = hc[a] * ex - hs[a] * ey
        dye = hs[a] * ex + hc[a] * ey
    fdx, fdy = desire_force(vx[i], vy[i], dxe, dye, par[P_VD] * sf[a], par[P_M], par[P_TAU])
    fix, fiy, crossed = agent_interactions(i, x, y, vx, vy, rad, cell_start, cell_items, agent_cell,
                                           nx, ny, walls, cw_start, cw_idx, par, wall_side, k_eval)
    return fdx + fix, fdy + fiy, crossed


@nb.njit(cache=True)
def _forces_serial(n, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, hc, hs, sf, absolute,
                   cell_start, cell_items, agent_cell, nx, ny, walls, cw_start, cw_idx,
                   door_seg, door_nrm, door_stage, n_stages, par, rule, wall_side, k_eval, flag):
    for i in range(n):
        fx[i], fy[i], flag[i] = _force_on(
            i, x, y, vx, vy, rad, ids, stage, last_door, hc, hs, sf, absolute, cell_start, cell_items,
            agent_cell, nx, ny, walls, cw_start, cw_idx, door_seg, door_nrm, door_stage, n_stages, par,
            rule, wall_side, k_eval)


@nb.njit(cache=True, parallel=True)
def _forces_parallel(n, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, hc, hs, sf, absolute,
                     cell_start, cell_items, agent_cell, nx, ny, walls, cw_start, cw_idx,
                     door_seg, door_nrm, door_stage, n_stages, par, rule, wall_side, k_eval, flag):
    # Each agent's sum runs in a fixed order, so results do not depend on the thread count.
    for i in nb.prange(n):
        fx[i], fy[i], flag[i] = _force_on(
            i, x, y, vx, vy, rad, ids, stage, last_door, hc, hs, sf, absolute, cell_start, cell_items,
            agent_cell, nx, ny, walls, cw_start, cw_idx, door_seg, door_nrm, door_stage, n_stages, par,
            rule, wall_side, k_eval)


@nb.njit(cache=True)
def compute_forces(n, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, hc, hs, sf, absolute,
                   cell_start, cell_items, agent_cell, grid_f, grid_i, walls, cw_start, cw_idx,
                   door_seg, door_nrm, door_stage, n_stages, par, rule, wall_side, k_eval, flag, parallel):
    """Rebuild the cell lists and fill ``fx, fy`` with the total force on agents ``0..n-1`` [N].

    ``k_eval`` must grow by one per step (it dates the wall-side memory); ``flag[i]`` is set to a
    wall that agent ``i`` pierced by more than its radius, else -1.
    """
    nx = grid_i[0]
    ny = grid_i[1]
    build_cells(x, y, n, grid_f[0], grid_f[1], grid_f[2], nx, ny, cell_start, cell_items, agent_cell)
    if parallel:
        _forces_parallel(n, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, hc, hs, sf, absolute,
                         cell_start, cell_items, agent_cell, nx, ny, walls, cw_start, cw_idx,
                         door_seg, door_nrm, door_stage, n_stages, par, rule, wall_side, k_eval, flag)
    else:
        _forces_serial(n, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, hc, hs, sf, absolute,
                       cell_start, cell_items, agent_cell, nx, ny, walls, cw_start, cw_idx,
                       door_seg, door_nrm, door_stage, n_stages, par, rule, wall_side, k_eval, flag)


@nb.njit(cache=True)
def advance(x, y, vx, vy, fx, fy, rad, ids, stage, last_door, t_evac, hc, hs, sf, absolute,
            counters, err, cell_start, cell_items, agent_cell, grid_f, grid_i, walls, cw_start, cw_idx,
            door_seg, door_nrm, door_stage, door_exit, n_stages, par, rule, dt, n_steps, n_target,
            removal_distance, parallel, flag, wall_side):
    """Advance up to ``n_steps`` velocity-Verlet steps in place.

    Stops early once ``counters[C_EVAC] >= n_target`` or on a guard failure, which fills
    ``err = [code, agent id, step, wall]`` and returns with the state of the failing step.
    Returns the number of steps taken.
    """
    m = par[P_M]
    vmax2 = par[P_VMAX] * par[P_VMAX]
    h = 0.5 * dt / m
    n_doors = door_seg.shape[0]
    n = counters[C_ACTIVE]
    taken = 0
    for _ in range(n_steps):
        step = counters[C_STEP]
        t = step * dt
        # Half kick, drift, door crossings.
        for i in range(n):
            vx[i] += h * fx[i]
            vy[i] += h * fy[i]
            ox = x[i]
            oy = y[i]
            x[i] = ox + dt * vx[i]
            y[i] = oy + dt * vy[i]
            s = stage[i]
            if s >= n_stages:
                continue
            for k in range(n_doors):
                ks = door_stage[k]
                if ks != s and ks != s - 1:
                    continue
                # Position-based: past the door line and between its jambs.
                ax = door_seg[k, 0]
                ay = door_seg[k, 1]
                ux = door_seg[k, 2] - ax
                uy = door_seg[k, 3] - ay
                lat = (x[i] - ax) * ux + (y[i] - ay) * uy
                if lat <= 0.0 or lat >= ux * ux + uy * uy:
                    continue
                s_new = (x[i] - ax) * door_nrm[k, 0] + (y[i] - ay) * door_nrm[k, 1]
                if ks == s and s_new > 0.0:
                    stage[i] = s + 1
                    last_door[i] = k
                    if door_exit[k]:
                        s_old = (ox - ax) * door_nrm[k, 0] + (oy - ay) * door_nrm[k, 1]
                        frac = 0.0 if s_old >= 0.0 else -s_old / (s_new - s_old)
                        t_evac[ids[i]] = t + frac * dt
                        counters[C_EVAC] += 1
                    break
                if ks == s - 1 and s_new < 0.0:
                    stage[i] = s - 1
                    break
        # Removal of agents far enough past their exit (swap with the last active slot).
        i = 0
        while i < n:
            if stage[i] >= n_stages:
                k = last_door[i]
                past = (x[i] - door_seg[k, 0]) * door_nrm[k, 0] + (y[i] - door_seg[k, 1]) * door_nrm[k, 1]
                if past > removal_distance:
                    j = n - 1
                    x[i] = x[j]
                    y[i] = y[j]
                    vx[i] = vx[j]
                    vy[i] = vy[j]
                    fx[i] = fx[j]
                    fy[i] = fy[j]
                    rad[i] = rad[j]
                    ids[i] = ids[j]
                    stage[i] = stage[j]
                    last_door[i] = last_door[j]
                    wall_side[i, :] = wall_side[j, :]
                    n -= 1
                    continue
            i += 1
        counters[C_ACTIVE] = n
        counters[C_AGENT_STEPS] += n
        compute_forces(n, x, y, vx, vy, fx, fy, rad, ids, stage, last_door, hc, hs, sf, absolute,
                       cell_start, cell_items, agent_cell, grid_f, grid_i, walls, cw_start, cw_idx,
                       door_seg, door_nrm, door_stage, n_stages, par, rule, wall_side, step + 1, flag,
                       parallel)
        for i in range(n):
            vx[i] += h * fx[i]
            vy[i] += h * fy[i]
            v2 = vx[i] * vx[i] + vy[i] * vy[i]
            if not (math.isfinite(x[i]) and math.isfinite(y[i]) and math.isfinite(v2)):
                err[0] = ERR_NONFINITE
            elif v2 > vmax2:
                err[0] = ERR_SPEED
            elif flag[i] >= 0:
                err[0] = ERR_WALL
                err[3] = flag[i]
            if err[0] != ERR_NONE:
                err[1] = ids[i]
                err[2] = step
                counters[C_STEP] = step + 1
                return taken + 1
        counters[C_STEP] = step + 1
        taken += 1
        if counters[C_EVAC] >= n_target:
            break
    return taken
