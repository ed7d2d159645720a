"""Physics of the engine: relaxation, pair forces, momentum, contact signs, walls."""

import math

import numpy as np
import pytest

from evacgym.sfm import Door, Layout, Region, Segment, SFMParams, Simulation
from evacgym.sfm.forces import body, desire, pair_kernel, sliding, social, wall_sliding

from conftest import open_field

P = SFMParams.paper()


def pair_force(dx, dy, r, rij, dvx, dvy, A, B, kn, kt):
    """Total pair force on i (velocity-Verlet mode), through the engine's own pair kernel."""
    fx, fy, _, _, _ = pair_kernel(dx, dy, r * r, rij, dvx, dvy, A, 1.0 / B, kn, kt, 0)
    return fx, fy


def test_force_terms_are_the_papers_equations():
    """Eq. 2, 3, 4 term by term, as the engine evaluates them."""
    g = 0.03
    assert social(g, P.A, 1 / P.B) == pytest.approx(P.A * math.exp(g / P.B), rel=1e-15)
    assert body(g, P.k_n) == P.k_n * g
    # Δv·t with t = (0, 1): only the y component counts
    assert sliding(g, P.kappa_t, 0.7, 0.5, 0.0, 1.0) == pytest.approx(P.kappa_t * g * 0.5, rel=1e-15)
    assert wall_sliding(g, P.kappa_t, 0.7, 0.5, 1.0, 0.0) == pytest.approx(-P.kappa_t * g * 0.7, rel=1e-15)
    fx, fy = desire(6.0, 0.6, 0.8, 1.0, -1.0, P.mass / P.tau)
    assert (fx, fy) == pytest.approx((P.mass * (3.6 - 1.0) / P.tau, P.mass * (4.8 + 1.0) / P.tau), rel=1e-14)


def test_free_agent_relaxes_exponentially(field):
    """A lone agent from rest: v(t) = v_d (1 − e^{−t/τ})."""
    sim = Simulation(field, P, positions=[[0.0, 0.0]], velocities=[[0.0, 0.0]], dt=1e-3)
    for k in range(1, 21):
        sim.step(100)
        t = sim.time
        expected = P.v_d * (1 - math.exp(-t / P.tau))
        assert math.isclose(sim.vx[0], expected, abs_tol=1e-3 * P.v_d), (t, sim.vx[0], expected)
        assert abs(sim.vy[0]) < 1e-12


def test_pair_force_is_antisymmetric(rng):
    """Newton's third law for social, body and friction forces (total momentum conserved)."""
    for _ in range(200):
        xi, xj = rng.uniform(-0.5, 0.5, 2), rng.uniform(-0.5, 0.5, 2)
        vi, vj = rng.normal(0, 2, 2), rng.normal(0, 2, 2)
        d = xi - xj
        r = float(np.hypot(*d))
        fij = pair_force(d[0], d[1], r, 0.46, vj[0] - vi[0], vj[1] - vi[1], P.A, P.B, P.k_n, P.kappa_t)
        fji = pair_force(-d[0], -d[1], r, 0.46, vi[0] - vj[0], vi[1] - vj[1], P.A, P.B, P.k_n, P.kappa_t)
        np.testing.assert_allclose(np.add(fij, fji), 0.0, atol=1e-9 * max(1.0, np.abs(fij).max()))


def test_two_agents_repel_symmetrically(field):
    """Mirror-placed agents at rest with no desire feel mirror forces that sum to zero."""
    sim = Simulation(field, P, positions=[[0.0, 0.2], [0.0, -0.2]], velocities=np.zeros((2, 2)), dt=1e-4)
    sim.set_desire(speed_factor=np.zeros(2))
    fx, fy = sim.fx[:2], sim.fy[:2]
    g = 0.46 - 0.4
    expected = P.A * math.exp(g / P.B) + P.k_n * g
    assert fy[0] == pytest.approx(expected, rel=1e-12)
    assert fy[1] == pytest.approx(-expected, rel=1e-12)
    assert fx[0] == pytest.approx(0.0, abs=1e-9) and fx[1] == pytest.approx(0.0, abs=1e-9)
    sim.step(2000)
    # They separate symmetrically; total momentum stays zero.
    assert sim.y[0] == pytest.approx(-sim.y[1], abs=1e-12)
    assert sim.vy[0] + sim.vy[1] == pytest.approx(0.0, abs=1e-12)
    assert sim.y[0] > 0.2


def test_contact_force_form_and_signs():
    """Body force pushes apart (k_n g n); friction is κ_t g (Δv_ji·t) t."""
    r, rij = 0.40, 0.46
    g = rij - r
    # j moves in +y (the tangent t = (0, 1) for n = (1, 0)) relative to i: friction drags i along +y.
    fx, fy = pair_force(r, 0.0, r, rij, 0.0, 0.5, P.A, P.B, P.k_n, P.kappa_t)
    assert fx == pytest.approx(P.A * math.exp(g / P.B) + P.k_n * g)
    assert fy == pytest.approx(P.kappa_t * g * 0.5)
    # No contact: no friction and no body force.
    fx, fy = pair_force(0.5, 0.0, 0.5, rij, 0.0, 0.5, P.A, P.B, P.k_n, P.kappa_t)
    assert fy == 0.0 and fx == pytest.approx(P.A * math.exp((rij - 0.5) / P.B))


