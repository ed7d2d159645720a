"""Scene families in the runs layer: sweeps name axes by schema parameter, the store keys a scene by
family and canonical parameters and keeps blocking probabilities per site kind; a sweep store that
main wrote at commit 0e2b29c (engine 0.2.0, before scene families) opens, migrates in place and is
reproduced row for row with engine 0.2.0's numerics, and a compare JSON of engine 0.3.0 is
reproduced."""

from __future__ import annotations

import dataclasses
import json
import shutil
import sqlite3
from pathlib import Path

import pytest

from evacgym import ENGINE_VERSION
from evacgym.cli import main
from evacgym.runs.store import DETERMINISTIC_COLUMNS, ResultStore
from evacgym.runs.sweep import Grid, SweepSpec, Task, run_sweep
from evacgym.sfm import register_family
from evacgym.sfm.families import unregister_family
from pillar_family import PILLAR

DATA = Path(__file__).parents[1] / "data"
OLD_STORE = DATA / "store_main_0e2b29c.sqlite"
#: Written by engine 0.3.0 (package 0.4.0) with ``evacgym compare --out OUT`` and ``OLD_CMP`` plus
#: ``--reading none --door-reading none`` (the path replaced by ``OUT``). The fixture written by main at
#: 0e2b29c (engine 0.2.0) is in git history; engine 0.3.0 changed the split integrator's default.
OLD_COMPARE = DATA / "compare_engine_0_3.json"
#: The commands that wrote the fixtures (store: the sweep, on commit 0e2b29c; JSON: compare).
OLD_SWEEP = ["--layout", "none,one-door,two-door", "--d", "3,4", "--w", "5,8", "--n", "20", "--seeds", "2",
             "--time-limit", "30", "--dt", "5e-4", "--workers", "0", "--no-progress"]
OLD_CMP = ["--part", "design", "--layout", "one-door", "--n-agents", "20", "--dt", "5e-4", "--time-limit", "30",
           "--k", "1", "--seed-pool", "6", "--budgets", "0.1", "--searcher-seeds", "1", "--reeval-seeds", "2",
           "--reference-seeds", "1", "--batch", "2", "--workers", "0", "--no-progress"]


@pytest.fixture
def pillar():
    register_family(PILLAR)
    yield PILLAR
    unregister_family(PILLAR.name)


def test_sweep_names_axes_by_schema_parameter(pillar, tmp_path, capsys):
    store = tmp_path / "s.sqlite"
    argv = ["sweep", "--family", "pillar-test", "--param", "radius=0.3,0.6", "--param", "offset=0:1", "--n", "20",
            "--seeds", "2", "--time-limit", "30", "--workers", "0", "--no-progress", "--store", str(store)]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "8 run now" in out and "distance=2.5 offset=1 radius=0.6" in out
    with ResultStore(store, readonly=True) as st:
        rows = st.rows()
    designs = {json.dumps(json.loads(r["design"]), sort_keys=True) for r in rows}
    assert len(rows) == 8 and len(designs) == 4
    assert all(json.loads(r["p_block"]) == {"exit": r["p_block_exit"]} for r in rows)
    assert main(argv) == 0 and "8 already in the store" in capsys.readouterr().out  # resumes by key
    with pytest.raises(ValueError, match="has no parameter"):
        Grid(layouts=["pillar-test"], params={"height": [1.0]}).tasks()
    assert main(["sweep", "--dry-run", "--family", "pillar-test", "--param", "radius=5", "--store",
                 str(tmp_path / "x.sqlite")]) == 2
    err = capsys.readouterr().err
    assert "--param" in err and "radius must be in [0.2, 0.8] m" in err


def test_task_keys_of_the_paper_families_are_unchanged():
    """A paper task's key does not depend on the new design field (old stores keep their rows)."""
    t = Task(layout="one-door", d=4.0, w=6.0, v_d=6.0, n_agents=20, seed=0, dt=5e-4, time_limit=30.0,
             engine_version="0.2.0")
    assert "design" not in t.to_dict() and t.design_json is None
    with sqlite3.connect(OLD_STORE) as con:
        keys = {r[0] for r in con.execute("SELECT key FROM runs")}
    spec = SweepSpec([Grid(layouts=["none", "one-door", "two-door"], d=[3.0, 4.0], w=[5.0, 8.0], n_agents=[20],
                           seeds=[0, 1], dt=[5e-4], time_limit=30.0)])
    # the fixture's rows are engine 0.2.0's; today's tasks say today's engine version (never mixed)
    assert {t.engine_version for t in spec.tasks()} == {ENGINE_VERSION} != {"0.2.0"}
    assert {dataclasses.replace(t, engine_version="0.2.0").key for t in spec.tasks()} == keys


