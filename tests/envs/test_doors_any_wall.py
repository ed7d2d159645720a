"""Sliding doors on any straight wall line (evacgym.envs._doors) and DoorControl on the ``building``
floor plan, whose three room doors slide."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from evacgym.envs._doors import VestibuleDoors
from evacgym.envs.door_control import DoorControlEnv
from evacgym.sfm.families import get_family
from evacgym.sfm.plan_file import PlanError, plan_from_dict

pytest.importorskip("shapely")


def _horizontal_plan(width: float, at: float, sliding: str | None = "from_lo") -> dict:
    """A 10 m x 10 m room split by a horizontal wall at y = 6 with one inner door (sliding when
    ``sliding``), an exit in the north wall, agents south of the partition."""
    door = {"name": "gate", "wall": "partition", "at": at, "width": width, "normal": [0, 1]}
    if sliding is not None:
        door["sliding"] = sliding
    return {"name": "hz", "walls": [{"name": "shell", "polygon": [[0, 0], [10, 0], [10, 10], [0, 10], [0, 0]]},
                                    {"name": "partition", "polyline": [[0, 6], [10, 6]]}],
            "exits": [{"name": "out", "segment": [[4, 10], [6, 10]]}], "doors": [door],
            "spawn": [{"name": "south", "rect": [0.5, 0.5, 9.5, 5.5], "n": 10}]}


def _oblique_plan(width: float, sliding: str | None = "centre") -> dict:
    """A room whose east wall runs from (10, 0) to (16, 8) (10 m long, 53° to the x axis) with the
    exit centred on it, ``width`` m wide (sliding when ``sliding``)."""
    ex = {"name": "slant", "wall": "shell", "at": 15.0, "width": width}
    if sliding is not None:
        ex["sliding"] = sliding
    return {"name": "ob", "walls": [{"name": "shell", "polygon": [[0, 0], [10, 0], [16, 8], [0, 8], [0, 0]]}],
            "exits": [ex], "spawn": [{"name": "room", "rect": [0.5, 0.5, 8.0, 7.5], "n": 10}]}


def _doors_of(fam):
    lay = fam.build()
    return lay, VestibuleDoors(lay, names=fam.sliding_doors, modes=fam.sliding_modes,
                               openings=fam.sliding_openings(lay))


# ----------------------------------------------------------------------------------- geometry
@pytest.mark.parametrize("f", [0.25, 0.6])
def test_horizontal_door_from_lo_has_the_jambs_of_the_static_door_of_that_width(f):
    fam = plan_from_dict(_horizontal_plan(2.0, 5.0), check_corners=False)
    lay, doors = _doors_of(fam)
    assert doors.names == ("gate",) and doors.indices == (None,)  # an opening in a wall, no door line
    walls = doors.walls([f])
    # the leaf comes out of the wall at the low jamb (x = 4): the open part is [6 - 2f, 6]
    static = plan_from_dict(_horizontal_plan(2.0 * f, 6.0 - f, sliding=None), check_corners=False).build()
    assert walls.shape == static.wall_array().shape
    assert np.allclose(walls, static.wall_array(), atol=1e-12)
    on_line = walls[(walls[:, 1] == 6.0) & (walls[:, 3] == 6.0)]
    assert sorted(map(tuple, on_line)) == pytest.approx(sorted([(0.0, 6.0, 6.0 - 2 * f, 6.0), (6.0, 6.0, 10.0, 6.0)]))
    assert np.array_equal(doors.walls([1.0]), lay.wall_array())  # full opening: the layout's own array


def test_horizontal_door_closed_is_one_wall_and_from_hi_opens_at_the_low_jamb():
    fam = plan_from_dict(_horizontal_plan(2.0, 5.0, sliding="from_hi"), check_corners=False)
    lay, doors = _doors_of(fam)
    closed = doors.walls([0.0])
    on_line = closed[(closed[:, 1] == 6.0) & (closed[:, 3] == 6.0)]
    assert [tuple(r) for r in on_line] == [(0.0, 6.0, 10.0, 6.0)]  # the leaf joins both pieces
    assert doors.open_span(0, 0.5) == pytest.approx((4.0, 5.0))  # leaf from x = 6: open next to x = 4
    assert doors.leaves([0.5]) == [pytest.approx((5.0, 6.0, 6.0, 6.0))]


@pytest.mark.parametrize("f", [0.3, 0.75])
def test_oblique_exit_centre_leaves_match_the_static_exit_of_that_width(f):
    lay, doors = _doors_of(plan_from_dict(_oblique_plan(2.0), check_corners=False))
    assert doors.indices == (0,) and doors.leaf_counts == (2,)
    static = plan_from_dict(_oblique_plan(2.0 * f, sliding=None), check_corners=False).build()
    walls = doors.walls([f])
    assert walls.shape == static.wall_array().shape
    assert np.allclose(walls, static.wall_array(), atol=1e-12)
    (k, seg), = doors.door_lines([f])
    assert k == 0 and np.allclose(seg, static.doors[0].segment.as_array(), atol=1e-12)
    # the leaves run along the slanted wall: every leaf end lies on the line through (10, 0), (16, 8)
    for x0, y0, x1, y1 in doors.leaves([f]):
        for x, y in ((x0, y0), (x1, y1)):
            assert (x - 10.0) * 8.0 - y * 6.0 == pytest.approx(0.0, abs=1e-9)
    assert np.array_equal(doors.walls([1.0]), lay.wall_array())


def test_oblique_exit_closed_line_is_tiny_at_the_centre():
    lay, doors = _doors_of(plan_from_dict(_oblique_plan(2.0), check_corners=False))
    (k, (x0, y0, x1, y1)), = doors.door_lines([0.0])
    assert np.hypot(x1 - x0, y1 - y0) == pytest.approx(1e-6, rel=1e-6)
    assert ((x0 + x1) / 2, (y0 + y1) / 2) == pytest.approx(lay.doors[0].centre)
    on_slant = [r for r in doors.walls([0.0]) if r[0] >= 10.0 - 1e-9 and r[2] >= 10.0 - 1e-9 and r[1] != r[3]]
    assert len(on_slant) == 1 and on_slant[0] == pytest.approx((10.0, 0.0, 16.0, 8.0))  # one wall again


def test_doors_on_different_walls_move_independently():
    plan = _horizontal_plan(2.0, 5.0)
    plan["exits"][0]["sliding"] = "centre"
    fam = plan_from_dict(plan, check_corners=False)
    assert fam.sliding_doors == ("out", "gate") and dict(fam.sliding_modes) == {"out": "centre", "gate": "from_lo"}
    lay, doors = _doors_of(fam)
    assert doors.names == ("out", "gate") and doors.leaf_counts == (2, 1)
    only_gate = doors.walls([1.0, 0.0])
    assert any(tuple(r) == (0.0, 6.0, 10.0, 6.0) for r in only_gate)  # the partition closed
    assert all(tuple(r) in {tuple(w) for w in lay.wall_array()} or r[1] == 6.0 for r in only_gate)  # the rest kept


def test_plan_sliding_errors_are_one_line():
    with pytest.raises(PlanError, match=r"doors\[0\] 'gate': sliding must be one of \['centre', 'from_lo', 'from_hi'\]"):
        plan_from_dict(_horizontal_plan(2.0, 5.0, sliding="inner"), check_corners=False)
    plan = _horizontal_plan(2.0, 5.0)
    del plan["doors"][0]["normal"]
    with pytest.raises(PlanError, match="a sliding inner door needs its 'normal'") as exc:
        plan_from_dict(plan, check_corners=False)
    assert "\n" not in str(exc.value)


# -------------------------------------------------------------------------------- the building
def test_building_family_lists_its_room_doors_as_sliding():
    fam = get_family("building")
    assert fam.sliding_doors == ("door_a", "door_b", "door_c")
    assert dict(fam.sliding_modes) == {n: "centre" for n in fam.sliding_doors}


def test_building_door_control_open_and_with_a_room_door_closed():
    env = DoorControlEnv(layout="building", n_agents=30, dt=1e-3, time_limit=30.0)
    assert env.action_space.shape == (3,) and env.simulation is None
    assert env.family.routing == "field"
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    obs, _, _, _, info = env.step(np.ones(3, dtype=np.float32))
    assert np.array_equal(env.simulation.walls, env.layout.wall_array())  # all open: the static plan
    # room B's door (x 14.1 .. 15.9 on the corridor wall y = 10) closed from the start
    obs, info = env.reset(seed=1, options={"openings": [1.0, 0.0, 1.0]})
    sim = env.simulation
    a = sim.active()
    in_b = a["id"][(a["x"] > 10.0) & (a["x"] < 20.0) & (a["y"] < 10.0)]
    others = np.setdiff1d(a["id"], in_b)
    assert len(in_b) and len(others)
    closed_row = [tuple(r) for r in sim.walls if r[1] == 10.0 and r[3] == 10.0 and r[0] < 15.0 < r[2]]
    assert closed_row == [(5.9, 10.0, 24.1, 10.0)]  # room B's leaves join the corridor wall pieces
    action = np.array([1.0, -1.0, 1.0], dtype=np.float32)
    for _ in range(16):  # 8 s
        obs, _, term, trunc, info = env.step(action)
        a = sim.active()
        b_now = np.isin(a["id"], in_b)
        assert (a["y"][b_now] < 10.0).all()  # nobody of room B is past its closed door
        if term or trunc:
            break
    assert not np.isfinite(sim.t_evac[in_b]).any()  # nobody of room B got out
    assert np.isfinite(sim.t_evac[others]).sum() > 0  # while the other rooms evacuate
    assert info["openings"] == [1.0, 0.0, 1.0]
    env.close()


def test_building_check_env():
    from gymnasium.utils.env_checker import check_env

    env = DoorControlEnv(layout="building", n_agents=9, dt=1e-3, time_limit=2.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env, skip_render_check=True)
    env.close()


def test_building_leaves_follow_the_design_and_render():
    env = DoorControlEnv(layout="building", n_agents=12, time_limit=3.0, render_mode="rgb_array",
                         design={"x_b": 17.0, "share_b": 2.0})
    lo, hi = env.doors.spans[1]
    assert 0.5 * (lo + hi) == pytest.approx(17.0) and hi - lo > env.doors.widths[0]  # moved and widened
    env.reset(seed=0)
    assert np.array_equal(env.simulation.walls, env.layout.wall_array())
    env.step(np.array([1.0, 0.0, -1.0], dtype=np.float32))  # B half open, C closing
    c_lo, c_hi = env.doors.spans[2]
    tips = [r[2] for r in env.simulation.walls if r[1] == 10.0 and r[3] == 10.0 and c_lo < r[2] < 0.5 * (c_lo + c_hi)]
    assert len(tips) == 1  # C's lower leaf has slid out of the corridor wall, short of the centre
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3
    env.close()