def test_wall_friction_opposes_sliding():
    """Agent pressed into a wall while sliding along it: the engine's force is the desire (here
    pure braking), the wall's social and body push, and friction −κ_w g v_t against the sliding."""
    g = P.radius - 0.15
    for vt in (-3.0, -0.1, 0.2, 4.0):
        sim = Simulation(_corridor(), P, positions=[[0.0, 0.15]], velocities=[[vt, 0.0]], dt=1e-4,
                         integrator="velocity_verlet")
        sim.set_desire(speed_factor=np.zeros(1))
        friction = -P.wall_friction * g * vt
        assert friction * vt < 0
        assert sim.fx[0] == pytest.approx(-P.mass / P.tau * vt + friction, rel=1e-12)
        assert sim.fy[0] == pytest.approx(P.A * math.exp(g / P.B) + P.k_n * g, rel=1e-12)


def _corridor() -> Layout:
    wall = Segment(-50.0, 0.0, 50.0, 0.0)
    door = Door(Segment(1000.0, -1000.0, 1000.0, 1000.0), stage=0, role="exit", normal=(1.0, 0.0), name="exit")
    return Layout(name="wall", walls=(wall,), doors=(door,), spawn=Region(-10, 10, 0, 10))


@pytest.mark.parametrize("kappa_w", [P.kappa_t, 0.0])
def test_agent_pressed_into_wall_is_slowed_never_sped_up(kappa_w):
    params = P.replace(kappa_w=kappa_w)
    sim = Simulation(_corridor(), params, positions=[[0.0, 0.2]], velocities=[[3.0, 0.0]], dt=1e-4)
    # Desire straight into the wall (absolute heading −90°), pressing with 4 m v_d/τ = 3840 N,
    # beyond what the social force alone (≤ A = 2000 N at contact) holds off: a real contact.
    sim.set_desire(heading=np.array([-math.pi / 2]), speed_factor=np.array([4.0]), absolute=True)
    speeds = []
    for _ in range(50):
        sim.step(20)
        speeds.append(sim.vx[0])
    speeds = np.array(speeds)
    assert (np.diff(speeds) <= 1e-12).all(), "wall friction must never accelerate sliding"
    assert sim.y[0] > 0.0
    if kappa_w > 0:
        assert speeds[-1] < 0.01  # stopped by friction within 0.1 s
    else:
        assert speeds[-1] > 2.0  # only the desire's −v/τ damping acts along the wall


def test_crowd_cannot_push_an_agent_through_a_wall():
    """Walls hold beyond A e^{R/B} ≈ 35 kN, the most a wall at zero distance could push back.

    Ten rows pressing with 5 m v_d/τ each put ≈ 48 kN on the bottom row; the wall force keeps
    growing once a centre is pushed past the line, so the bottom row settles a few cm deep
    instead of being squeezed through (which would raise SimulationError).
    """
    rows, cols = 10, 8
    pos = np.array([[-2 + 0.5 * c, 0.25 + 0.45 * r] for r in range(rows) for c in range(cols)])
    n = len(pos)
    # 5 v_d squeezes pairs past the default overlap guard (one radius); this test is about walls
    sim = Simulation(_corridor(), P.replace(max_overlap=2 * P.radius), positions=pos,
                     velocities=np.zeros((n, 2)), dt=1e-4)
    sim.set_desire(heading=np.full(n, -math.pi / 2), speed_factor=np.full(n, 5.0), absolute=True)
    assert rows * 5 * P.mass * P.v_d / P.tau > P.A * math.exp(P.radius / P.B) + P.k_n * P.radius
    sim.step(30000)
    y = sim.y[: sim.n_active]
    assert y.min() > -0.1
    assert (y > -P.radius).all()


def test_replacing_walls_keeps_agents_on_their_side():
    """An agent pressed a little past a wall line (48 kN > the 35 kN a wall at zero distance gives)
    stays on its side when the walls are replaced (same walls, or a panel that slid along its
    line): the side memory carries over, so it is pushed back out, not through."""
    params = P.replace(max_speed=100.0)
    sim = Simulation(_corridor(), params, positions=[[0.0, 0.3]], velocities=[[0.0, 0.0]], dt=1e-4)
    sim.set_desire(heading=np.array([-math.pi / 2]), speed_factor=np.array([50.0]), absolute=True)
    sim.step(60000)  # it bounces; the desire's damping (rate 1/τ) settles it within a few seconds
    assert -P.radius < sim.y[0] < 0.0  # centre past the line, held by the growing wall force
    sim.set_walls(sim.walls.copy())
    sim.set_walls(np.array([[-50.0, 0.0, 60.0, 0.0]]))  # the wall grew along its own line
    sim.step(2000)
    assert -P.radius < sim.y[0] < 0.0
    sim.set_desire(speed_factor=np.zeros(1))  # release the pressure
    sim.step(5000)
    assert sim.y[0] > 0.0