def test_a_store_from_main_migrates_in_place_and_is_reproduced_row_for_row(tmp_path, capsys):
    old = tmp_path / "old.sqlite"
    shutil.copy(OLD_STORE, old)
    with sqlite3.connect(old) as con:
        cols = {r[1] for r in con.execute("PRAGMA table_info(runs)")}
    assert "design" not in cols and "p_block" not in cols
    with ResultStore(old) as st:  # opening for writing migrates
        migrated = {r["key"]: r for r in st.rows()}
    assert len(migrated) == 18
    for r in migrated.values():
        assert json.loads(r["p_block"]) == json.loads(r["summary"])["p_block"] and r["design"] is None
    # the same sweep on today's engine (0.3.0) is refused by the old store: versions are never mixed
    assert main(["sweep", *OLD_SWEEP, "--store", str(old)]) == 2
    assert "engine_version" in capsys.readouterr().err
    # engine 0.2.0's default numerics, given as options, reproduce its rows number for number
    new = tmp_path / "new.sqlite"
    old_numerics = ["--option", "far_every=1", "--option", "far_list=false", "--option", "social_exp=libm"]
    assert main(["sweep", *OLD_SWEEP, *old_numerics, "--store", str(new)]) == 0
    with ResultStore(new, readonly=True) as st:
        fresh = {(r["layout"], r["d"], r["w"], r["seed"]): r for r in st.rows()}
    migrated = {(r["layout"], r["d"], r["w"], r["seed"]): r for r in migrated.values()}
    assert fresh.keys() == migrated.keys() and {r["engine_version"] for r in fresh.values()} == {ENGINE_VERSION}
    # the key, the version and the options differ by construction, the engine's source hash with any
    # edit; the numbers must not. The validation label changed meaning (scheme 2: N = 20 is outside
    # the validated domain): old rows keep their label.
    skip = {"key", "engine_version", "options", "engine_source", "validated", "validation", "validation_scheme",
            "summary"}
    label = ("validated", "validation", "options")
    for k, r in fresh.items():
        assert {c: r[c] for c in DETERMINISTIC_COLUMNS if c not in skip} == \
               {c: migrated[k][c] for c in DETERMINISTIC_COLUMNS if c not in skip}, k
        new_s, old_s = json.loads(r["summary"]), json.loads(migrated[k]["summary"])
        assert {x: v for x, v in new_s.items() if x not in label} == {x: v for x, v in old_s.items() if x not in label}
        assert migrated[k]["validation_scheme"] is None and r["validation_scheme"] == 2
        assert (migrated[k]["validation"], r["validation"]) in {("ok", "extrapolated")} or not r["validated"]


# compare options added since OLD_COMPARE was written, with their defaults (the door schedule search)
ADDED_SINCE = {"door_schedule_trials": 60, "door_schedule_max_delay": None}


def _strip(x):
    if isinstance(x, dict):
        return {k: _strip(v) for k, v in x.items() if k not in ("wall_s", "out", "command")}
    if isinstance(x, list):
        return [_strip(v) for v in x]
    return x


def test_a_compare_json_from_main_is_reproduced(tmp_path):
    # The fixture ran the engine's options (package 0.3.0 made the paper's reading compare's default on
    # the paper's layouts: --reading none keeps them).
    out = tmp_path / "cmp"
    assert main(["compare", "--out", str(out), *OLD_CMP, "--reading", "none", "--door-reading", "none"]) == 0
    new = json.loads((out / "compare.json").read_text())
    old = json.loads(OLD_COMPARE.read_text())
    assert (new["config"]["args"]["reading"], new["config"]["args"]["door_reading"]) == ("none", "none")
    assert "reading" not in new["design"]["one-door"]["problem"]
    # options added after the fixture was written appear in the new config at their defaults, and only there
    added = set(new["config"]["args"]) - set(old["config"]["args"])
    assert added <= set(ADDED_SINCE), added - set(ADDED_SINCE)
    assert {k: new["config"]["args"][k] for k in added} == {k: ADDED_SINCE[k] for k in added}
    for k in added:
        del new["config"]["args"][k]
    assert _strip(new) == _strip(old)
