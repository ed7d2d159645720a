"""Mechanics of the options for the paper's unstated choices (docs/fidelity.md): per-group wall
friction, jamb end points, the Coulomb cap, initial velocities, vestibule placement, removal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evacgym.sfm import SFMParams, Simulation, make_layout
from evacgym.sfm.forces import coulomb_cap, pair_kernel
from evacgym.sfm.geometry import WALL_GROUPS
from evacgym.sfm.initial import random_velocities
from evacgym.sfm.layouts import EXIT_WIDTH, ROOM_SIZE

P = SFMParams.paper(v_d=6.0)
D = 0.46
R = 0.23


def _groups(layout):
    return [WALL_GROUPS[g] for g in layout.wall_group_array()]


def test_wall_groups_of_the_paper_layouts():
    one = make_layout("one-door", 4, 6)
    x_exit = ROOM_SIZE + 4 * D
    for s, g in zip(one.walls, _groups(one)):
        if s.x0 == s.x1 == x_exit:
            assert g == "exit"
        elif s.x0 == s.x1 == ROOM_SIZE:
            assert g == "panel"
        else:
            assert g == "room"
    assert _groups(one).count("exit") == 2 and _groups(one).count("panel") == 2
    two = make_layout("two-door", 4, 8)
    assert _groups(two).count("panel") == 3  # the middle panel and the two side panels
    none = make_layout("none")
    assert _groups(none).count("exit") == 2 and "panel" not in _groups(none)


def _one_agent(layout, pos, vel, **params):
    return Simulation(layout, P.replace(**params), positions=np.array([pos]), velocities=np.array([vel]),
                      integrator="velocity_verlet", dt=1e-4)


def test_exit_wall_friction_is_its_own_coefficient():
    """An agent sliding along the exit wall at 1 m/s with overlap g feels −κ_w,exit g v_t; the room
    walls keep κ_w."""
    lay = make_layout("one-door", 4, 6)
    x_exit = ROOM_SIZE + 4 * D
    g = 0.03
    pos, vel = (x_exit - R + g, 5.0), (0.0, 1.0)
    base = _one_agent(lay, pos, vel)
    slip = _one_agent(lay, pos, vel, kappa_w_exit=0.0)
    half = _one_agent(lay, pos, vel, kappa_w_exit=0.5 * P.kappa_t)
    assert base.fx[0] == slip.fx[0]  # normal part unchanged
    assert base.fy[0] - slip.fy[0] == pytest.approx(-P.kappa_t * g * 1.0, rel=1e-9)
    assert half.fy[0] - slip.fy[0] == pytest.approx(-0.5 * P.kappa_t * g, rel=1e-9)
    # an agent on the bottom (room) wall does not see kappa_w_exit
    pos2, vel2 = (10.0, R - g), (1.0, 0.0)
    assert _one_agent(lay, pos2, vel2).fx[0] == _one_agent(lay, pos2, vel2, kappa_w_exit=0.0).fx[0]
    room0 = _one_agent(lay, pos2, vel2, kappa_w=0.0, kappa_w_exit=P.kappa_t, kappa_w_panel=P.kappa_t)
    assert _one_agent(lay, pos2, vel2).fx[0] - room0.fx[0] == pytest.approx(-P.kappa_t * g, rel=1e-9)


def test_panel_wall_friction_is_its_own_coefficient():
    lay = make_layout("one-door", 4, 6)
    g = 0.02
    pos, vel = (ROOM_SIZE - R + g, 3.0), (0.0, -2.0)  # room side of the inner wall, sliding down
    d = _one_agent(lay, pos, vel).fy[0] - _one_agent(lay, pos, vel, kappa_w_panel=0.0).fy[0]
    assert d == pytest.approx(P.kappa_t * g * 2.0, rel=1e-9)
    assert _one_agent(lay, pos, vel).fy[0] == _one_agent(lay, pos, vel, kappa_w_exit=0.0).fy[0]


def test_jamb_end_points_can_be_switched_off():
    """Near the lower exit jamb (20, 10 − DS/2) of the bare room, with the centre projecting past
    the segment's end, the jamb acts as a point obstacle; with wall_ends=False it does not."""
    lay = make_layout("none")
    jy = ROOM_SIZE / 2 - EXIT_WIDTH / 2
    pos = (ROOM_SIZE - 0.1, jy + 0.12)
    on = _one_agent(lay, pos, (0.0, 0.0))
    off = _one_agent(lay, pos, (0.0, 0.0), wall_ends=False)
    r = math.hypot(0.1, 0.12)
    f = P.A * math.exp((R - r) / P.B) + P.k_n * (R - r)
    assert on.fx[0] - off.fx[0] == pytest.approx(f * (-0.1 / r), rel=1e-9)
    assert on.fy[0] - off.fy[0] == pytest.approx(f * (0.12 / r), rel=1e-9)
    # an interior contact is unaffected
    pos2 = (ROOM_SIZE - R + 0.02, 4.0)
    assert _one_agent(lay, pos2, (0.0, 1.0)).fx[0] == _one_agent(lay, pos2, (0.0, 1.0), wall_ends=False).fx[0]


