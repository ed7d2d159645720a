"""Door crossings: stages, evacuation times and the removal of evacuated agents (SPEC §2).

An agent in stage ``s`` moves to stage ``s + 1`` when its centre passes a door of stage ``s``
(position-based: past the door line, between its jambs), and back to ``s − 1`` if it steps back
across a door of stage ``s − 1``. Crossing an exit records the evacuation time, interpolated
inside the step. Evacuated agents keep walking along the exit normal and are removed (their slot
is filled by the last active one) once their centre is ``removal_distance`` past the exit line.
"""

from __future__ import annotations

import numba as nb

from .state import move_slot

__all__ = ["cross_doors", "remove_evacuated"]


@nb.njit(cache=True, error_model="numpy")
def cross_doors(n, agents, scratch, geometry, tally, t, dt):
    """Update the stages of slots ``0..n-1`` after they moved from ``scratch.xold, yold`` [m] during
    the step that starts at time ``t`` [s]; an exit crossing sets ``tally.t_evac`` of its id and
    counts it. (One call per step with the arrays taken out of the containers once: a per-agent
    call that takes the containers pays their reference counting, ~450 ns per agent.)"""
    x = agents.x
    y = agents.y
    stage = agents.stage
    last_door = agents.last_door
    ids = agents.ids
    xold = scratch.xold
    yold = scratch.yold
    door_seg = geometry.door_seg
    door_nrm = geometry.door_nrm
    door_stage = geometry.door_stage
    door_exit = geometry.door_exit
    n_stages = geometry.n_stages
    t_evac = tally.t_evac
    evacuated = 0
    for i in range(n):
        s = stage[i]
        if s >= n_stages:
            continue
        xi = x[i]
        yi = y[i]
        for k in range(door_seg.shape[0]):
            ks = door_stage[k]
            if ks != s and ks != s - 1:
                continue
            ax = door_seg[k, 0]
            ay = door_seg[k, 1]
            ux = door_seg[k, 2] - ax
            uy = door_seg[k, 3] - ay
            lat = (xi - ax) * ux + (yi - ay) * uy
            if lat <= 0.0 or lat >= ux * ux + uy * uy:
                continue
            s_new = (xi - ax) * door_nrm[k, 0] + (yi - ay) * door_nrm[k, 1]
            if ks == s and s_new > 0.0:
                stage[i] = s + 1
                last_door[i] = k
                if door_exit[k]:
                    s_old = (xold[i] - ax) * door_nrm[k, 0] + (yold[i] - ay) * door_nrm[k, 1]
                    frac = 0.0 if s_old >= 0.0 else -s_old / (s_new - s_old)
                    t_evac[ids[i]] = t + frac * dt
                    evacuated += 1
                break
            if ks == s - 1 and s_new < 0.0:
                stage[i] = s - 1
                break
    tally.evacuated[0] += evacuated


@nb.njit(cache=True, error_model="numpy")
def remove_evacuated(agents, n, geometry, removal_distance, tally):
    """Remove the evacuated agents more than ``removal_distance`` [m] past their exit line from
    slots ``0..n-1``; returns the new number of active slots (marks the neighbour list dirty)."""
    door_seg = geometry.door_seg
    door_nrm = geometry.door_nrm
    i = 0
    while i < n:
        if agents.stage[i] >= geometry.n_stages:
            k = agents.last_door[i]
            past = ((agents.x[i] - door_seg[k, 0]) * door_nrm[k, 0]
                    + (agents.y[i] - door_seg[k, 1]) * door_nrm[k, 1])
            if past > removal_distance:
                move_slot(agents, i, n - 1)
                n -= 1
                tally.dirty[0] = 1
                continue
        i += 1
    return n
