"""Stress cases stay physical or raise the engine's error; never a silent wrong number."""

import json

import numpy as np
import pytest

from evacgym.cli import main
from evacgym.studies.verify.stress import check_physical, jammed_positions
from evacgym.sfm import SFMParams, Simulation, SimulationError, make_layout


def test_stress_quick_all_as_expected(tmp_path):
    out = tmp_path / "stress.json"
    rc = main(["stress", "--quick", "--integrators", "split", "--out", str(out)])
    data = json.loads(out.read_text())
    assert data["violations"] == 0
    assert rc == 0 and data["all_pass"]
    assert any("jamming" in c["case"] for c in data["cases"])
    rows = {c["case"]: c for c in data["cases"]}
    coarse = rows["dt = 0.01 too large, split"]
    assert coarse["outcome"] in ("coarse", "error") and not coarse["validated"]  # never filed as physical
    assert coarse["max_step_m"] > data["max_step_bound_m"]
    for c in data["cases"]:
        assert c["max_step_m"] >= 0 and "validation" in c
        if "integrator" in c:  # built: the row says the multiple time stepping it ran (split: 4 by default)
            assert c["far_every"] == (4 if c["integrator"] == "split" else 1) or "far_every" in c["case"]
        if c["outcome"] == "physical":
            assert c["step_check"] and c["max_step_m"] <= data["max_step_bound_m"]


def test_stress_rejects_bad_duration(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["stress", "--duration", "-3"])
    assert exc.value.code == 2 and "--duration" in capsys.readouterr().err


@pytest.mark.parametrize("integrator, dt", [("velocity_verlet", 2e-2), ("split", 5e-2)])
def test_too_large_step_raises_the_engine_error(integrator, dt):
    sim = Simulation(make_layout("one-door"), SFMParams.paper(), seed=1, n_agents=120, dt=dt, integrator=integrator)
    with pytest.raises(SimulationError) as exc:
        sim.step(500)
    assert exc.value.kind in {"speed", "wall", "nonfinite"} and exc.value.step >= 0


def test_near_jamming_start_with_overlaps_stays_physical():
    rng = np.random.default_rng(0)
    pos = jammed_positions(rng, 6.0, (17.0, 20.0, 8.0, 12.0))
    assert len(pos) / 12.0 >= 5.0
    sim = Simulation(make_layout("one-door"), SFMParams.paper(), positions=pos, velocities=np.zeros_like(pos),
                     dt=2e-3, integrator="split")
    assert sim.overlaps().max() > 0.0  # the start overlaps
    sim.step(250)
    ok, why, _ = check_physical(sim)
    assert ok, why


def test_check_physical_catches_a_bad_state():
    sim = Simulation(make_layout("none"), SFMParams.paper(), seed=0, n_agents=20)
    assert check_physical(sim)[0]
    sim.x[3] = -5.0  # outside the building, not evacuated
    assert not check_physical(sim)[0]
    sim.x[3] = np.nan
    assert not check_physical(sim)[0]
