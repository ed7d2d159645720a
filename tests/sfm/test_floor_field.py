"""The floor field (fast marching) and ``routing="field"``: distances against geometry, walls
impassable, and plans the stage rule cannot route (an L-shaped room, a corridor with a U-turn, two
rooms sharing a corridor) evacuate completely, with no agent stuck at a wall corner."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evacgym.sfm import Door, Layout, Region, Segment, SFMParams, Simulation, simulate
from evacgym.sfm.floor_field import build_floor_field

UP, LEFT = (0.0, 1.0), (-1.0, 0.0)


def _poly(*pts: tuple[float, float]) -> list[Segment]:
    return [Segment(*pts[k], *pts[k + 1]) for k in range(len(pts) - 1)]


def test_open_room_distance_is_the_euclidean_distance_to_the_exit():
    walls = np.array([[0, 0, 20, 0], [0, 0, 0, 20], [0, 20, 20, 20], [20, 0, 20, 9], [20, 11, 20, 20]], float)
    ff = build_floor_field(walls=walls, targets=np.array([[20, 9, 20, 11]], float), bounds=(-1, 21, -1, 21),
                           spacing=0.05)
    for x, y in [(2.0, 2.0), (10.0, 10.0), (5.0, 15.0), (17.0, 10.0)]:
        yy = min(max(y, 9.0), 11.0)
        exact = math.hypot(20.0 - x, y - yy)
        assert ff.distance(x, y) == pytest.approx(exact, rel=0.015)
        ex, ey = ff.direction(x, y)
        assert math.hypot(ex, ey) == pytest.approx(1.0)
        assert ex * (20.0 - x) + ey * (yy - y) > 0.99 * exact  # straight at the exit


def test_walls_are_impassable_and_the_front_goes_round_them():
    """A wall across the room with a gap at its top: behind it, the distance is the way through the gap."""
    walls = np.array([[0, 0, 20, 0], [0, 0, 0, 20], [0, 20, 20, 20], [20, 0, 20, 9], [20, 11, 20, 20],
                      [10, 0, 10, 17]], float)
    ff = build_floor_field(walls=walls, targets=np.array([[20, 9, 20, 11]], float), bounds=(-1, 21, -1, 21),
                           spacing=0.05, wall_speed=1.0)
    x, y = 5.0, 5.0
    corner = (10.0, 17.0)
    geodesic = math.hypot(corner[0] - x, corner[1] - y) + math.hypot(20.0 - corner[0], 11.0 - corner[1])
    assert ff.distance(x, y) == pytest.approx(geodesic, rel=0.03)
    assert ff.distance(x, y) > 1.3 * math.hypot(20.0 - x, 9.0 - y)  # not through the wall
    ex, ey = ff.direction(x, y)
    assert ey > 0.8  # up towards the gap, not at the wall
    assert math.isinf(ff.distance(10.0, 5.0))  # in the wall


def _run(layout: Layout, n: int, positions=None, **kw):
    sim_kw = {} if positions is None else {"positions": positions}
    return simulate(layout, seed=3, n_agents=n, evac_fraction=1.0, time_limit=120.0, routing="field", **kw, **sim_kw)


def l_room() -> Layout:
    """An L: a 10 × 4 m leg along y = 0..4 and a 4 m wide leg up to the exit at y = 14."""
    walls = _poly((0, 0), (10, 0), (10, 14), (9, 14)) + _poly((7, 14), (6, 14), (6, 4), (0, 4), (0, 0))
    exit_ = Door(Segment(7, 14, 9, 14), stage=0, role="exit", normal=UP, name="exit")
    return Layout(name="l-room", walls=tuple(walls), doors=(exit_,), spawn=Region(0.0, 5.5, 0.0, 4.0))


def u_corridor() -> Layout:
    """A 2.5 m corridor that runs right, turns up and comes back left to an exit above the start."""
    walls = (_poly((0, 0), (12, 0), (12, 6), (0, 6)) + _poly((0, 0), (0, 2.5), (9.5, 2.5), (9.5, 3.5), (1, 3.5))
             + [Segment(0, 6, 0, 5.0), Segment(0, 3.5, 1, 3.5)])
    exit_ = Door(Segment(0, 3.5, 0, 5.0), stage=0, role="exit", normal=LEFT, name="exit")
    return Layout(name="u-corridor", walls=tuple(walls), doors=(exit_,), spawn=Region(0.5, 6.0, 0.0, 2.5))


def two_rooms() -> tuple[Layout, np.ndarray]:
    """Two 6 × 6 m rooms whose doors open into one corridor (y = 6..9) that leads left to the exit."""
    walls = (_poly((0, 0), (6, 0), (6, 6)) + [Segment(0, 0, 0, 6), Segment(0, 6, 2, 6), Segment(3.5, 6, 6, 6)]
             + _poly((10, 6), (10, 0), (16, 0), (16, 6)) + [Segment(6, 6, 12, 6), Segment(13.5, 6, 16, 6)]
             + _poly((0, 9), (16, 9), (16, 6)) + [Segment(0, 6, 0, 7), Segment(0, 8.5, 0, 9)])
    walls = [w for w in walls if not (w.y0 == w.y1 == 6 and w.x0 == 6 and w.x1 == 12)] + [Segment(6, 6, 10, 6),
                                                                                         Segment(10, 6, 12, 6)]
    exit_ = Door(Segment(0, 7, 0, 8.5), stage=0, role="exit", normal=LEFT, name="exit")
    lay = Layout(name="two-rooms", walls=tuple(walls), doors=(exit_,), spawn=Region(0.0, 6.0, 0.0, 6.0))
    rng = np.random.default_rng(0)
    pos = np.array([(x, y) for x in np.arange(1.0, 5.6, 0.9) for y in np.arange(1.0, 5.6, 0.9)]
                   + [(x, y) for x in np.arange(11.0, 15.6, 0.9) for y in np.arange(1.0, 5.6, 0.9)])
    return lay, pos + rng.uniform(-0.1, 0.1, pos.shape)


@pytest.mark.parametrize("make", [l_room, u_corridor], ids=["l-room", "u-corridor"])
def test_plans_evacuate_completely_with_the_floor_field(make):
    lay = make()
    r = _run(lay, 30)
    assert r.finished and r.evacuated == 30, (lay.name, r.evacuated)


def test_two_rooms_sharing_a_corridor_evacuate_completely():
    lay, pos = two_rooms()
    r = _run(lay, len(pos), positions=pos)
    assert r.finished and r.evacuated == len(pos)


def test_the_stage_rule_leaves_agents_stuck_where_the_field_does_not():
    """Why the field exists: in the U-corridor "head for the nearest point of the exit" walks into the
    corridor's inner wall and stays there."""
    r = simulate(u_corridor(), seed=3, n_agents=30, evac_fraction=1.0, time_limit=60.0)
    assert r.evacuated < 30


