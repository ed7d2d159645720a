"""Per-phase timing kernels for the benchmark: each repeats one phase of the step ``reps`` times
inside numba, so the Python call overhead does not count. They run on a copy of a state."""

from __future__ import annotations

import numba as nb

from . import integrate as _int


@nb.njit(cache=True, error_model="numpy")
def repeat_rebuild(reps, n, agents, geometry, scratch, settings, tally):
    p = 0
    for _ in range(reps):
        p = _int.rebuild(n, agents, geometry, scratch, settings, tally, False)
    return p


@nb.njit(cache=True, error_model="numpy")
def repeat_agents(reps, n, agents, control, geometry, scratch, settings, k_eval):
    for r in range(reps):
        if settings.parallel:
            _int.agents_parallel(n, agents, control, geometry, scratch, settings, k_eval + r)
        else:
            _int.agents_range(0, n, agents, control, geometry, scratch, settings, k_eval + r)


@nb.njit(cache=True, error_model="numpy")
def repeat_pairs(reps, n, agents, scratch, settings, tally):
    nc = 0
    for _ in range(reps):
        if settings.parallel:
            nc = _int.pairs_parallel(n, agents, scratch, settings, tally)
        else:
            nc = _int.pairs_serial(n, agents, scratch, settings, tally)
    return nc


@nb.njit(cache=True, error_model="numpy")
def repeat_dissipate(reps, n, agents, scratch, nc, edes):
    for r in range(reps):
        _int.dissipate(n, agents, scratch, nc, edes, (r % 2) == 0)


@nb.njit(cache=True, error_model="numpy")
def repeat_far(reps, n, agents, scratch, settings):
    for _ in range(reps):
        _int.pairs_far(n, agents, scratch, settings)
