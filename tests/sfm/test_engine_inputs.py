"""Bad scene input is refused with one-line errors naming the element or parameter (issue 20).

Each test fails on the engine before these checks: it accepted the input (or crashed with a
traceback) and ran something silently wrong.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import open_field
from evacgym.sfm import Door, Layout, Region, SFMParams, Segment
from evacgym.sfm.batch import Batch, simulate_many
from evacgym.sfm.layouts import make_layout, no_vestibule, one_door_vestibule, two_door_vestibule
from evacgym.sfm.readings import get_reading
from evacgym.sfm.scaled_layouts import scaled_no_vestibule, scaled_one_door
from evacgym.sfm.simulate import Evacuation, Scenario, Simulation, simulate

EAST = (1.0, 0.0)


def _one_line(exc: pytest.ExceptionInfo) -> str:
    msg = str(exc.value)
    assert "\n" not in msg, msg
    return msg


def _room(walls=(), doors=None, spawn=Region(0.0, 20.0, 0.0, 20.0)) -> Layout:
    """A 20 x 20 m room with an east exit at x = 20 (y in [9, 11]) unless ``doors`` says otherwise."""
    doors = doors or (Door(Segment(20.0, 9.0, 20.0, 11.0), 0, "exit", EAST, "exit"),)
    return Layout(name="t", walls=tuple(walls), doors=tuple(doors), spawn=spawn)


# ------------------------------------------------------------------ 1. custom layouts
@pytest.mark.parametrize("build", [
    lambda: no_vestibule(), lambda: no_vestibule(0.5), lambda: no_vestibule(43),
    lambda: one_door_vestibule(), lambda: one_door_vestibule(0.5, 43), lambda: one_door_vestibule(86, 1),
    lambda: two_door_vestibule(), lambda: two_door_vestibule(0.5, 39), lambda: two_door_vestibule(86, 1),
    lambda: make_layout("one-door", 4, 6, placement="inside"),
    lambda: make_layout("two-door", 4, 8, placement="inside"),
    lambda: make_layout("one-door", 39, 43, placement="inside"),
    lambda: make_layout("two-door", 0.5, 39, placement="inside"),
    lambda: scaled_one_door(1000), lambda: scaled_one_door(20_000, d=10, w=20), lambda: scaled_no_vestibule(5000),
    lambda: open_field(), lambda: open_field(20.0),
])
def test_the_projects_layouts_still_construct(build):
    lay = build()
    assert isinstance(lay, Layout) and lay.validate() is None


def test_a_door_with_a_nan_end_is_refused():
    with pytest.raises(ValueError, match=r"doors\[0\] 'exit'.*finite") as exc:
        _room(doors=(Door(Segment(20.0, 9.0, 20.0, math.nan), 0, "exit", EAST, "exit"),))
    _one_line(exc)


@pytest.mark.parametrize("where", ["wall", "spawn", "region", "site"])
def test_infinite_coordinates_are_refused(where):
    ok = Segment(0.0, 0.0, 20.0, 0.0)
    bad = Segment(0.0, 0.0, math.inf, 0.0)
    lay = no_vestibule()
    kw = dict(name="t", walls=lay.walls, doors=lay.doors, spawn=lay.spawn, regions=lay.regions,
              blocking_sites=lay.blocking_sites)
    if where == "wall":
        kw["walls"], name = (ok, bad), r"walls\[1\]"
    elif where == "spawn":
        kw["spawn"], name = Region(0.0, math.inf, 0.0, 20.0), "spawn"
    elif where == "region":
        kw["regions"], name = {"room": Region(0.0, 20.0, -math.inf, 20.0)}, r"regions\['room'\]"
    else:
        s = lay.blocking_sites[0]
        kw["blocking_sites"] = (type(s)(s.name, s.kind, s.line, s.normal, (bad,), s.side_b),)
        name = r"blocking_sites\[0\] 'exit': side_a\[0\]"
    with pytest.raises(ValueError, match=name + ".*finite") as exc:
        Layout(**kw)
    _one_line(exc)


@pytest.mark.parametrize("reverse", [False, True])
def test_a_wall_listed_twice_is_refused(reverse):
    lay = no_vestibule()
    w = lay.walls[1]
    twin = Segment(w.x1, w.y1, w.x0, w.y0, w.group) if reverse else w
    with pytest.raises(ValueError, match=rf"walls\[{len(lay.walls)}\].*duplicates walls\[1\]") as exc:
        Layout(name="t", walls=lay.walls + (twin,), doors=lay.doors, spawn=lay.spawn)
    _one_line(exc)


def test_an_exit_whose_normal_points_into_the_room_is_refused():
    with pytest.raises(ValueError, match=r"doors\[0\] 'exit'.*normal \(-1\.0, 0\.0\).*point out") as exc:
        _room(doors=(Door(Segment(20.0, 9.0, 20.0, 11.0), 0, "exit", (-1.0, 0.0), "exit"),))
    _one_line(exc)


def test_a_vestibule_exit_whose_normal_points_back_into_the_vestibule_is_refused():
    lay = one_door_vestibule()
    vest, ex = lay.doors
    back = Door(ex.segment, ex.stage, "exit", (-1.0, 0.0), ex.name)
    with pytest.raises(ValueError, match=r"doors\[1\] 'exit'.*towards doors\[0\] 'vestibule'") as exc:
        Layout(name="t", walls=lay.walls, doors=(vest, back), spawn=lay.spawn)
    _one_line(exc)


@pytest.mark.parametrize("kind", ["none", "one-door"])
def test_a_spawn_past_the_exit_is_refused(kind):
    lay = make_layout(kind)
    past = Region(30.0, 40.0, 0.0, 20.0)  # beyond the exit at x = 20 (none) or 21.84 (one-door)
    with pytest.raises(ValueError, match=r"doors\[0\].*spawn region \[30\.0, 40\.0\].*past the door line") as exc:
        Layout(name="t", walls=(), doors=lay.doors, spawn=past)
    _one_line(exc)


def test_a_spawn_past_a_later_stage_door_between_its_jambs_is_refused():
    # stage 0 leaves through the top wall; the stage-1 exit (normal south) lies over the room's lower part
    top = Door(Segment(18.0, 20.0, 20.0, 20.0), 0, "vestibule", (0.0, 1.0), "top")
    ex = Door(Segment(2.0, 15.0, 6.0, 15.0), 1, "exit", (0.0, -1.0), "exit")
    with pytest.raises(ValueError, match=r"spawn region .* lies past doors\[1\] 'exit'") as exc:
        _room(doors=(top, ex))
    _one_line(exc)


def test_a_wall_through_the_spawn_region_is_refused():
    with pytest.raises(ValueError, match=r"walls\[1\] .*crosses the interior of the spawn region") as exc:
        _room(walls=(Segment(0.0, 0.0, 20.0, 0.0), Segment(10.0, -5.0, 10.0, 5.0)))
    _one_line(exc)
    _room(walls=(Segment(0.0, 0.0, 20.0, 0.0), Segment(-5.0, 20.0, 25.0, 20.0)))  # on its sides: fine


# ------------------------------------------------------------------ 2. v_d of scenario and params
def test_params_v_d_contradicting_the_scenario_is_refused():
    with pytest.raises(ValueError, match=r"params\.v_d=6 contradicts the scenario's v_d=1 ") as exc:
        simulate(Scenario(v_d=1, n_agents=5), params=SFMParams.paper(v_d=6), time_limit=0.01)
    _one_line(exc)
    with pytest.raises(ValueError, match=r"params\.v_d=2\.0 contradicts the scenario's v_d=6\.0"):
        simulate_many([Scenario(n_agents=5)], [0], params=[SFMParams.paper(v_d=2.0)], time_limit=0.01)


def test_params_agreeing_with_the_scenario_are_used():
    run = Evacuation(Scenario(v_d=1, n_agents=5), params=SFMParams.paper(v_d=1.0, kappa_w=0.0))
    assert run.params.v_d == 1.0 and run.params.kappa_w == 0.0
    assert Evacuation(Scenario(v_d=2.5, n_agents=5)).params.v_d == 2.5
    assert Evacuation(no_vestibule(), params=SFMParams.paper(v_d=3.0), n_agents=5).params.v_d == 3.0


# ------------------------------------------------------------------ 3. one Simulation in two slots
def test_one_simulation_in_two_batch_slots_is_refused():
    lay = no_vestibule()
    s, t, u = (Simulation(lay, n_agents=5, seed=k) for k in range(3))
    with pytest.raises(ValueError, match=r"sims\[0\] and sims\[2\] are the same Simulation") as exc:
        Batch([s, t, s])
    _one_line(exc)
    batch = Batch([s, t], threads=1)
    with pytest.raises(ValueError, match=r"sims\[1\].*already in slot 0") as exc:
        batch.replace(1, s)
    _one_line(exc)
    assert batch[1] is t
    batch.replace(0, s)  # the scene already in that slot: no change
    batch.replace(1, u)
    assert batch[1] is u
    batch.assign([u, s])  # scenes moving between slots, at once
    assert batch[0] is u and batch[1] is s
    with pytest.raises(ValueError, match=r"sims\[0\] and sims\[1\]"):
        batch.assign([t, t])
    batch.sims[0] = s  # edited in place: stepping refuses it
    with pytest.raises(ValueError, match=r"sims\[0\] and sims\[1\] are the same Simulation"):
        batch.step(1)


# ------------------------------------------------------------------ 4. an agent on the exit line
def test_an_agent_starting_on_the_exit_line_is_refused():
    lay = no_vestibule()
    x = lay.doors[0].segment.x0
    with pytest.raises(ValueError, match=r"agent 1 at \[20\.0, 10\.0\] lies on door 0 'exit'") as exc:
        Simulation(lay, positions=[[5.0, 5.0], [x, 10.0]])
    _one_line(exc)
    # (it used to cross at t = 0 exactly: simulate() then divided by t_e = 0)
    with pytest.raises(ValueError, match="exit"):
        simulate(lay, positions=[[x, 10.0]], velocities=[[1.0, 0.0]], time_limit=1.0)
    r = simulate(lay, positions=[[x - 1e-6, 10.0]], velocities=[[1.0, 0.0]], time_limit=1.0)
    assert r.finished and 0 < r.t_evac[0] < 1e-3 and math.isfinite(r.flow)
    sim = Simulation(lay, positions=[[5.0, 5.0]])
    with pytest.raises(ValueError, match="lies on door 0 'exit'"):
        sim.set_state([0], positions=[[x, 10.0]])


# ------------------------------------------------------------------ 5. social_cutoff
@pytest.mark.parametrize("cutoff", [0, 0.0, 0.05, 0.1, 25.0])
def test_social_cutoff_out_of_range_names_its_range(cutoff):
    with pytest.raises(ValueError, match=r"social_cutoff must be in \(0\.1, 20\.0\]") as exc:
        SFMParams(social_cutoff=cutoff)
    _one_line(exc)


# ------------------------------------------------------------------ 6. numpy scalars
def test_numpy_scalars_are_accepted_as_numbers():
    assert one_door_vestibule(d=np.int64(4), w=np.float32(6)) == one_door_vestibule(4, 6)
    assert two_door_vestibule(np.float64(4), np.int32(8)) == two_door_vestibule(4, 8)
    assert no_vestibule(np.float32(4)) == no_vestibule(4)
    assert Scenario(layout="one-door", d=np.float32(3), w=np.int64(5)).build_layout() == make_layout("one-door", 3, 5)
    p = SFMParams(v_d=np.float64(2.0), A=np.int64(2000), social_cutoff=np.float32(0.5))
    assert p == SFMParams(v_d=2.0, A=2000, social_cutoff=0.5)
    assert type(p.v_d) is float and type(p.A) is int and type(p.social_cutoff) is float
    r = get_reading({"name": "np", "justification": "numpy", "kappa_w_exit": np.float64(0.5)})
    assert type(r.kappa_w_exit) is float and r.kappa_w_exit == 0.5


@pytest.mark.parametrize("value", [True, np.True_, 1j, np.complex128(2.0), "4"])
def test_bools_complex_and_strings_are_still_refused(value):
    with pytest.raises(ValueError, match="w must be a finite number"):
        one_door_vestibule(w=value)
    with pytest.raises(ValueError, match="v_d must be a finite real number"):
        SFMParams(v_d=value)


# ------------------------------------------------------------------ 7. reading files
@pytest.mark.parametrize("text,kind", [("[1, 2]", "array"), ('"x"', "string"), ("3", "number"),
                                       ('{"reading": [1]}', "array")])
def test_a_reading_file_that_is_no_json_object_is_a_one_line_error(tmp_path, text, kind):
    path = tmp_path / "reading.json"
    path.write_text(text)
    with pytest.raises(ValueError, match=rf"reading file .*reading\.json.* must hold a JSON object.*JSON {kind}"
                       ) as exc:
        get_reading(str(path))
    _one_line(exc)


@pytest.mark.parametrize("text,what", [("{bad", "not readable JSON"), ('{"name": "a", "junk": 1}', "unknown"),
                                       ('{"justification": "j"}', "name")])
def test_a_broken_reading_file_is_named(tmp_path, text, what):
    path = tmp_path / "r.json"
    path.write_text(text)
    with pytest.raises(ValueError, match=rf"reading file .*r\.json.*{what}") as exc:
        get_reading(str(path))
    _one_line(exc)
