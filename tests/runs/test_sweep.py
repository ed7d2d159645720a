"""Parameter sweeps: grid parsing, the results store, executors (local processes, a real Dask
LocalCluster), worker deaths, kill-and-resume, comparability, export and the grid-search baseline.
All runs are tiny (N = 20–25, dt = 5e-4, short time limits)."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

from evacgym.runs.executors import BatchExecutor, DaskExecutor, LocalExecutor, SerialExecutor, make_executor
from evacgym.runs.store import NotComparableError, ResultStore, deterministic
from evacgym.runs.sweep import (SweepSpec, Task, grid_from_mapping, load_spec, parse_seeds, parse_values,
                                      run_sweep, run_task)

TINY = {"layout": "none,one-door", "w": "4,6", "n": 20, "seeds": 2, "dt": 5e-4, "time_limit": 20}


def tiny_tasks(**kw) -> list[Task]:
    return SweepSpec([grid_from_mapping({**TINY, **kw})]).tasks()


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    """The tiny sweep on 2 local worker processes, one of which is killed (os._exit) mid-task."""
    d = tmp_path_factory.mktemp("local")
    old = os.environ.get("EVACGYM_FAULT_DIR")
    os.environ["EVACGYM_FAULT_DIR"] = str(d)
    try:
        ex = LocalExecutor(2)
        with ResultStore(d / "s.sqlite") as s:
            report = run_sweep(tiny_tasks(), s, ex, progress=False)
            rows = s.rows()
    finally:
        if old is None:
            os.environ.pop("EVACGYM_FAULT_DIR", None)
        else:
            os.environ["EVACGYM_FAULT_DIR"] = old
    return {"dir": d, "executor": ex, "report": report, "rows": rows}


def as_map(rows):
    return {r["key"]: deterministic(r) for r in rows}


# ------------------------------------------------------------------------------ grid spec
def test_parse_values_lists_and_ranges():
    assert parse_values("w", "2:5") == [2.0, 3.0, 4.0, 5.0]
    assert parse_values("w", "2:6:2,9") == [2.0, 4.0, 6.0, 9.0]
    assert parse_values("dt", "1e-4,2.5e-4") == [1e-4, 2.5e-4]
    assert parse_values("d", "0.5:1.5:0.25") == [0.5, 0.75, 1.0, 1.25, 1.5]
    assert parse_values("n", [20, "30:40:10"], integer=True) == [20, 30, 40]
    assert parse_seeds(3) == [0, 1, 2] and parse_seeds("3", seed_base=10) == [10, 11, 12]
    assert parse_seeds("4,9") == [4, 9] and parse_seeds("5:7") == [5, 6, 7]


@pytest.mark.parametrize("m, word", [
    ({"w": "2:x"}, "w"), ({"w": "5:2"}, "w"), ({"layout": "tunnel"}, "layout"), ({"d": "-1", "layout": "one-door"}, "d"),
    ({"dt": "0"}, "dt"), ({"seeds": "0"}, "seeds"), ({"v_d": "abc"}, "v_d"), ({"colour": 3}, "colour"),
    ({"options": {"warp": 9}}, "warp"), ({"n": "2.5"}, "n_agents"),
])
def test_bad_grid_raises_value_error_naming_the_parameter(m, word):
    with pytest.raises(ValueError, match=word):
        SweepSpec([grid_from_mapping(m)]).tasks()


def test_grid_expands_and_keys_are_stable():
    tasks = tiny_tasks()
    assert len(tasks) == 6  # none w=4 (d dropped) ×2 seeds + one-door d=4 × w {4,6} × 2 seeds
    assert {t.layout for t in tasks} == {"none", "one-door"}
    assert all(t.d is None for t in tasks if t.layout == "none")
    assert len({t.key for t in tasks}) == 6
    again = tiny_tasks()
    assert [t.key for t in tasks] == [t.key for t in again]
    t = tasks[0]
    assert Task.from_dict(json.loads(json.dumps(t.to_dict()))).key == t.key
    other = tiny_tasks(options={"routing": "centre"})
    assert not {t.key for t in other} & {t.key for t in tasks}  # options are part of the key


def test_sweep_files_toml_and_json(tmp_path):
    (tmp_path / "s.toml").write_text(
        'seeds = 2\ndt = 5e-4\nn = 20\ntime_limit = 20\n[[grid]]\nlayout = ["one-door", "two-door"]\nd = "3:4"\n'
        'w = [6, 8]\n[[grid]]\nlayout = "none"\nw = "3:5"\n')
    spec, raw = load_spec(tmp_path / "s.toml")
    assert len(spec.tasks()) == 2 * 2 * 2 * 2 + 3 * 2
    (tmp_path / "s.json").write_text(json.dumps({**TINY, "store": "x.sqlite"}))
    spec, raw = load_spec(tmp_path / "s.json")
    assert {t.key for t in spec.tasks()} == {t.key for t in tiny_tasks()} and raw["store"] == "x.sqlite"
    (tmp_path / "bad.toml").write_text("seeds = [")
    with pytest.raises(ValueError, match="could not be parsed"):
        load_spec(tmp_path / "bad.toml")


# ------------------------------------------------------------------------------ executors
def test_local_executor_retries_the_task_of_a_dead_worker(local_run):
    assert (local_run["dir"] / "crashed").exists()  # a worker really died mid-task
    assert local_run["executor"].deaths == 1
    rep = local_run["report"]
    assert rep.complete and rep.ran == 6 and rep.failed == 0
    rows = local_run["rows"]
    assert len(rows) == 6 and all(r["status"] == "ok" and r["finished"] for r in rows)
    assert len({r["worker"] for r in rows}) >= 2


def test_serial_executor_gives_the_same_rows(local_run, tmp_path):
    with ResultStore(tmp_path / "s.sqlite") as s:
        run_sweep(tiny_tasks(), s, SerialExecutor(), progress=False)
        assert as_map(s.rows()) == as_map(local_run["rows"])


def test_dask_local_cluster_gives_exactly_the_local_rows(local_run, tmp_path, monkeypatch):
    from dask.distributed import Client, LocalCluster

    monkeypatch.setenv("EVACGYM_FAULT_DIR", str(tmp_path))  # one Dask worker dies mid-task too
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        with ResultStore(tmp_path / "d.sqlite") as s:
            rep = run_sweep(tiny_tasks(), s, DaskExecutor(client=client), progress=False)
            rows = s.rows()
    assert (tmp_path / "crashed").exists()
    assert rep.complete and len(rows) == 6
    assert as_map(rows) == as_map(local_run["rows"])


def test_make_executor_choices():
    assert isinstance(make_executor(0), BatchExecutor)
    assert isinstance(make_executor(3), LocalExecutor) and make_executor(3).workers == 3
    assert isinstance(make_executor(None, "tcp://127.0.0.1:1"), DaskExecutor)
    with pytest.raises(ValueError, match="workers"):
        make_executor(-1)


# ---------------------------------------------------------------------------------- store
def test_store_rejects_other_engine_version_or_dt_unless_asked(local_run, tmp_path):
    row = dict(local_run["rows"][0])
    p = tmp_path / "r.sqlite"
    with ResultStore(p) as s:
        assert s.put(row) and not s.put(row)  # a duplicate key is ignored
        assert s.engine_version == row["engine_version"] and s.dt == row["dt"]
        with pytest.raises(NotComparableError, match="engine_version"):
            s.put({**row, "key": "other-version", "engine_version": "9.9.9"})
        with pytest.raises(NotComparableError, match="dt"):
            s.put({**row, "key": "other-dt", "dt": 1e-4})
        with pytest.raises(NotComparableError, match="dt"):
            s.check_tasks(tiny_tasks(dt=1e-4))
        assert len(s) == 1 and not s.mixed
    with ResultStore(p, allow_mixed=True) as s:
        assert s.put({**row, "key": "other-version", "engine_version": "9.9.9"})
        assert s.put({**row, "key": "other-dt", "dt": 1e-4})
        assert len(s) == 3 and s.mixed
        assert len(s.rows(engine_version=row["engine_version"], dt=row["dt"])) == 1


def test_cli_refuses_another_dt_in_the_same_store(local_run):
    store = local_run["dir"] / "s.sqlite"
    cmd = [sys.executable, "-m", "evacgym.cli", "sweep", "--layout", "none", "--n", "20", "--dt", "1e-4",
           "--time-limit", "20", "--store", str(store), "--workers", "0", "--no-progress"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    lines = [ln for ln in p.stderr.strip().splitlines() if ln.strip()]
    assert "dt" in lines[-1] and "not comparable" in lines[-1] and "Traceback" not in p.stderr


def test_export_csv_and_parquet(local_run, tmp_path):
    import pandas as pd

    with ResultStore(local_run["dir"] / "s.sqlite", readonly=True) as s:
        csv_path = s.export(tmp_path / "runs.csv")
        pq_path = s.export(tmp_path / "runs.parquet")
        with pytest.raises(ValueError, match="csv or .parquet"):
            s.export(tmp_path / "runs.xlsx")
    a, b = pd.read_csv(csv_path), pd.read_parquet(pq_path)
    assert len(a) == len(b) == 6
    assert {"flow", "mean_inner_density", "mean_overlap", "p_block_exit", "seed", "dt", "engine_version"} <= set(b)
    assert sorted(a["flow"]) == pytest.approx(sorted(r["flow"] for r in local_run["rows"]))


def _count(path) -> int:
    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=5)
        try:
            return int(con.execute("SELECT COUNT(*) FROM runs").fetchone()[0])
        finally:
            con.close()
    except sqlite3.Error:
        return 0


def test_killed_sweep_resumes_with_every_row_exactly_once(tmp_path):
    store = tmp_path / "k.sqlite"
    grid = ["--layout", "one-door", "--w", "4,5,6", "--n", "25", "--seeds", "4", "--dt", "5e-4", "--time-limit", "20"]
    cmd = [sys.executable, "-m", "evacgym.cli", "sweep", *grid, "--workers", "1", "--store", str(store),
           "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    n = 0
    deadline = time.monotonic() + 150  # a guard against hanging, not a speed assertion
    while time.monotonic() < deadline and proc.poll() is None:
        n = _count(store) if store.exists() else 0
        if n >= 3:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its worker, mid-run
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL, "the sweep finished before it could be killed"
    with ResultStore(store, readonly=True) as s:
        before = {r["key"]: r for r in s.rows()}
    assert 3 <= len(before) < 12
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert f"{len(before)} already in the store" in p.stdout
    expected = {t.key for t in SweepSpec([grid_from_mapping(
        {"layout": "one-door", "w": "4,5,6", "n": 25, "seeds": 4, "dt": 5e-4, "time_limit": 20})]).tasks()}
    con = sqlite3.connect(store)
    keys = [k for (k,) in con.execute("SELECT key FROM runs")]
    con.close()
    assert len(keys) == 12 and set(keys) == expected  # every row, once
    with ResultStore(store, readonly=True) as s:
        after = {r["key"]: r for r in s.rows()}
    assert all(after[k] == before[k] for k in before)  # nothing written before the kill was lost or changed


# ---------------------------------------------------------------------------- grid search
def test_grid_search_returns_the_best_mean_flow_with_ci():
    from evacgym.runs.grid_search import grid_search

    res = grid_search("one-door", d=[4], w=[4, 6], n_agents=20, seeds=2, dt=5e-4, time_limit=20, workers=0)
    assert len(res.table) == 2 and res.n_seeds == 2
    best = max(res.table, key=lambda p: p["J"])
    assert (res.best_d, res.best_w) == (best["d"], best["w"]) and res.best_J == best["J"]
    assert res.ci_low < res.best_J < res.ci_high
    assert (res.best_d, res.best_w) in res.contenders
    assert "best d=4" in res.line()
    with pytest.raises(ValueError, match="layout"):
        grid_search("tunnel")


def test_run_task_row_has_every_measurement():
    row = run_task(tiny_tasks()[-1])
    for k in ("flow", "finished", "evacuated", "t_e", "mean_inner_density", "mean_overlap", "p_block_exit",
              "p_block_vestibule_door", "steps", "agent_steps", "wall_time_s", "engine_version", "dt", "seed",
              "layout", "d", "w", "v_d", "n_agents", "summary"):
        assert k in row
    assert json.loads(row["summary"])["flow"] == row["flow"]


def test_rows_carry_the_accuracy_guard_and_old_stores_gain_its_columns(tmp_path):
    import sqlite3 as _sq

    from evacgym.runs.store import COLUMNS, ResultStore
    from evacgym.runs.sweep import Task, run_task

    good = run_task(Task(layout="none", d=None, w=4.0, v_d=6.0, n_agents=200, seed=1, dt=1e-3, time_limit=2.0))
    coarse = run_task(Task(layout="none", d=None, w=4.0, v_d=6.0, n_agents=10, seed=1, dt=1e-2, time_limit=2.0))
    assert good["validated"] is True and good["max_step_m"] > 0
    assert coarse["validated"] is False and coarse["validation"]
    path = tmp_path / "old.sqlite"
    con = _sq.connect(path)  # a store of the schema before the guard
    old = {k: v for k, v in COLUMNS.items() if k not in ("validated", "max_step_m", "validation")}
    con.execute(f"CREATE TABLE runs ({', '.join(f'{k} {v}' for k, v in old.items())})")
    con.commit()
    con.close()
    with ResultStore(path) as st:
        st.put(good)
        (row,) = st.rows()
    assert row["validated"] is True and row["max_step_m"] == good["max_step_m"]
    assert row["validation_scheme"] == 2  # stamped by the store: "ok" includes the domain check
