"""Helpers to time the phases of a :class:`~evacgym.sfm.simulate.Simulation` step (benchmark)."""

from __future__ import annotations

import copy
import time

import numpy as np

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
    """Seconds per call of each phase at the simulation's current state (on a copy); with
    ``far_every > 1`` also ``"far"``: the far pass per step (one call / ``far_every``)."""
    s = copy.deepcopy(sim)
    s._set_threads()
    n = s.n_active
    ag, ctl, geo, scr, st, tl = s._agents, s._control, s._geometry, s._scratch, s._settings, s._tally
    k_eval = s.steps + 1

    def rebuild(r):
        _ph.repeat_rebuild(r, n, ag, geo, scr, st, tl)

    def agents(r):
        _ph.repeat_agents(r, n, ag, ctl, geo, scr, st, k_eval)

    def pairs(r):
        _ph.repeat_pairs(r, n, ag, scr, st, tl)

    out = {"rebuild": _best(rebuild, budget_s), "agents": _best(agents, budget_s), "pairs": _best(pairs, budget_s)}
    if st.integrator == 1:
        nc = int(tl.contacts[0])
        edes = float(np.exp(-(0.5 * s.dt) / s.params.tau))

        def diss(r):
            _ph.repeat_dissipate(r, n, ag, scr, nc, edes)

        out["dissipate"] = 2 * _best(diss, budget_s)
    else:
        out["dissipate"] = 0.0
    if st.far_every > 1:
        def far(r):
            _ph.repeat_far(r, n, ag, scr, st)

        out["far"] = _best(far, budget_s) / st.far_every
    return out
