"""The split integrator against a numpy implementation of SPEC §3 forces and the splitting."""

import math

import numpy as np
import pytest
from scipy.linalg import expm

from evacgym.sfm import SFMParams, Simulation, one_door_vestibule

from conftest import open_field

P = SFMParams.paper()


def _closest(p, seg):
    a, b = seg[:2], seg[2:]
    t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0, 1)
    return a + t * (b - a)


def _direction(layout, xi, R):
    segs, _, stg, _ = layout.door_arrays()
    best, e = np.inf, None
    for k in range(len(segs)):
        if stg[k] != 0:
            continue
        a, b = segs[k, :2], segs[k, 2:]
        L = np.linalg.norm(b - a)
        u = (b - a) / L
        q = a + np.clip(np.dot(xi - a, u), R, L - R) * u
        d = np.linalg.norm(q - xi)
        if d < best:
            best, e = d, (q - xi) / d
    return e


def conservative(layout, x, p):
    """Social + body forces (no friction, no desire); contacts (i<j order) and wall matrices."""
    n, R = len(x), p.radius
    f = np.zeros((n, 2))
    contacts = []
    W = np.zeros((n, 2, 2))
    for i in range(n):
        for j in range(n):
            if j == i:
                continue
            d = x[i] - x[j]
            r = np.linalg.norm(d)
            if r - 2 * R >= p.social_cutoff:
                continue
            nij = d / r
            g = 2 * R - r
            f[i] += p.A * np.exp(g / p.B) * nij + (p.k_n * g * nij if g > 0 else 0)
            if g > 0 and j > i:
                contacts.append((i, j, p.kappa_t * g, np.array([-nij[1], nij[0]])))
        for w in layout.wall_array():
            d = x[i] - _closest(x[i], w)
            r = np.linalg.norm(d)
            if r - R >= p.social_cutoff:
                continue
            nw = d / r
            g = R - r
            f[i] += p.A * np.exp(g / p.B) * nw + (p.k_n * g * nw if g > 0 else 0)
            if g > 0:
                t = np.array([-nw[1], nw[0]])
                W[i] += p.wall_friction * g * np.outer(t, t)
    return f, contacts, W


def dissipate(layout, x, v, p, s, forward):
    _, contacts, W = conservative(layout, x, p)
    v = v.copy()
    e_des = math.exp(-s / p.tau)
    u = np.array([p.v_d * _direction(layout, xi, p.radius) for xi in x])
    props = [expm(-W[i] * s / p.mass) for i in range(len(x))]

    def pairs(order):
        for i, j, c, t in order:
            du = 0.5 * np.dot(v[j] - v[i], t) * (1 - math.exp(-2 * c * s / p.mass))
            v[i] += du * t
            v[j] -= du * t

    if forward:
        pairs(contacts)
        for i in range(len(x)):
            v[i] = u[i] + (props[i] @ v[i] - u[i]) * e_des
    else:
        for i in range(len(x)):
            v[i] = props[i] @ (u[i] + (v[i] - u[i]) * e_des)
        pairs(contacts[::-1])
    return v


def test_one_split_step_matches_numpy(rng):
    layout = one_door_vestibule(4, 6)
    x = np.array([18.8, 7.0]) + rng.normal(0, 0.7, (40, 2))
    x[:, 0] = np.minimum(x[:, 0], 19.85)
    v = rng.normal(0, 1.5, (40, 2))
    dt = 2e-3
    # an artificial, heavily overlapping state: the overlap guard is widened to two radii
    p = P.replace(max_overlap=2 * P.radius)
    # far_every=1: this checks one whole split step (multiple time stepping has tests of its own)
    sim = Simulation(layout, p, positions=x, velocities=v, dt=dt, integrator="split", far_every=1)
    f0, contacts, W = conservative(layout, x, P)
    assert len(contacts) > 10 and (W[:, 0, 0] + W[:, 1, 1] > 0).sum() > 0  # contacts with agents and walls
    np.testing.assert_allclose(np.column_stack([sim.fx[:40], sim.fy[:40]]), f0, rtol=1e-9, atol=1e-6)
    v1 = dissipate(layout, x, v, P, dt / 2, True)
    vh = v1 + 0.5 * dt * f0 / P.mass
    x1 = x + dt * vh
    f1, _, _ = conservative(layout, x1, P)
    v2 = vh + 0.5 * dt * f1 / P.mass
    v3 = dissipate(layout, x1, v2, P, dt / 2, False)
    sim.step(1)
    order = np.argsort(sim.ids[: sim.n_active])
    np.testing.assert_allclose(np.column_stack([sim.x, sim.y])[order], x1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.column_stack([sim.vx, sim.vy])[order], v3, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("dt", [1e-3, 1e-2])
def test_free_agent_relaxes_exactly_with_split(dt):
    """The desire relaxation is integrated exactly: v(t) = v_d (1 − e^{−t/τ}) at any step."""
    sim = Simulation(open_field(), P, positions=[[0.0, 0.0]], velocities=[[0.0, 0.0]], dt=dt, integrator="split")
    for _ in range(10):
        sim.step(int(round(0.1 / dt)))
        expected = P.v_d * (1 - math.exp(-sim.time / P.tau))
        assert sim.vx[0] == pytest.approx(expected, rel=1e-12, abs=1e-12)
        assert abs(sim.vy[0]) < 1e-12


def test_split_friction_never_unstable_and_conserves_momentum():
    """Two overlapping agents sliding past each other at a step 20x the explicit friction limit:
    the sliding is damped within a few steps and total momentum is conserved."""
    pos = np.array([[0.0, 0.0], [0.0, 0.40]])
    vel = np.array([[3.0, 0.0], [-3.0, 0.0]])
    sim = Simulation(open_field(), P, positions=pos, velocities=vel, dt=5e-3, integrator="split")
    sim.set_desire(speed_factor=np.zeros(2))
    rel = [abs(sim.vx[1] - sim.vx[0])]
    for _ in range(5):
        sim.step(1)
        order = np.argsort(sim.ids[:2])
        vx = sim.vx[:2][order]
        rel.append(abs(vx[1] - vx[0]))
        # desire off: the only forces are pairwise, so momentum is conserved to rounding
        assert abs(sim.vx[0] + sim.vx[1]) < 1e-9 and abs(sim.vy[0] + sim.vy[1]) < 1e-9
    assert np.isfinite(rel).all() and rel[-1] < 0.05 * rel[0]