def test_coulomb_cap_kernel():
    assert coulomb_cap(500.0, 1000.0, -1.0) == 500.0
    assert coulomb_cap(500.0, 1000.0, 0.3) == 300.0
    assert coulomb_cap(-500.0, -1000.0, 0.3) == -300.0
    assert coulomb_cap(100.0, 1000.0, 0.3) == 100.0
    dx, dy, rij = 0.4, 0.0, 0.46
    args = (dx, dy, dx * dx, rij, 0.0, 3.0, 2000.0, 1 / 0.08, 3600.0, 3.05e5, 0)
    free = pair_kernel(*args)
    capped = pair_kernel(*args, 0.2)
    g = rij - dx
    fn = 2000.0 * math.exp(g / 0.08) + 3600.0 * g
    assert free[0] == pytest.approx(fn) and capped[0] == pytest.approx(fn)  # normal part unchanged
    assert free[1] == pytest.approx(3.05e5 * g * 3.0)  # κ_t g Δv_t ≫ μ f_n here
    assert capped[1] == pytest.approx(0.2 * fn)
    assert pair_kernel(*args, 1e9)[1] == free[1]


def test_coulomb_cap_on_walls_and_split_refused():
    lay = make_layout("one-door", 4, 6)
    g = 0.03
    x_exit = ROOM_SIZE + 4 * D
    pos, vel = (x_exit - R + g, 5.0), (0.0, 1.0)
    slip = _one_agent(lay, pos, vel, kappa_w_exit=0.0, kappa_w_panel=0.0, kappa_w=0.0)
    cap = _one_agent(lay, pos, vel, coulomb_mu=0.1)
    fn = P.A * math.exp(g / P.B) + P.k_n * g
    assert cap.fy[0] - slip.fy[0] == pytest.approx(-0.1 * fn, rel=1e-9)
    with pytest.raises(ValueError, match="velocity_verlet"):
        Simulation(lay, P.replace(coulomb_mu=0.1), n_agents=5, integrator="split")


def test_initial_velocities():
    rng = np.random.default_rng(1)
    v = random_velocities(rng, 40000, 6.0, "gaussian", 0.7)
    assert abs(v.mean()) < 0.02 and v.std(axis=0) == pytest.approx([0.7, 0.7], rel=0.03)
    assert not random_velocities(rng, 10, 6.0, "zero").any()
    u = random_velocities(rng, 40000, 6.0, "uniform")
    sp = np.hypot(u[:, 0], u[:, 1])
    assert sp.max() <= 6.0 and sp.mean() == pytest.approx(3.0, rel=0.02)
    with pytest.raises(ValueError, match="initial_sigma"):
        random_velocities(rng, 3, 6.0, "gaussian", -1.0)
    with pytest.raises(ValueError, match="initial_speed"):
        random_velocities(rng, 3, 6.0, "normal")
    sim = Simulation(make_layout("none"), P.replace(initial_sigma=0.5), n_agents=200, initial_speed="gaussian")
    assert np.std(np.concatenate([sim.vx, sim.vy])) == pytest.approx(0.5, rel=0.15)


def test_vestibule_inside_the_room():
    lay = make_layout("one-door", 4, 6, placement="inside")
    x_in = ROOM_SIZE - 4 * D
    assert lay.placement == "inside" and lay.spawn.xmax == pytest.approx(x_in) and lay.spawn.xmin == 0
    xs = [c for s in lay.walls for c in (s.x0, s.x1)]
    assert min(xs) == 0.0 and max(xs) == pytest.approx(ROOM_SIZE)  # all inside the 20 × 20 square
    exit_door = [d for d in lay.doors if d.role == "exit"][0]
    assert exit_door.segment.x0 == pytest.approx(ROOM_SIZE)
    vest = [d for d in lay.doors if d.role != "exit"][0]
    assert vest.segment.x0 == pytest.approx(x_in)
    assert lay.regions["inner_vestibule"].xmin == pytest.approx(x_in)
    assert _groups(lay) == _groups(make_layout("one-door", 4, 6))
    sim = Simulation(lay, P, n_agents=150, seed=3)
    assert (sim.x < x_in).all()
    with pytest.raises(ValueError, match="placement"):
        make_layout("one-door", 4, 6, placement="outside")
    with pytest.raises(ValueError, match="d must leave a room"):
        make_layout("two-door", 42, 8, placement="inside")


def test_set_walls_keeps_groups_and_new_walls_are_panels():
    lay = make_layout("one-door", 4, 6)
    sim = Simulation(lay, P, n_agents=10)
    walls = sim.walls.copy()
    extra = np.array([[ROOM_SIZE, 9.0, ROOM_SIZE, 9.5]])
    sim.set_walls(np.vstack([walls, extra]))
    assert list(sim._geometry.wall_group) == list(lay.wall_group_array()) + [2]
    with pytest.raises(ValueError, match="groups"):
        sim.set_walls(walls, groups=np.zeros(len(walls) + 1))


@pytest.mark.parametrize("kw, match", [({"kappa_w_exit": -1.0}, "kappa_w_exit"), ({"kappa_w_panel": math.nan}, "kappa_w_panel"),
                                       ({"coulomb_mu": -0.1}, "coulomb_mu"), ({"wall_ends": 1}, "wall_ends"),
                                       ({"initial_sigma": 100.0}, "initial_sigma")])
def test_params_validation(kw, match):
    with pytest.raises(ValueError, match=match):
        SFMParams(**kw)


def test_defaults_are_todays():
    p = SFMParams()
    assert p.wall_friction_groups == (p.kappa_t,) * 3 and p.wall_ends and p.coulomb_mu is None
    sim = Simulation(make_layout("one-door"), p, n_agents=5)
    s = sim._settings
    assert (s.kappa_w, s.kappa_w_exit, s.kappa_w_panel, s.wall_ends, s.coulomb_mu) == (p.kappa_t,) * 3 + (True, -1.0)
    assert sim.removal_distance == pytest.approx(1.46)
