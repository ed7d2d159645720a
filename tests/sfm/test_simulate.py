"""simulate(): evacuation to 90 %, determinism, walls, removal, guards, parameters."""

import math

import numpy as np
import pytest

from evacgym.sfm import Scenario, SFMParams, Simulation, SimulationError, make_layout, simulate

FAST = dict(dt=2e-4, time_limit=60.0)


@pytest.mark.parametrize("layout", ["none", "one-door", "two-door"])
def test_no_agent_crosses_a_wall_at_vd6(layout):
    """v_d = 6 in every layout: the guards (which raise on a pierced wall) stay silent, and every
    agent still inside is in the room or the vestibule, on its stage's side of the inner wall."""
    lay = make_layout(layout)
    sim = Simulation(lay, SFMParams.paper(v_d=6.0), seed=3, n_agents=120, dt=1e-4)
    R = sim.params.radius
    x_exit = lay.exits[0].segment.x0
    for _ in range(16):
        sim.step(2500)
        a = sim.active()
        inside = a["stage"] < lay.n_stages
        x, y, st = a["x"][inside], a["y"][inside], a["stage"][inside]
        assert (y > -R).all() and (y < 20 + R).all() and (x > -R).all() and (x < x_exit + R).all()
        if lay.n_stages == 2:
            assert (x[st == 0] < 20 + R).all() and (x[st == 1] > 20 - R).all()
    assert sim.n_evacuated > 15


def test_evacuation_to_90_percent_and_flow():
    r = simulate(Scenario(layout="none", n_agents=40), seed=1, **FAST)
    assert r.finished and r.n_target == 36 and r.evacuated == 36
    t = np.sort(r.t_evac[np.isfinite(r.t_evac)])
    assert len(t) == 36
    assert r.flow == pytest.approx(36 / t[35])
    assert r.t_end >= t[35]
    assert set(r.p_block) == {"exit"} and r.mean_inner_density is None


def test_time_limit_gives_unfinished_without_flow():
    r = simulate(Scenario(layout="one-door", d=4, w=6, n_agents=40), seed=1, dt=2e-4, time_limit=1.0)
    assert not r.finished and r.flow is None and r.t_end == pytest.approx(1.0)
    assert r.summary()["flow"] is None and r.summary()["t_evac"] is None


def test_same_seed_same_result_different_seed_different_start():
    sc = Scenario(layout="two-door", d=4, w=8, n_agents=40)
    a = simulate(sc, seed=7, **FAST)
    b = simulate(sc, seed=7, **FAST)
    c = simulate(sc, seed=8, **FAST)
    np.testing.assert_array_equal(a.t_evac, b.t_evac)
    assert a.flow == b.flow and a.mean_overlap == b.mean_overlap
    assert not np.array_equal(a.t_evac, c.t_evac)
    s7 = Simulation(sc.build_layout(), seed=7, n_agents=40)
    s8 = Simulation(sc.build_layout(), seed=8, n_agents=40)
    assert not np.allclose(s7.initial_positions, s8.initial_positions)
    # one seed gives one initial condition in every layout (the start room is the same)
    s_none = Simulation(make_layout("none"), seed=7, n_agents=40)
    np.testing.assert_array_equal(s7.initial_positions, s_none.initial_positions)


def test_initial_condition_is_valid():
    sim = Simulation(make_layout("none"), seed=0, n_agents=200)
    p = sim.initial_positions
    R = sim.params.radius
    assert (p >= R).all() and (p <= 20 - R).all()
    d = np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))
    assert d[np.triu_indices(200, 1)].min() >= 2 * R
    speed = np.hypot(sim.initial_velocities[:, 0], sim.initial_velocities[:, 1])
    assert speed.max() <= sim.params.v_d and speed.min() >= 0


def test_replay_from_explicit_initial_state():
    sc = Scenario(layout="one-door", n_agents=30)
    a = Simulation(sc.build_layout(), seed=5, n_agents=30)
    r1 = simulate(sc, seed=5, **FAST)
    r2 = simulate(sc, seed=None, positions=a.initial_positions, velocities=a.initial_velocities, **FAST)
    np.testing.assert_array_equal(r1.t_evac, r2.t_evac)


def test_removed_agents_are_out_of_reach_and_cost_nothing():
    """Each agent is removed once its centre is an interaction range past the exit line: no agent
    still inside can feel it, and the active count drops."""
    lay = make_layout("none")
    sim = Simulation(lay, seed=2, n_agents=60, dt=2e-4)
    reach = sim.params.agent_cutoff
    assert sim.removal_distance == pytest.approx(reach)
    seen_removed = 0
    for _ in range(100):
        before = set(sim.ids[: sim.n_active])
        sim.step(400)
        after = set(sim.ids[: sim.n_active])
        removed = before - after
        seen_removed += len(removed)
        a = sim.active()
        inside = a["stage"] < lay.n_stages
        # every agent still inside is upstream of the exit line (x <= 20 + a penetration) ...
        assert (a["x"][inside] < 20 + sim.params.radius).all()
        # ... and every active evacuated agent is within the removal distance
        assert (a["x"][~inside] <= 20 + reach + 0.05).all()
        for k in removed:
            assert np.isfinite(sim.t_evac[k])
    assert seen_removed > 10
    assert sim.n_active == 60 - seen_removed


