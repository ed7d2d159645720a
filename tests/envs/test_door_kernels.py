"""Door control in compiled code (issue 23 item 3): the leaf walls, door lines, misplaced-agent
check, in-place wall update, control interval and observation kernels give, bit for bit, what the
Python path (``VestibuleDoors.walls`` / ``door_lines``, ``Simulation.set_walls`` / ``set_door``,
``Simulation.step`` per chunk, ``Simulation.overlaps`` / ``density`` / ``blocking``) gives."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence

from evacgym.envs._doors import (approach, leaf_door_lines, leaf_walls, misplaced_agents,
                                 misplaced_count)
from evacgym.envs.door_control import DoorControlEnv
from evacgym.sfm import Simulation, make_layout
from evacgym.sfm.measure import sites_arrays

#: Openings that reach every branch: closed, a rounding error open (closed), partly, fully open.
OPENINGS = (0.0, 1e-9, 0.05, 0.37, 0.5, 0.999, 1.0)
LAYOUTS = (("one-door", {}), ("two-door", {}), ("free-vestibule", {"w2": 4.0}), ("building", {}))


class PythonPathEnv(DoorControlEnv):
    """The env as it stepped before the kernels: leaves moved in Python between chunks with
    ``set_walls`` and ``set_door``, the Simulation's own measurements."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._obs_boxes = None  # the Simulation's measurements

    def _apply(self, openings):
        sim = self._sim
        sim.set_walls(self.doors.walls(openings))
        current = sim.door_segments
        for k, seg in self.doors.door_lines(openings, reroute=self.reroute_closed):
            if not np.array_equal(current[k], np.asarray(seg)):
                sim.set_door(k, seg)
        self._openings = np.array(openings, dtype=np.float64)

    def _move_leaves(self):
        if np.array_equal(self._openings, self._targets):
            return
        new = approach(self._openings, self._targets, self._rate * self.panel_update)
        if len(misplaced_agents(self._sim, self.layout)):
            self._stalls += 1
            return
        self._apply(new)

    def step(self, action):
        self.begin_step(action)
        while (k := self.next_chunk()) > 0:
            self.advanced(self._sim.step(k, stop_at_evacuated=self.n_target))
        return self.end_step()


def _doors_of(family: str, design: dict):
    env = DoorControlEnv(family, n_agents=5, design=design or None)
    return env.doors


@pytest.mark.parametrize("family, design", LAYOUTS)
def test_leaf_walls_and_door_lines_equal_the_python_geometry(family, design):
    doors = _doors_of(family, design)
    t = doors.tables()
    rng = np.random.default_rng(0)
    cases = [np.full(doors.n, f) for f in OPENINGS]
    cases += [rng.choice(OPENINGS, doors.n) for _ in range(12)] + [rng.uniform(0, 1, doors.n) for _ in range(12)]
    for op in cases:
        op = np.asarray(op, dtype=np.float64)
        got = leaf_walls(op, t)
        assert got.shape == doors.walls(op).shape and np.array_equal(got, doors.walls(op)), op
        for reroute in (True, False):
            seg = np.zeros((len(doors.layout.doors), 4))
            want = seg.copy()
            for k, s in doors.door_lines(op, reroute=reroute):
                want[k] = s
            leaf_door_lines(op, t, reroute, seg)
            assert np.array_equal(seg, want), (op, reroute)


def test_misplaced_count_equals_misplaced_agents():
    layout = make_layout("one-door")
    sim = Simulation(layout, seed=1, n_agents=40)
    room, vest = layout.regions["room"], layout.regions["vestibule"]
    boxes = [np.array([r.xmin, r.xmax, r.ymin, r.ymax]) for r in (room, vest)]
    rng = np.random.default_rng(2)
    for _ in range(20):
        n = sim.n_active
        sim.x[:n] = rng.uniform(-1, 25, n)
        sim.y[:n] = rng.uniform(-1, 21, n)
        sim.stage[:n] = rng.integers(0, sim.n_stages + 1, n)
        want = len(misplaced_agents(sim, layout))
        assert misplaced_count(n, sim.x, sim.y, sim.stage, *boxes) == want
    assert want > 0


def _state(sim: Simulation) -> dict:
    g, a = sim._geometry, sim._agents
    return {"walls": g.walls, "group": g.wall_group, "side": a.wall_side, "ws": g.wall_start, "wi": g.wall_idx,
            "gs": g.grid_wall_start, "gi": g.grid_wall_idx, "door_seg": g.door_seg, "door_geo": g.door_geo,
            "fx": sim.fx, "fy": sim.fy, "x": sim.x, "vx": sim.vx}


