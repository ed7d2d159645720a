"""Measurements on hand-built configurations: blocking clusters, overlap, density."""

import numpy as np
import pytest

from evacgym.sfm import EXIT_WIDTH, SFMParams, Simulation, no_vestibule, one_door_vestibule, two_door_vestibule

R = SFMParams.paper().radius


def _sim(layout, pos):
    pos = np.asarray(pos, dtype=float)
    return Simulation(layout, positions=pos, velocities=np.zeros_like(pos), dt=1e-4)


def arch(x_door, y_lo, y_hi, n, depth=0.35):
    """``n`` agents on a half-ellipse in front of a door from jamb to jamb, each touching the next."""
    theta = np.linspace(0, np.pi, n)
    cy, half = (y_lo + y_hi) / 2, (y_hi - y_lo) / 2
    ys = cy - np.cos(theta) * (half + 0.15)
    xs = x_door - 0.05 - np.sin(theta) * depth
    return np.column_stack([xs, ys])


def test_arch_spanning_the_exit_is_a_blocking_cluster():
    lay = no_vestibule(4)
    lo, hi = 10 - EXIT_WIDTH / 2, 10 + EXIT_WIDTH / 2
    pos = arch(20.0, lo, hi, 10)
    d = np.hypot(*np.diff(pos, axis=0).T)
    assert (d < 2 * R).all()  # consecutive agents touch
    sim = _sim(lay, pos)
    site = lay.blocking_sites[0]
    size = sim.blocking(site)
    assert 2 <= size <= 10  # the ends' neighbours may touch the jamb walls too: a shorter chain
    # a gap breaks it: remove the middle agent
    broken = np.delete(pos, 5, axis=0)
    assert _sim(lay, broken).blocking(site) == 0
    # the minimal cluster: extra agents behind the arch do not change its size
    behind = np.vstack([pos, pos[2:8] - [0.6, 0.0]])
    assert _sim(lay, behind).blocking(site) == size


def test_vestibule_door_and_inside_sites():
    lay = one_door_vestibule(4, 6)
    w = 6 * 0.46
    site = next(s for s in lay.blocking_sites if s.kind == "vestibule_door")
    pos = arch(20.0, 10 - w / 2, 10 + w / 2, 13, depth=0.5)
    assert (np.hypot(*np.diff(pos, axis=0).T) < 2 * R).all()
    sim = _sim(lay, pos)
    assert 2 <= sim.blocking(site) <= 13
    assert _sim(lay, np.delete(pos, 6, axis=0)).blocking(site) == 0
    assert sim.blocking(lay.blocking_sites[0]) == 0  # nothing at the exit
    lay2 = two_door_vestibule(4, 8)
    inside = next(s for s in lay2.blocking_sites if s.name == "inside_upper")
    # a row of agents across the corridor just above the inner vestibule, panel end to exit wall
    x_exit = 20 + 4 * 0.46
    xs = np.linspace(20 + 0.1, x_exit - 0.1, 5)
    row = np.column_stack([xs, np.full(5, 10 + EXIT_WIDTH / 2 + 0.15)])
    assert (np.diff(xs) < 2 * R).all()
    s2 = Simulation(lay2, positions=row, velocities=np.zeros_like(row), dt=1e-4)
    s2.stage[:5] = 1  # they are in the vestibule
    assert s2.blocking(inside) == 5


def test_overlap_equals_hand_computation():
    lay = no_vestibule(4)
    pos = np.array([[5.0, 5.0], [5.4, 5.0], [5.0, 5.3], [10.0, 0.15], [15.0, 15.0]])
    sim = _sim(lay, pos)
    o = sim.overlaps()[np.argsort(sim.ids[: sim.n_active])]
    g01, g02 = 2 * R - 0.4, 2 * R - 0.3
    g12 = max(0.0, 2 * R - np.hypot(0.4, 0.3))
    np.testing.assert_allclose(o, [g01 + g02, g01 + g12, g02 + g12, R - 0.15, 0.0], atol=1e-12)


def test_inner_density_counts_agents_in_region():
    lay = one_door_vestibule(4, 6)
    inner = lay.regions["inner_vestibule"]
    pos = np.array([[20.5, 10.0], [21.0, 9.5], [21.2, 10.6], [20.5, 5.0], [10.0, 10.0]])
    sim = _sim(lay, pos)
    sim.stage[:] = [1, 1, 1, 1, 0]
    assert sim.density(inner) == pytest.approx(3 / inner.area)
