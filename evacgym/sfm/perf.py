"""Helpers to time the phases of a :class:`~evacgym.sfm.simulate.Simulation` step (benchmark)."""

from __future__ import annotations

import copy
import time

import numpy as np

from . import integrate as _int
from . import phases as _ph


def _best(f, reps_total_s: float = 0.2, repeat: int = 5) -> float:
    """Minimum over ``repeat`` runs of the seconds one call of ``f(reps)`` takes per rep."""
    f(1)
    t = time.perf_counter()
    f(1)
    one = max(time.perf_counter() - t, 1e-7)
    reps = max(1, int(reps_total_s / repeat / one))
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        f(reps)
        best = min(best, (time.perf_counter() - t) / reps)
    return best


def phase_times(sim, budget_s: float = 0.2) -> dict:
    """Seconds per call of each phase at the simulation's current state (on a copy)."""
    s = copy.deepcopy(sim)
    s._set_threads()
    n = s.n_active
    par = s.parallel
    hstep = 0.5 * s.dt
    k_eval = s.steps + 1
    reach = s.params.social_cutoff + s.skin

    def rebuild(r):
        _ph.repeat_rebuild(r, n, s.x, s.y, s.vx, s.vy, s.fx, s.fy, s.rad, s.ids, s.stage, s.last_door,
                           s._wall_side, reach, s._grid_f, s._grid_i, s._cell_start, s._cell_items, s._agent_cell,
                           s._nb_start, s._nb_j, s._xref, s._yref, s._fbuf, s._ibuf, s._wbuf)

    def agents(r):
        _ph.repeat_agents(r, n, s.x, s.y, s.vx, s.vy, s.fx, s.fy, s.rad, s.ids, s.stage, s.last_door,
                          s.heading_cos, s.heading_sin, s.speed_factor, s.absolute, s.walls, s._ww_start, s._ww_idx,
                          s._wgrid_f, s._wgrid_i, s._door_geo, s._door_nrm, s._stage_doors, s.n_stages, s._par,
                          s.rule, s._wall_side, k_eval, s._flag, s._mode, hstep, s._udx, s._udy, s._wprop, par)

    def pairs(r):
        _ph.repeat_pairs(r, n, s.x, s.y, s.vx, s.vy, s.fx, s.fy, s.rad, s._nb_start, s._nb_j, s._pfx, s._pfy,
                         s._pc, s._par, s._mode, hstep, s._ci, s._cj, s._cfac, s._ctx, s._cty, s._omax, par)

    out = {"rebuild": _best(rebuild, budget_s), "agents": _best(agents, budget_s), "pairs": _best(pairs, budget_s)}
    if s._mode == 1:
        nc = int(s.counters[_int.C_CONTACTS])
        edes = float(np.exp(-hstep / s.params.tau))

        def diss(r):
            _ph.repeat_dissipate(r, n, s.vx, s.vy, s._udx, s._udy, s._wprop, nc, s._ci, s._cj, s._cfac, s._ctx,
                                 s._cty, edes)

        out["dissipate"] = 2 * _best(diss, budget_s)
    else:
        out["dissipate"] = 0.0
    return out
