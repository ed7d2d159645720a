"""The numba kernel against a plain numpy O(N²) evaluation of SPEC §3, written here."""

import numpy as np
import pytest

from evacgym.sfm import SFMParams, Simulation, one_door_vestibule, two_door_vestibule, no_vestibule

P = SFMParams.paper()


def closest(p, seg):
    a, b = seg[:2], seg[2:]
    t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0, 1)
    return a + t * (b - a)


def reference_forces(layout, x, v, params, stage):
    """Forces of SPEC §3 on every agent, by brute force (no cutoff tricks beyond the cutoff)."""
    n = len(x)
    R = params.radius
    f = np.zeros((n, 2))
    segs, nrm, stg, _ = layout.door_arrays()
    for i in range(n):
        # desire: nearest door point of the agent's stage, clamped R inside the jambs
        best, e = np.inf, None
        for k in range(len(segs)):
            if stg[k] != stage[i]:
                continue
            a, b = segs[k, :2], segs[k, 2:]
            L = np.linalg.norm(b - a)
            u = (b - a) / L
            t = np.clip(np.dot(x[i] - a, u), R, L - R)
            q = a + t * u
            dist = np.linalg.norm(q - x[i])
            if dist < best:
                best, e = dist, (q - x[i]) / dist
        f[i] += params.mass * (params.v_d * e - v[i]) / params.tau
        for j in range(n):
            if j == i:
                continue
            d = x[i] - x[j]
            r = np.linalg.norm(d)
            if r - 2 * R >= params.social_cutoff:
                continue
            nij = d / r
            tij = np.array([-nij[1], nij[0]])
            f[i] += params.A * np.exp((2 * R - r) / params.B) * nij
            g = 2 * R - r
            if g > 0:
                f[i] += params.kappa_t * g * np.dot(v[j] - v[i], tij) * tij + params.k_n * g * nij
        for w in layout.wall_array():
            q = closest(x[i], w)
            d = x[i] - q
            r = np.linalg.norm(d)
            if r - R >= params.social_cutoff:
                continue
            nw = d / r
            tw = np.array([-nw[1], nw[0]])
            f[i] += params.A * np.exp((R - r) / params.B) * nw
            g = R - r
            if g > 0:
                f[i] += params.k_n * g * nw - params.wall_friction * g * np.dot(v[i], tw) * tw
    return f


def crowded_state(rng, n, centre, spread):
    """Random positions around ``centre`` with many contacts (some overlapping walls)."""
    x = centre + rng.normal(0, spread, (n, 2))
    v = rng.normal(0, 1.5, (n, 2))
    return x, v


@pytest.mark.parametrize("builder", [no_vestibule, one_door_vestibule, two_door_vestibule])
def test_forces_match_numpy_reference(builder, rng):
    layout = builder()
    for trial in range(3):
        x, v = crowded_state(rng, 60, np.array([19.0, 10.0]), 0.8)
        x[:, 0] = np.minimum(x[:, 0], 19.9)  # all in the room, some touching the inner wall
        x[:, 1] = np.clip(x[:, 1], 0.1, 19.9)
        sim = Simulation(layout, P, positions=x, velocities=v, dt=1e-4, integrator="velocity_verlet")
        ref = reference_forces(layout, x, v, P, np.zeros(len(x), dtype=int))
        got = np.column_stack([sim.fx[: sim.n_active], sim.fy[: sim.n_active]])
        assert np.abs(got).max() > 1e3  # the configuration really has contacts
        np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-6)


def test_one_step_matches_numpy_velocity_verlet(rng):
    layout = one_door_vestibule(4, 6)
    x, v = crowded_state(rng, 50, np.array([18.5, 10.0]), 0.7)
    x[:, 0] = np.minimum(x[:, 0], 19.9)
    dt = 1e-4
    # an artificial, heavily overlapping state: the overlap guard is widened to two radii
    sim = Simulation(layout, P.replace(max_overlap=2 * P.radius), positions=x, velocities=v, dt=dt,
                     integrator="velocity_verlet")
    stage = np.zeros(len(x), dtype=int)
    f0 = reference_forces(layout, x, v, P, stage)
    vh = v + 0.5 * dt * f0 / P.mass
    x1 = x + dt * vh
    f1 = reference_forces(layout, x1, vh, P, stage)
    v1 = vh + 0.5 * dt * f1 / P.mass
    sim.step(1)
    order = np.argsort(sim.ids[: sim.n_active])
    np.testing.assert_allclose(np.column_stack([sim.x, sim.y])[order], x1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.column_stack([sim.vx, sim.vy])[order], v1, rtol=1e-9, atol=1e-9)
