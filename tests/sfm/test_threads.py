"""Thread count and neighbour-list settings do not change results (bitwise, by construction)."""

import numpy as np
import pytest

from evacgym.sfm import SFMParams, Simulation, make_layout


def _run(integrator, dt, steps, **kw):
    sim = Simulation(make_layout("one-door", 4, 6), SFMParams.paper(), seed=11, n_agents=150, dt=dt,
                     integrator=integrator, **kw)
    # start from a crowded state: walk to the door first
    sim.step(steps)
    return sim


@pytest.mark.parametrize("integrator,dt,steps", [("velocity_verlet", 2e-4, 3000), ("split", 2e-3, 400)])
def test_serial_parallel_and_thread_counts_identical(integrator, dt, steps):
    ref = _run(integrator, dt, steps)
    assert ref.stats()["pairs"] > 0  # pairs in the list
    for kw in ({"parallel": True, "threads": 1}, {"parallel": True, "threads": 2}):
        sim = _run(integrator, dt, steps, **kw)
        for name in ("x", "y", "vx", "vy", "ids", "stage"):
            np.testing.assert_array_equal(getattr(sim, name), getattr(ref, name), err_msg=f"{name} {kw}")
        np.testing.assert_array_equal(sim.t_evac, ref.t_evac)


def test_large_crowd_parallel_paths_identical():
    """3 000 agents in the scaled scene (slots sorted by cell, agents removed at the exit):
    serial and 2 threads agree bitwise, evacuation times too."""
    from evacgym.sfm.scaled_layouts import scaled_one_door

    def run(**kw):
        sim = Simulation(scaled_one_door(3000), SFMParams.paper(), seed=5, n_agents=3000, dt=2e-3,
                         integrator="split", reorder=True, **kw)
        sim.step(1500)
        return sim

    ref = run()
    assert ref.reorder and np.isfinite(ref.t_evac).sum() > 0  # slots sorted by cell; some agents left
    sim = run(parallel=True, threads=2)
    for name in ("x", "y", "vx", "vy", "ids", "stage"):
        np.testing.assert_array_equal(getattr(sim, name), getattr(ref, name), err_msg=name)
    np.testing.assert_array_equal(sim.t_evac, ref.t_evac)


def test_skin_changes_only_rounding():
    """The Verlet skin changes which pairs are listed, not which interact: results agree to rounding
    over a short horizon (chaos amplifies rounding later)."""
    a = _run("velocity_verlet", 1e-4, 300, skin=0.0)
    b = _run("velocity_verlet", 1e-4, 300, skin=0.3)
    oa, ob = np.argsort(a.ids[: a.n_active]), np.argsort(b.ids[: b.n_active])
    np.testing.assert_allclose(a.x[: a.n_active][oa], b.x[: b.n_active][ob], rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.vy[: a.n_active][oa], b.vy[: b.n_active][ob], rtol=0, atol=1e-7)
    assert a.stats()["rebuilds"] > b.stats()["rebuilds"]  # more rebuilds without skin


def test_reorder_keeps_identities():
    a = _run("split", 2e-3, 200, reorder=False)
    b = _run("split", 2e-3, 200, reorder=True)
    assert not np.array_equal(a.ids, b.ids) or a.n_active < 3  # slots were permuted
    oa, ob = np.argsort(a.ids[: a.n_active]), np.argsort(b.ids[: b.n_active])
    np.testing.assert_array_equal(a.ids[: a.n_active][oa], b.ids[: b.n_active][ob])
    # only summation order differs: close after 0.4 s (chaos not yet dominant at this horizon)
    np.testing.assert_allclose(a.x[: a.n_active][oa], b.x[: b.n_active][ob], atol=1e-6)


def test_bad_numerics_options_raise():
    lay = make_layout("none")
    with pytest.raises(ValueError, match="integrator"):
        Simulation(lay, n_agents=5, integrator="rk4")
    with pytest.raises(ValueError, match="skin"):
        Simulation(lay, n_agents=5, skin=-0.1)
    with pytest.raises(ValueError, match="threads"):
        Simulation(lay, n_agents=5, parallel=True, threads=0)
