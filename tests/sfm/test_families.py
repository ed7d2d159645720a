"""Scene families: the registry, the paper's three entries, and a family defined in one file
(``tests/pillar_family.py``) running in ``simulate``, the design env and ``gymnasium.make``."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import evacgym
from evacgym.sfm import Param, SceneFamily, Scenario, get_family, make_layout, register_family, simulate
from evacgym.sfm.families import family_names, unregister_family
from evacgym.sfm.layouts import one_door_vestibule, two_door_vestibule

from pillar_family import PILLAR


@pytest.fixture
def pillar():
    register_family(PILLAR)
    yield PILLAR
    unregister_family(PILLAR.name)


def test_the_paper_families_are_registered_with_their_schema():
    assert family_names()[:3] == ("none", "one-door", "two-door")
    one, two = get_family("one-door"), get_family("two-door")
    assert one.param_names == two.param_names == ("d", "w")
    assert one.paper_optimum == {"d": 4.0, "w": 6.0} and two.paper_optimum == {"d": 4.0, "w": 8.0}
    assert [p.lattice() for p in one.params] == [(2.0, 3.0, 4.0, 5.0), tuple(float(w) for w in range(2, 15))]
    assert len(one.lattice()) == 52 and one.lattice()[1] == {"d": 2.0, "w": 3.0}
    assert one.sliding_doors == ("vestibule",) and two.sliding_doors == ("vestibule_lower", "vestibule_upper")
    assert get_family("none").sliding_doors == () and get_family("none").reference is None
    assert two.blocking_kinds == ("exit", "vestibule_door", "inside_vestibule")


def test_make_layout_is_a_lookup_that_gives_the_builders_layouts():
    a, b = make_layout("one-door", 3, 7), one_door_vestibule(3, 7)
    assert np.array_equal(a.wall_array(), b.wall_array()) and a.doors == b.doors and a.design == {"d": 3.0, "w": 7.0}
    assert make_layout("two-door").w == 8.0 and np.array_equal(make_layout("two-door").wall_array(),
                                                               two_door_vestibule(4, 8).wall_array())
    assert make_layout("none", d=3).w == 4.0  # the bare room has no d: ignored, as before
    with pytest.raises(ValueError, match="registered scene family"):
        make_layout("three-door")
    with pytest.raises(ValueError, match=r"w must be in \(0, 43.48\)"):
        make_layout("one-door", w=50)
    assert make_layout("one-door", w=np.float32(6)).w == 6.0


def test_register_family_refuses_a_taken_name_and_checks_schemas(pillar):
    with pytest.raises(ValueError, match="already registered"):
        register_family(SceneFamily("pillar-test", PILLAR.params, PILLAR.builder))
    with pytest.raises(ValueError, match="low must be <= high"):
        Param("x", "m", 2.0, 1.0, 1.5)
    with pytest.raises(ValueError, match="duplicate"):
        SceneFamily("dup", (Param("x", "m", 0, 1, 0.5), Param("x", "m", 0, 1, 0.5)), PILLAR.builder)
    with pytest.raises(ValueError, match="no parameter.*'height'"):
        pillar.values(height=1.0)
    with pytest.raises(ValueError, match=r"radius must be in \[0.2, 0.8\] m"):
        pillar.values(radius=2.0)
    assert evacgym.register_family is register_family and "pillar-test" in evacgym.family_names()


def test_a_family_from_one_file_runs_in_simulate(pillar):
    sc = Scenario(layout="pillar-test", design={"radius": 0.6, "offset": 0.3}, n_agents=40)
    assert sc.values() == {"offset": 0.3, "radius": 0.6}
    lay = sc.build_layout()
    assert lay.name == "pillar-test" and lay.design == {"distance": 2.5, "offset": 0.3, "radius": 0.6}
    r = simulate(sc, seed=1, time_limit=60.0)
    s = r.summary()
    assert r.finished and s["design"] == lay.design and s["layout"] == "pillar-test"
    assert set(s["p_block"]) == set(pillar.blocking_kinds)
    assert simulate(sc, seed=1, time_limit=60.0).flow == r.flow  # deterministic per seed
    # the pillar acts: the same crowd in the bare room's walls (same spawn) leaves differently
    bare = type(lay)(name="x", walls=lay.walls[:-12], doors=lay.doors, spawn=lay.spawn)
    assert simulate(bare, seed=1, n_agents=40, time_limit=60.0).flow != r.flow
    with pytest.raises(ValueError, match="no parameter"):
        Scenario(layout="pillar-test", design={"height": 1})


def test_paper_scenarios_serialise_as_before():
    assert Scenario(layout="one-door", d=4, w=6).to_dict() == {"layout": "one-door", "d": 4, "w": 6, "v_d": 6.0,
                                                              "n_agents": 200}
    assert "design" not in simulate(Scenario(layout="none", n_agents=10), seed=0, time_limit=20.0).summary()


def test_design_env_takes_its_action_space_from_the_schema(pillar):
    env = gym.make("evacgym/Design-v0", family="pillar-test", n_agents=30, time_limit=40.0, k=1)
    assert env.action_space.shape == (3,)
    check_env(env.unwrapped, skip_render_check=True)
    env.reset(seed=0)
    obs, r, term, trunc, info = env.step(np.array([1.0, -1.0, 0.0], np.float32))
    assert term and np.isfinite(r)
    assert info["design"] == {"distance": 4.0, "offset": -2.0, "radius": 0.5} and info["layout"] == "pillar-test"
    assert info["reference"]["runs"][0]["layout"] == "none"  # paired with the bare room, same seeds
    d = gym.make("evacgym/Design-v0", family="pillar-test", action_type="discrete", reference=None,
                 lattice={"distance": [2, 3], "offset": [0], "radius": [0.3, 0.5, 0.7]}, n_agents=10)
    assert d.action_space.n == 6 and d.unwrapped.design_values(4) == {"distance": 3.0, "offset": 0.0, "radius": 0.5}


def test_design_env_for_a_paper_family_matches_vestibule_design():
    kw = dict(n_agents=20, time_limit=30.0, k=1)
    a = gym.make("evacgym/Design-v0", family="two-door", **kw).unwrapped
    b = gym.make("evacgym/VestibuleDesign-v0", layout="two-door", **kw).unwrapped
    act = np.array([0.2, -0.4], np.float32)
    assert a.design_values(act) == dict(zip("dw", b.design_from_action(act)))
    a.reset(seed=3)
    b.reset(seed=3)
    ra, rb = a.step(act), b.step(act)
    assert ra[1] == rb[1] and ra[4]["runs"] == rb[4]["runs"]


def test_design_env_errors_name_the_parameter(pillar):
    from evacgym.envs.design import DesignEnv

    with pytest.raises(ValueError, match="family: layout must be a registered scene family"):
        DesignEnv("nope")
    with pytest.raises(ValueError, match="bounds: family 'pillar-test' has no parameter"):
        DesignEnv("pillar-test", bounds={"height": (0, 1)})
    with pytest.raises(ValueError, match="reference='paired' needs a family with a reference"):
        DesignEnv("none")


def test_door_env_takes_its_leaves_from_the_sliding_doors(pillar):
    from evacgym.envs.door_control import DoorControlEnv

    env = DoorControlEnv(layout="two-door", n_agents=10, time_limit=5.0)
    assert env.doors.names == get_family("two-door").sliding_doors and env.design == {"d": 4.0, "w": 8.0}
    with pytest.raises(ValueError, match="layout must be one of"):
        DoorControlEnv(layout="pillar-test")  # no sliding doors: nothing to control


def test_a_package_entry_point_registers_a_family(tmp_path, monkeypatch):
    """A distribution on the path whose ``evacgym.families`` entry point names a SceneFamily."""
    from evacgym.sfm import families as fam_mod

    (tmp_path / "roomfam_pkg.py").write_text(
        "from evacgym.sfm import Param, SceneFamily, no_vestibule\n"
        "ROOM = SceneFamily('ep-room', (Param('w', 'agent diameters', 2, 8, 4, limits=(0, 40)),),\n"
        "                   lambda w: no_vestibule(w))\n")
    dist = tmp_path / "roomfam_pkg-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: roomfam-pkg\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[evacgym.families]\nep-room = roomfam_pkg:ROOM\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(fam_mod, "_ENTRY_POINTS_LOADED", False)
    try:
        assert get_family("ep-room").build(w=5).w == 5.0
        assert make_layout("ep-room", w=3).name == "ep-room"
    finally:
        unregister_family("ep-room")


def test_pedestrians_run_over_a_registered_family(pillar):
    from pettingzoo.test import parallel_api_test

    from evacgym.envs.pedestrians import parallel_env

    env = parallel_env(layout="pillar-test", design={"radius": 0.4}, n_agents=8, dt=2e-4, control_dt=0.1)
    assert env.layout.design == {"distance": 2.5, "offset": 0.0, "radius": 0.4} and env.routing == "nearest"
    parallel_api_test(env, num_cycles=20)
    with pytest.raises(ValueError, match="layout"):
        parallel_env(layout="no-such-family")


def test_door_control_and_design_over_the_new_families():
    from evacgym.envs.door_control import DoorControlEnv

    two = DoorControlEnv(layout="free-vestibule", design={"w2": 4.0, "offset2": 12.0, "offset": -6.0},
                         n_agents=10, time_limit=5.0)
    one = DoorControlEnv(layout="free-vestibule", n_agents=10, time_limit=5.0)
    assert two.doors.names == ("vestibule", "vestibule_2") and one.doors.names == ("vestibule",)
    assert two.action_space.shape == (2,) and one.action_space.shape == (1,)
    two.reset(seed=0)
    assert np.isfinite(two.step(np.ones(2, np.float32))[1])
    env = gym.make("evacgym/Design-v0", family="building", reference=None, n_agents=30, time_limit=60.0)
    assert env.action_space.shape[0] >= 6
    env.reset(seed=0)
    _, r, term, _, info = env.step(env.action_space.sample())
    assert term and np.isfinite(r) and info["layout"] == "building"