def test_field_routing_follows_moved_walls():
    lay = l_room()
    sim = Simulation(lay, SFMParams.paper(), seed=0, n_agents=5, routing="field")
    before = sim.floor_field.distance(2.0, 2.0)
    w = lay.wall_array()
    sim.set_walls(np.vstack([w, [[5.8, 1.0, 5.8, 4.0]]]))  # a wall across the leg, a 1 m gap at its foot
    assert sim.floor_field.distance(2.0, 2.0) > before + 1.0


def _march_heapq(T, state, speed, h):
    """The textbook fast marching (Sethian 1996) with Python's ``heapq`` and stale entries: the
    oracle of the compiled decrease-key heap (the same upwind update, so the same bits)."""
    import heapq

    from evacgym.sfm.floor_field import _KNOWN, _TRIAL, _solve

    nx, ny = T.shape
    heap: list[tuple[float, int, int]] = []

    def relax(i: int, j: int) -> None:
        for a, b in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
            if 0 <= a < nx and 0 <= b < ny and state[a, b] != _KNOWN and speed[a, b] > 0.0:
                t = _solve(T, state, speed, a, b, h)
                if t < T[a, b]:
                    T[a, b] = t
                    state[a, b] = _TRIAL
                    heapq.heappush(heap, (t, a, b))

    for i, j in zip(*np.nonzero(state == _KNOWN)):
        relax(int(i), int(j))
    while heap:
        t, i, j = heapq.heappop(heap)
        if state[i, j] == _KNOWN or t > T[i, j]:
            continue
        state[i, j] = _KNOWN
        relax(i, j)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fast_marching_equals_the_heapq_reference_bit_for_bit(seed):
    """Random walls (some crossing, some ends touching), slow bands and three exits: every cell's
    time is the reference's, and every finite non-seed cell solves its upwind equation."""
    from evacgym.sfm.floor_field import _KNOWN, _march, _rasterise, _seed_targets, _solve

    rng = np.random.default_rng(seed)
    nx, ny, h = 70, 50, 0.1
    walls = np.column_stack([rng.uniform(0, 7, 12), rng.uniform(0, 5, 12), rng.uniform(0, 7, 12),
                             rng.uniform(0, 5, 12)])
    targets = np.array([[0.0, 0.5, 0.0, 1.5], [7.0, 4.0, 7.0, 4.6], [3.0, 0.0, 3.8, 0.0]])
    speed = np.ones((nx, ny))
    _rasterise(speed, 0.0, 0.0, h, walls, h, 0.25, 0.2)
    out = []
    for march in (_march, _march_heapq):
        T = np.full((nx, ny), math.inf)
        state = np.zeros((nx, ny), dtype=np.int8)
        _seed_targets(T, state, speed, 0.0, 0.0, h, targets, 1.5 * h)
        seeds = state == _KNOWN
        march(T, state, speed, h)
        out.append(T)
    assert np.isfinite(out[0]).sum() > 0.5 * nx * ny
    np.testing.assert_array_equal(out[0], out[1])
    T = out[0]
    for i, j in zip(*np.nonzero(np.isfinite(T) & ~seeds)):
        assert T[i, j] == pytest.approx(_solve(T, np.full_like(state, _KNOWN), speed, i, j, h), rel=1e-12)
