"""Named readings: the spec reading is today's engine bit for bit, options flow through simulate,
the CLI, the environments and the sweep's option names, and contradictions are errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from evacgym.sfm import Scenario, SFMParams, Simulation, make_layout, simulate
from evacgym.sfm.readings import READINGS, Reading, get_reading

SHORT = dict(n_agents=40, time_limit=4.0, seed=5)


def test_spec_reading_is_the_default_bit_for_bit():
    sc = Scenario(layout="one-door", d=4, w=6)
    a = simulate(sc, **SHORT)
    b = simulate(sc, reading="spec", **SHORT)
    assert np.array_equal(a.t_evac, b.t_evac, equal_nan=True) and a.evacuated == b.evacuated
    assert a.mean_overlap == b.mean_overlap
    assert b.options["reading"] == "spec" and "reading" not in a.options


def test_paper_literal_removes_at_the_line():
    sim = Simulation(make_layout("none"), SFMParams.paper(), n_agents=5, reading="paper-literal")
    assert sim.removal_distance == 0.0
    assert Simulation(make_layout("none"), SFMParams.paper(), n_agents=5, reading="spec").removal_distance == \
        pytest.approx(1.46)
    sc = Scenario(layout="none")
    a = simulate(sc, reading="paper-literal", **SHORT)
    b = simulate(sc, removal_distance=0.0, **SHORT)
    assert np.array_equal(a.t_evac, b.t_evac, equal_nan=True)


def test_reading_sets_wall_friction_in_units_of_kappa_t():
    r = Reading(name="t", justification="test", kappa_w_exit=0.25, kappa_w_panel=0.0, wall_ends=False)
    sim = Simulation(make_layout("one-door"), SFMParams.paper(), n_agents=5, reading=r)
    kt = sim.params.kappa_t
    assert sim.params.wall_friction_groups == (kt, 0.25 * kt, 0.0) and sim.params.wall_ends is False
    assert sim._settings.kappa_w_exit == 0.25 * kt and not sim._settings.wall_ends


def test_reading_placement_builds_the_layout_from_a_scenario():
    r = Reading(name="in", justification="test", placement="inside")
    res = simulate(Scenario(layout="one-door", d=4, w=6), reading=r, n_agents=30, time_limit=1.0)
    assert res.options["reading"] == "in"
    with pytest.raises(ValueError, match="placement"):
        Simulation(make_layout("one-door"), SFMParams.paper(), n_agents=5, reading=r)
    # the bare room has no vestibule to place
    Simulation(make_layout("none"), SFMParams.paper(), n_agents=5, reading=r)


def test_contradictions_and_bad_names_are_errors(tmp_path):
    with pytest.raises(ValueError, match="kappa_w"):
        Simulation(make_layout("none"), SFMParams.paper(kappa_w=0.0), n_agents=5, reading="spec")
    with pytest.raises(ValueError, match="removal_distance"):
        Simulation(make_layout("none"), SFMParams.paper(), n_agents=5, reading="spec", removal_distance=0.5)
    with pytest.raises(ValueError, match="initial_speed"):
        Simulation(make_layout("none"), SFMParams.paper(), n_agents=5, reading="spec", initial_speed="zero")
    # agreeing explicit values are fine
    Simulation(make_layout("none"), SFMParams.paper(kappa_w=3.05e5), n_agents=5, reading="spec",
               removal_distance=1.46, initial_speed="uniform")
    with pytest.raises(ValueError, match="paper-literal"):
        get_reading("no-such-reading")
    with pytest.raises(ValueError, match="kappa_w_exit"):
        Reading(name="x", justification="", kappa_w_exit=-1.0)
    with pytest.raises(ValueError, match="placement"):
        Reading(name="x", justification="", placement="outside")
    with pytest.raises(ValueError, match="unknown reading fields"):
        Reading.from_dict({"name": "x", "justification": "", "kappa": 1.0})
    p = tmp_path / "best.json"
    r = Reading(name="from-file", justification="j", kappa_w_exit=0.5)
    p.write_text(json.dumps({"reading": r.to_dict(), "residuals": {}}))
    assert get_reading(str(p)) == r


def test_named_readings_are_documented():
    for name in ("spec", "paper-literal"):
        r = READINGS[name]
        assert r.name == name and len(r.justification) > 20
    assert READINGS["spec"].options() == Reading(name="x", justification="").options()


def test_reading_is_a_sweep_option_and_a_cli_flag(capsys):
    from evacgym.cli import main
    from evacgym.runs.sweep import check_options, engine_options

    assert "reading" in engine_options()
    assert {"kappa_w_exit", "kappa_w_panel", "wall_ends", "coulomb_mu", "initial_sigma"} <= set(engine_options())
    assert check_options({"reading": "paper-literal"}) == {"reading": "paper-literal"}
    assert main(["simulate", "--n", "20", "--time-limit", "1", "--reading", "paper-literal", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["reading"] == "paper-literal"
    assert main(["simulate", "--n", "20", "--time-limit", "1", "--reading", "nope"]) == 2


def test_envs_accept_a_reading():
    from evacgym.envs.design import VestibuleDesignEnv
    from evacgym.envs.door_control import DoorControlEnv

    env = VestibuleDesignEnv(n_agents=20, k=1, time_limit=2.0, reading="paper-literal")
    assert env.reading == "paper-literal"
    env.reset(seed=0)
    env.close()
    env = DoorControlEnv(n_agents=20, reading="paper-literal")
    env.reset(seed=0)
    assert env._sim.removal_distance == 0.0
    env.close()


def test_exit_slip_is_the_reading_of_the_documented_table():
    import pathlib

    doc = json.loads((pathlib.Path(__file__).parents[2] / "docs" / "fidelity" / "refine" / "calibration.json").read_text())
    runs = {e["reading"]["name"]: e["reading"] for e in doc["final"]}
    from evacgym.sfm.readings import READING_OPTIONS

    want = {k: runs["exit0.15-panel1.5"][k] for k in READING_OPTIONS}
    assert READINGS["exit-slip"].options() == want
