"""The batched engine: every scene of a batch gives the bits it gives alone, for any thread count
and batch composition; finished and failed scenes drop out; slots can be refilled."""

from __future__ import annotations

import numpy as np
import pytest

from evacgym.sfm import Scenario, SFMParams, Simulation, SimulationError, make_layout, simulate
from evacgym.sfm.batch import Batch, simulate_many

SCENES = [Scenario(layout="one-door", d=4, w=6, n_agents=50), Scenario(layout="none", n_agents=70, v_d=3.0),
          Scenario(layout="two-door", d=4, w=8, n_agents=40), Scenario(layout="one-door", d=3, w=5, n_agents=30)]
KW = dict(time_limit=12.0)


def _same(a, b) -> bool:
    return (a.finished == b.finished and a.flow == b.flow and np.array_equal(a.t_evac, b.t_evac, equal_nan=True)
            and np.array_equal(a.overlap, b.overlap) and np.array_equal(a.inner_density, b.inner_density)
            and a.p_block == b.p_block and a.steps == b.steps and a.agent_steps == b.agent_steps)


@pytest.fixture(scope="module")
def alone():
    return [simulate(sc, seed=s, **KW) for s, sc in enumerate(SCENES)]


@pytest.mark.parametrize("threads", [1, 2])
def test_batch_results_are_the_single_runs_bit_for_bit(alone, threads):
    got = simulate_many(SCENES, list(range(len(SCENES))), threads=threads, **KW)
    assert all(_same(a, b) for a, b in zip(alone, got))


def test_batch_composition_does_not_change_a_scene(alone):
    order = [3, 0, 2, 1, 0]  # reordered, with a repeat
    got = simulate_many([SCENES[k] for k in order], order, threads=2, **KW)
    assert all(_same(alone[k], r) for k, r in zip(order, got))


def test_mixed_integrators_and_params_in_one_batch():
    lay = make_layout("one-door", 4, 6)
    a = dict(seed=5, n_agents=40, dt=5e-4, integrator="velocity_verlet")
    b = dict(seed=6, n_agents=60, params=SFMParams.paper(v_d=2.0))
    sims = [Simulation(lay, **a), Simulation(lay, **b)]
    refs = [Simulation(lay, **a), Simulation(lay, **b)]
    with Batch(sims, threads=2) as batch:
        taken = batch.step([800, 400])
    assert taken.tolist() == [800, 400]
    for s, r, n in zip(sims, refs, (800, 400)):
        r.step(n)
        assert np.array_equal(s.snapshot().positions, r.snapshot().positions)
        assert np.array_equal(s.snapshot().velocities, r.snapshot().velocities)


def test_finished_scenes_take_no_steps_and_slots_refill():
    lay = make_layout("none", None, 4)
    sims = [Simulation(lay, seed=k, n_agents=30) for k in range(3)]
    batch = Batch(sims, threads=2)
    taken = batch.step(2000, stop_at_evacuated=[5, 10**6, 10**6])
    assert taken[0] < 2000 and sims[0].n_evacuated == 5 and taken[1] == taken[2] == 2000
    assert batch.step([0, 10, 10]).tolist() == [0, 10, 10]
    fresh = Simulation(lay, seed=9, n_agents=30)
    batch.replace(0, fresh)
    assert batch[0] is fresh and batch.step(10).tolist() == [10, 10, 10]
    batch.close()


def test_a_failing_scene_records_its_error_and_the_others_go_on():
    lay = make_layout("none", None, 4)
    bad = Simulation(lay, seed=1, n_agents=30, dt=0.05)  # far too coarse: the speed guard fires
    good = Simulation(lay, seed=2, n_agents=30)
    ref = Simulation(lay, seed=2, n_agents=30)
    with Batch([bad, good], threads=2) as batch:
        taken = batch.step([400, 400])
        assert isinstance(batch.errors[0], SimulationError) and batch.errors[1] is None
        assert taken[1] == 400 and batch.step(5).tolist() == [0, 5]
    ref.step(405)
    assert np.array_equal(good.snapshot().positions, ref.snapshot().positions)
    res = simulate_many([Scenario(layout="none", n_agents=30)] * 2, [1, 2], dt=0.05, errors="return", time_limit=3.0)
    assert all(isinstance(r, SimulationError) for r in res)
    with pytest.raises(SimulationError):
        simulate_many([Scenario(layout="none", n_agents=30)], [1], dt=0.05, time_limit=3.0)


def test_bad_input_is_refused():
    lay = make_layout("none", None, 4)
    with pytest.raises(ValueError, match="parallel"):
        Batch([Simulation(lay, n_agents=5, parallel=True)])
    with pytest.raises(ValueError, match="sims"):
        Batch([])
    with pytest.raises(ValueError, match="threads"):
        Batch([Simulation(lay, n_agents=5)], threads=0)
    with pytest.raises(ValueError, match="n_steps"):
        Batch([Simulation(lay, n_agents=5)]).step(-1)
    with pytest.raises(ValueError, match="seeds"):
        simulate_many(SCENES, [1])
    with pytest.raises(ValueError, match="errors"):
        simulate_many(SCENES, errors="ignore")


def test_batch_bench_cli_runs_and_writes_json(tmp_path):
    import json

    from evacgym.cli import main

    out = tmp_path / "bb.json"
    assert main(["batch-bench", "--runs", "3", "--n", "20", "--envs", "2", "--env-steps", "1", "--design-steps", "2",
                 "--out", str(out)]) == 0
    r = json.loads(out.read_text())
    ev = r["evacuations"]
    assert ev["identical_results"] is True and ev["runs"] == 3 and ev["speedup_batch_2_threads"] > 0
    assert r["door_control"]["sync_env_steps_per_s"] > 0 and r["door_control"]["native_2_vs_1_thread"] > 0
    assert r["vestibule_design"]["native_env_steps"] >= 2 and r["vestibule_design"]["speedup"] > 0
    with pytest.raises(SystemExit) as exc:
        main(["batch-bench", "--runs", "0"])
    assert exc.value.code == 2


def test_batch_executor_rows_equal_the_serial_rows():
    from evacgym.runs.executors import BatchExecutor, SerialExecutor
    from evacgym.runs.sweep import Task

    tasks = [Task(layout="one-door", d=4.0, w=6.0, v_d=6.0, n_agents=30, seed=s, dt=1e-3, time_limit=8.0)
             for s in range(3)]
    tasks += [Task(layout="none", d=None, w=4.0, v_d=3.0, n_agents=25, seed=9, dt=1e-3, time_limit=8.0),
              Task(layout="none", d=None, w=4.0, v_d=6.0, n_agents=25, seed=1, dt=0.05, time_limit=3.0)]
    skip = {"wall_time_s", "ns_per_agent_step", "worker", "error"}
    serial = {t.key: r for t, r in SerialExecutor().run(tasks)}
    batched = {t.key: r for t, r in BatchExecutor(threads=2, batch=2).run(tasks)}
    assert serial.keys() == batched.keys()
    for k in serial:
        a = {f: v for f, v in serial[k].items() if f not in skip}
        b = {f: v for f, v in batched[k].items() if f not in skip}
        assert a == b, k
    assert sum(r["status"] == "error" for r in batched.values()) == 1
