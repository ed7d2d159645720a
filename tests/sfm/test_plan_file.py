"""Floor plans from files: TOML, JSON and DXF plans load as scene families that evacuate; several
spawn areas share the agents; bad files get one-line errors that name the element."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from evacgym.sfm import simulate
from evacgym.sfm.families import get_family, unregister_family
from evacgym.sfm.geometry import PolygonArea, Region, SpawnAreas
from evacgym.sfm.initial import max_agents, random_positions, split_agents
from evacgym.sfm.plan_file import PlanError, load_plan, plan_from_dict, register_plan

#: An L-shaped room drawn as one WKT polygon, an exit at the top of its vertical leg, agents in the
#: horizontal leg: the exit is round a corner from them.
L_ROOM = {
    "name": "l-plan",
    "walls": [{"name": "outline", "wkt": "POLYGON ((0 0, 10 0, 10 14, 6 14, 6 4, 0 4, 0 0))"}],
    "exits": [{"name": "top", "segment": [[7, 14], [9, 14]]}],
    "spawn": [{"name": "leg", "rect": [0, 0, 5.5, 4], "n": 20}],
    # "at" is the arc length along the wall from its first point: 10 + 14 + 2 = 26 m for x = 8
    "params": [{"name": "exit_s", "target": "exits.top.at", "low": 25.5, "high": 26.5, "unit": "m"}],
}


def _one_line(exc) -> str:
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


def test_a_json_plan_is_a_family_that_evacuates_round_the_corner(tmp_path):
    path = tmp_path / "l.json"
    path.write_text(json.dumps(L_ROOM))
    fam = register_plan(path)
    try:
        assert get_family("l-plan") is fam and fam.n_agents == 20 and fam.routing == "field"
        lay = fam.build()
        (door,) = lay.doors
        assert door.normal == (0.0, 1.0)  # inferred: out of the building
        # the default of an "at" parameter is the file's position (arc length along the outline)
        assert door.centre == pytest.approx((8.0, 14.0))
        moved = fam.build(exit_s=fam.param("exit_s").high)
        assert moved.doors[0].centre == pytest.approx((7.5, 14.0))
        r = simulate(lay, seed=0, n_agents=fam.n_agents, evac_fraction=1.0, time_limit=90.0, routing="field")
        assert r.finished and r.evacuated == 20
    finally:
        unregister_family("l-plan")


def test_toml_and_json_give_the_same_layout(tmp_path):
    toml = (tmp_path / "l.toml")
    toml.write_text('name = "l-plan"\n[[walls]]\nname = "outline"\n'
                    'wkt = "POLYGON ((0 0, 10 0, 10 14, 6 14, 6 4, 0 4, 0 0))"\n'
                    '[[exits]]\nname = "top"\nsegment = [[7, 14], [9, 14]]\n'
                    '[[spawn]]\nname = "leg"\nrect = [0, 0, 5.5, 4]\nn = 20\n'
                    '[[params]]\nname = "exit_s"\ntarget = "exits.top.at"\nlow = 25.5\nhigh = 26.5\nunit = "m"\n')
    (tmp_path / "l.json").write_text(json.dumps(L_ROOM))
    a, b = load_plan(toml).build(), load_plan(tmp_path / "l.json").build()
    assert a.walls == b.walls and a.doors == b.doors and a.spawn == b.spawn


def test_several_spawn_areas_share_the_agents_by_their_n():
    fam = get_family("building")
    lay = fam.build()
    assert isinstance(lay.spawn, SpawnAreas) and len(lay.spawns) == 3
    assert isinstance(lay.spawns[2], PolygonArea)  # room C is drawn as a polygon
    pos = random_positions(np.random.default_rng(0), 31, lay.spawn, 0.23)
    counts = [int(p.contains(pos[:, 0], pos[:, 1]).sum()) for p in lay.spawns]
    assert counts == split_agents(31, (100, 100, 100)) == [11, 10, 10]
    d = np.hypot(*(pos[:, None, :] - pos[None, :, :]).transpose(2, 0, 1))
    assert d[np.triu_indices(31, 1)].min() >= 0.46  # no overlap across areas either
    assert max_agents(lay.spawn, 0.23) >= 300


def test_a_polygon_spawn_area_keeps_agents_inside_the_polygon():
    tri = PolygonArea.of([(0, 0), (8, 0), (0, 8)])
    pos = random_positions(np.random.default_rng(3), 60, tri, 0.23)
    assert tri.contains(pos[:, 0], pos[:, 1]).all() and (tri.edge_distance(pos[:, 0], pos[:, 1]) >= 0.23).all()
    assert (pos.sum(axis=1) < 8).all()


def test_one_rectangle_spawn_places_as_before():
    r = Region(0.0, 20.0, 0.0, 20.0)
    a = random_positions(np.random.default_rng(5), 50, r, 0.23)
    b = random_positions(np.random.default_rng(5), 50, SpawnAreas.of([r]), 0.23)
    assert np.array_equal(a, b)


def _bad(**changes):
    plan = copy.deepcopy(L_ROOM)
    for key, value in changes.items():
        plan[key] = value
    return plan


@pytest.mark.parametrize("plan,match", [
    (_bad(walls=[{"name": "outline", "polygon": [[0, 0], [10, 0], [10, 14], [6, 14], [6, 4], [0, 4]]}]),
     r"walls\[0\] 'outline': open polygon"),
    (_bad(walls=[{"name": "outline", "wkt": "POLYGON ((0 0, 10 0, 10 14, 6 14, 6 4, 0 4))"}]),
     r"walls\[0\] 'outline': open polygon"),
    (_bad(exits=[{"name": "top", "segment": [[7, 14.3], [9, 14.3]]}]), r"exits\[0\] 'top': .*does not lie on a wall"),
    (_bad(exits=[{"name": "top", "segment": [[9, 14], [11, 14]]}]), r"exits\[0\] 'top': .*does not lie on a wall"),
    (_bad(spawn=[{"name": "leg", "rect": [-1, 0, 5, 4], "n": 20}]), r"spawn\[0\] 'leg': .*outside the walls"),
    (_bad(spawn=[{"name": "leg", "rect": [0, 0, 5.5, 4], "n": 2000}]), r"spawn\[0\] 'leg': 2000 agents is more than"),
    (_bad(walls=L_ROOM["walls"] + [{"name": "cut", "polyline": [[3, 0], [3, 3]]}]),
     r"spawn\[0\] 'leg': walls\[1\] 'cut' crosses the spawn area"),
    (_bad(params=[{"name": "exit_s", "target": "exits.top.at", "low": 25.5, "high": 27.5}]),
     r"corner \(exit_s=27\.5\).*exits\[0\] 'top'.*does not fit"),
    (_bad(params=[{"name": "q", "target": "exits.nope.width", "low": 1, "high": 2}]), r"params\[0\] 'q': .*no element"),
])
def test_bad_plans_get_one_line_errors_naming_the_element(plan, match):
    with pytest.raises(PlanError, match=match) as exc:
        plan_from_dict(plan)
    _one_line(exc)


def test_bounds_under_which_an_obstacle_crosses_a_wall_are_refused():
    plan = _bad(obstacles=[{"name": "pillar", "centre": [8, 9], "radius": 0.4}],
                params=[{"name": "px", "target": "obstacles.pillar.x", "low": 7.0, "high": 9.9, "unit": "m"}])
    with pytest.raises(PlanError, match=r"corner \(px=9\.9\).*obstacles\[0\] 'pillar' crosses walls\[0\] 'outline'") as exc:
        plan_from_dict(plan)
    _one_line(exc)
    plan["params"][0]["high"] = 9.0
    fam = plan_from_dict(plan)
    assert len(fam.build(px=9.0).walls) == len(fam.build(px=7.0).walls)


def test_a_dxf_plan_loads(tmp_path):
    ezdxf = pytest.importorskip("ezdxf")
    doc = ezdxf.new()
    msp = doc.modelspace()
    msp.add_lwpolyline([(0, 0), (8, 0), (8, 6), (0, 6)], close=True, dxfattribs={"layer": "WALLS"})
    msp.add_line((8, 2), (8, 3.5), dxfattribs={"layer": "EXITS"})
    msp.add_lwpolyline([(0.5, 0.5), (5, 0.5), (5, 5.5), (0.5, 5.5)], close=True, dxfattribs={"layer": "SPAWN"})
    doc.saveas(tmp_path / "room.dxf")
    (tmp_path / "room.toml").write_text('name = "dxf-room"\ndxf = "room.dxf"\nn_agents = 15\n')
    fam = load_plan(tmp_path / "room.toml")
    lay = fam.build()
    assert lay.doors[0].normal == (1.0, 0.0) and lay.doors[0].width == pytest.approx(1.5)
    assert isinstance(lay.spawn, PolygonArea) and fam.n_agents == 15
    r = simulate(lay, seed=0, n_agents=15, evac_fraction=1.0, time_limit=60.0, routing="field")
    assert r.finished
    with pytest.raises(PlanError, match="give n_agents"):
        load_plan(tmp_path / "room.dxf")  # the drawing alone: its spawn area has no number of agents
