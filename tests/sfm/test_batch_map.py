"""Batch.map: per-slot calls on the batch's threads, results in slot order, errors re-raised."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from evacgym.sfm import Simulation, make_layout
from evacgym.sfm.batch import Batch


def _sims(k: int) -> list[Simulation]:
    layout = make_layout("one-door")
    return [Simulation(layout, seed=s, n_agents=10 + 5 * s) for s in range(k)]


def test_map_returns_slot_order_and_steps_like_alone():
    sims = _sims(4)
    alone = _sims(4)
    names = set()
    with Batch(sims, threads=2) as batch:
        def one(b: int) -> int:
            names.add(threading.current_thread().name)
            return sims[b].step(300)

        assert batch.map(one) == [300] * 4
    for a, b in zip(sims, alone):
        b.step(300)
        assert np.array_equal(a.x, b.x) and np.array_equal(a.vy, b.vy)
    assert all(n.startswith("evacgym-batch") for n in names)


def test_map_raises_the_first_error_in_slot_order_after_all_ended():
    sims = _sims(3)
    done = []
    with Batch(sims, threads=2) as batch:
        def one(b: int) -> int:
            if b > 0:
                raise ValueError(f"slot {b}")
            done.append(b)
            return b

        with pytest.raises(ValueError, match="slot 1"):
            batch.map(one)
    assert done == [0]
    with Batch(sims, threads=1) as batch:  # no pool: in this thread
        assert batch.map(lambda b: b * 2) == [0, 2, 4]


def test_door_bench_keeps_every_round_and_times_the_fastest():
    from evacgym.studies.verify.batch_bench import bench_door

    r = bench_door(envs=2, steps=1, n=10, threads=2, repeat=2)
    for key in ("sync", "native_1_thread", "native_2_thread"):
        assert len(r[f"{key}_rounds_s"]) == 2 and r[f"{key}_s"] == min(r[f"{key}_rounds_s"])
    assert r["native_2_threads_vs_sync"] == r["sync_s"] / r["native_2_thread_s"]


def test_batch_bench_refuses_zero_rounds():
    from evacgym.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["batch-bench", "--repeat", "0"])
    assert exc.value.code == 2


def test_map_starts_the_costliest_first_and_checks_costs():
    sims = _sims(3)
    started = []
    both = threading.Barrier(2, timeout=30)
    with Batch(sims, threads=2) as batch:
        def one(b: int) -> int:
            started.append(b)
            if b > 0:
                both.wait()  # the two costliest run together; the cheapest waits for a free thread
            return b

        assert batch.map(one, costs=[0.1, 0.5, 0.3]) == [0, 1, 2]
        assert sorted(started[:2]) == [1, 2] and started[2] == 0
        with pytest.raises(ValueError, match="costs must hold 3"):
            batch.map(one, costs=[1.0])