def test_time_step_too_large_raises_named_error():
    """A crowd integrated with an absurd step must stop with SimulationError naming step and agent."""
    with pytest.raises(SimulationError) as info:
        simulate(Scenario(layout="none", n_agents=200), seed=0, dt=0.02, integrator="velocity_verlet",
                 time_limit=60.0, measure=())
    e = info.value
    assert e.kind in ("speed", "wall", "nonfinite", "overlap") and e.step >= 0 and 0 <= e.agent < 200
    assert "step" in str(e) and "agent" in str(e)


@pytest.mark.parametrize("integrator", ["velocity_verlet", "split"])
@pytest.mark.parametrize("parallel", [False, True])
def test_pair_overlap_guard_names_both_agents(integrator, parallel):
    """Two agents driven into each other at 8 m/s compress past a 5 cm overlap guard: the engine
    stops with kind "overlap" naming both agents, instead of returning squeezed bodies."""
    from conftest import open_field

    p = SFMParams.paper(v_d=6.0, max_overlap=0.05, max_speed=100.0)
    sim = Simulation(open_field(), p, positions=[[-1.0, 0.0], [1.0, 0.0]], velocities=[[0, 0], [0, 0]],
                     dt=1e-4, integrator=integrator, parallel=parallel)
    sim.set_desire(heading=np.array([0.0, math.pi]), speed_factor=np.array([8.0, 8.0]) / 6.0, absolute=True)
    with pytest.raises(SimulationError) as info:
        sim.step(20000)
    e = info.value
    assert e.kind == "overlap" and {e.agent, e.other} == {0, 1}
    gap = 2 * p.radius - math.hypot(sim.x[0] - sim.x[1], sim.y[0] - sim.y[1])
    assert 0.05 < gap < 0.06  # stopped at the first step past the bound
    assert "max_overlap" in str(e)
    # the same head-on push with the default guard (one radius) settles: no error
    sim = Simulation(open_field(), SFMParams.paper(v_d=6.0, max_speed=100.0), positions=[[-1.0, 0.0], [1.0, 0.0]],
                     velocities=[[0, 0], [0, 0]], dt=1e-4, integrator=integrator, parallel=parallel)
    sim.set_desire(heading=np.array([0.0, math.pi]), speed_factor=np.array([8.0, 8.0]) / 6.0, absolute=True)
    sim.step(20000)
    assert 2 * p.radius - math.hypot(sim.x[0] - sim.x[1], sim.y[0] - sim.y[1]) < p.radius


def test_max_overlap_is_validated():
    with pytest.raises(ValueError, match="max_overlap"):
        SFMParams.paper(max_overlap=0.0)
    with pytest.raises(ValueError, match="max_overlap"):
        SFMParams.paper(max_overlap=1.0)


def test_bad_arguments_are_value_errors():
    with pytest.raises(ValueError, match="dt"):
        simulate(Scenario(), dt=0.0)
    with pytest.raises(ValueError, match="measure"):
        simulate(Scenario(), measure=("speed",))
    with pytest.raises(ValueError, match="sample_interval"):
        simulate(Scenario(), dt=3e-4, sample_interval=0.5)
    with pytest.raises(ValueError, match="kappa_t"):
        SFMParams(kappa_t=-1)
    with pytest.raises(ValueError, match="radius"):
        SFMParams(radius=0)
    with pytest.raises(ValueError, match="n_agents"):
        Scenario(n_agents=0)
    with pytest.raises(ValueError, match="routing"):
        simulate(Scenario(), routing="random")
    assert SFMParams.paper().wall_friction == SFMParams.paper().kappa_t
    assert SFMParams(kappa_w=1.0).wall_friction == 1.0


def test_measurements_only_when_asked():
    sc = Scenario(layout="two-door", n_agents=40)
    r = simulate(sc, seed=1, measure=(), **FAST)
    assert r.mean_overlap is None and r.mean_inner_density is None and r.p_block == {}
    r2 = simulate(sc, seed=1, **FAST)
    np.testing.assert_array_equal(r.t_evac, r2.t_evac)  # measuring does not perturb the dynamics
    assert r2.mean_inner_density is not None and r2.mean_overlap is not None
    assert set(r2.p_block) == {"exit", "vestibule_door", "inside_vestibule"}


def test_trajectory_recording():
    sc = Scenario(layout="none", n_agents=30)
    r = simulate(sc, seed=1, record=True, **FAST)
    tr = r.trajectory
    arr = tr.as_array()
    assert arr.shape[1] == 6 and len(arr) > 30
    assert set(np.unique(tr.time)) == set(r.sample_times)
    first = tr.time == r.sample_times[0]
    assert first.sum() <= 30 and np.isfinite(arr).all()


def test_routing_rule_is_an_option():
    sc = Scenario(layout="one-door", n_agents=40)
    a = simulate(sc, seed=1, routing="nearest", **FAST)
    b = simulate(sc, seed=1, routing="centre", **FAST)
    assert a.finished and b.finished and a.flow != b.flow