@pytest.mark.parametrize("family", ["one-door", "two-door"])
def test_slide_walls_gives_the_forces_of_set_walls_then_set_door(family):
    env = DoorControlEnv(family, n_agents=80)
    doors = env.doors
    a = Simulation(env.layout, seed=4, n_agents=80)
    b = Simulation(env.layout, seed=4, n_agents=80)
    a.step(1500)
    b.step(1500)
    for op in (np.full(doors.n, 0.8), np.full(doors.n, 0.79), np.full(doors.n, 0.3), np.zeros(doors.n),
               np.full(doors.n, 0.2), np.ones(doors.n)):
        a.set_walls(doors.walls(op))
        current = a.door_segments
        for k, seg in doors.door_lines(op):
            if not np.array_equal(current[k], np.asarray(seg)):
                a.set_door(k, seg)
        new_doors = b.door_segments
        leaf_door_lines(op, doors.tables(), True, new_doors)
        b.slide_walls(leaf_walls(op, doors.tables()), new_doors)
        sa, sb = _state(a), _state(b)
        for key in sa:
            assert sa[key].shape == sb[key].shape and np.array_equal(sa[key], sb[key]), (op, key)
        a.step(200)
        b.step(200)
        assert np.array_equal(a.x, b.x) and np.array_equal(a.vy, b.vy)


@pytest.mark.parametrize("family, kw", [
    ("one-door", dict(initial_opening=0.2)),
    ("two-door", dict(initial_opening=[0.0, 0.6], reroute_closed=False)),
    ("one-door", dict(action_type="discrete", panel_speed=2.0)),
    ("building", dict(initial_opening=0.4)),  # routing="field": the field rebuilt on every leaf move
])
def test_compiled_interval_equals_the_python_path(family, kw):
    new, old = DoorControlEnv(family, n_agents=80, **kw), PythonPathEnv(family, n_agents=80, **kw)
    o1, i1 = new.reset(seed=7)
    o2, i2 = old.reset(seed=7)
    assert np.array_equal(o1, o2) and data_equivalence(i1, i2, exact=True)
    rng = np.random.default_rng(3)
    moved = 0
    for _ in range(16):
        a = new.action_space.sample() if new.action_type == "discrete" else \
            rng.uniform(-1, 1, new.action_space.shape).astype(np.float32)
        r1, r2 = new.step(a), old.step(a)
        assert np.array_equal(r1[0], r2[0]) and r1[1:4] == r2[1:4]
        assert data_equivalence(r1[4], r2[4], exact=True)
        for key, v in _state(new.simulation).items():
            assert np.array_equal(v, _state(old.simulation)[key]), key
        if new.simulation.routing == "field":
            assert np.array_equal(new.simulation.floor_field.time, old.simulation.floor_field.time)
            assert np.array_equal(new.simulation._geometry.field_ex, old.simulation._geometry.field_ex)
        moved += int(r1[4]["openings"] != r1[4]["targets"] or r1[4]["openings"] != i1["openings"])
        i1 = r1[4]
        if r1[2] or r1[3]:
            break
    assert moved >= 3  # the leaves moved during the run


def test_compiled_interval_counts_stalls_as_the_python_path():
    envs = [DoorControlEnv(n_agents=10, dt=5e-4, time_limit=10.0), PythonPathEnv(n_agents=10, dt=5e-4, time_limit=10.0)]
    out = []
    for env in envs:
        env.reset(seed=0)
        sim = env.simulation
        slot = int(np.nonzero(sim.ids[: sim.n_active] == 0)[0][0])
        sim.x[slot], sim.y[slot], sim.vx[slot], sim.vy[slot] = 20.01, 2.0, 0.0, 0.0  # past the inner wall
        out.append(env.step(np.array([-1.0])))
    assert out[0][4]["panel_stalls"] > 0
    assert np.array_equal(out[0][0], out[1][0]) and data_equivalence(out[0][4], out[1][4], exact=True)


def test_observe_equals_the_simulation_measurements():
    env = DoorControlEnv("two-door", n_agents=120)
    env.reset(seed=5)
    for _ in range(6):
        env.step(np.array([0.0, 1.0], dtype=np.float32))
    sim = env.simulation
    regions = (env._inner, *env._fronts)
    boxes = np.array([[r.xmin, r.xmax, r.ymin, r.ymax] for r in regions])
    ov, counts, blocks = sim.measure_boxes(boxes, sites_arrays(env._sites), band=1.5)
    assert np.array_equal(ov, sim.overlaps()[sim.inside_mask()]) and ov.max() > 0
    assert [c / r.area for c, r in zip(counts, regions)] == [sim.density(r) for r in regions]
    assert blocks.tolist() == [sim.blocking(site) for site in env._sites]
    assert counts.sum() > 0


def test_no_agent_crosses_a_closing_leaf():
    """A crowd presses on the door; the door is shut on it by the compiled interval: whoever was in
    the room when it shut stays in the room, no centre past the inner wall."""
    env = DoorControlEnv(n_agents=120, dt=5e-4, time_limit=8.0)
    env.reset(seed=2)
    stage0 = None
    while True:
        close = env.simulation.time >= 2.0
        _, _, term, trunc, info = env.step(np.array([-1.0 if close else 1.0], dtype=np.float32))
        a = env.simulation.active()
        if stage0 is None and info["openings"][0] == 0.0:
            stage0 = set(a["id"][a["stage"] == 0].tolist())
        if stage0 is not None:
            assert stage0 <= set(a["id"][a["stage"] == 0].tolist())
            assert (a["x"][a["stage"] == 0] < 20.0).all()
        if term or trunc:
            break
    assert stage0 is not None and len(stage0) > 0
