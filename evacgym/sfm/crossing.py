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


@nb.njit(cache=True, error_model="numpy", inline="always")
def cross_doors(agents, i, ox, oy, t, dt, geometry, tally):
    """Update slot ``i``'s stage after it moved from ``(ox, oy)`` [m] during the step that starts at
    time ``t`` [s]; an exit crossing sets ``tally.t_evac`` of its id and counts it."""
    s = agents.stage[i]
    if s >= geometry.n_stages:
        return
    x = agents.x[i]
    y = agents.y[i]
    door_seg = geometry.door_seg
    door_nrm = geometry.door_nrm
    door_stage = geometry.door_stage
    for k in range(door_seg.shape[0]):
        ks = door_stage[k]
        if ks != s and ks != s - 1:
            continue
        ax = door_seg[k, 0]
        ay = door_seg[k, 1]
        ux = door_seg[k, 2] - ax
        uy = door_seg[k, 3] - ay
        lat = (x - ax) * ux + (y - ay) * uy
        if lat <= 0.0 or lat >= ux * ux + uy * uy:
            continue
        s_new = (x - ax) * door_nrm[k, 0] + (y - ay) * door_nrm[k, 1]
        if ks == s and s_new > 0.0:
            agents.stage[i] = s + 1
            agents.last_door[i] = k
            if geometry.door_exit[k]:
                s_old = (ox - ax) * door_nrm[k, 0] + (oy - ay) * door_nrm[k, 1]
                frac = 0.0 if s_old >= 0.0 else -s_old / (s_new - s_old)
                tally.t_evac[agents.ids[i]] = t + frac * dt
                tally.evacuated[0] += 1
            return
        if ks == s - 1 and s_new < 0.0:
            agents.stage[i] = s - 1
            return


@nb.njit(cache=True, error_model="numpy", inline="always")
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
