"""evacgym calibrate, strict and safe: the targets CSV schema, targets a layout cannot have, the run
store (atomic lines, torn last line, claims shared by concurrent calibrations), symlinks out of the
output folder, checks before any simulation, and Dask runs equal to local ones."""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import threading
import warnings

import numpy as np
import pytest

from evacgym.cli import main
from evacgym.studies.calibrate.study import Calibrator, SearchSpace, Target, load_targets
from evacgym.sfm.readings import READINGS

ROOT = pathlib.Path(__file__).resolve().parents[2]

HEADER = "scene,observable,value,uncertainty\n"


def _csv(tmp_path, text, name="t.csv", encoding="utf-8"):
    p = tmp_path / name
    p.write_bytes(text.encode(encoding))
    return p


# ------------------------------------------------------------------------------- targets CSV
@pytest.mark.parametrize("body, line, column, what", [
    ("none,flow,6,5,0.65\n", 2, "column 5", "decimal comma"),  # 6.5 ± 0.65 with a decimal comma
    ("none,flow,6.5\n", 2, "column uncertainty", "missing"),
    ("none,flow,6.5,0.65\nnone,flow,6.5,0.65\n", 3, "columns scene, observable", "duplicates line 2"),
    ("none,flow,6.5,0.65\none-door:4:6,flow,11,1.1\nnone:4,flow,7,0.7\n", 4, "columns scene, observable",
     "conflicts with line 2"),
    ("none,flow,six,0.65\n", 2, "column value", "expected a number"),
    ("none,flow,6.5,0\n", 2, "column uncertainty", "> 0"),
    ("none,flow,6.5,0.65\n\none-door:4:6,speed,1,1\n", 4, "column observable", "speed"),
    ("one-door:4,flow,6.5,0.65\n", 2, "column scene", "d and w"),
    ("none,flow,6.5,0.65,most\n", 2, "column kind", "eq, le or ge"),
])
def test_bad_rows_are_one_line_errors_naming_line_and_column(tmp_path, body, line, column, what):
    header = HEADER if "most" not in body else "scene,observable,value,uncertainty,kind\n"
    p = _csv(tmp_path, header + body)
    with pytest.raises(ValueError) as exc:
        load_targets(str(p))
    msg = str(exc.value)
    assert "\n" not in msg and f"t.csv line {line}, {column}" in msg and what in msg


def test_header_errors_and_bom(tmp_path):
    with pytest.raises(ValueError, match=r"line 1 \(header\), column 5: unknown column 'weight'"):
        load_targets(str(_csv(tmp_path, "scene,observable,value,uncertainty,weight\nnone,flow,6.5,0.65,1\n")))
    with pytest.raises(ValueError, match=r"line 1 \(header\): missing column\(s\) uncertainty"):
        load_targets(str(_csv(tmp_path, "scene,observable,value\nnone,flow,6.5\n")))
    # a UTF-8 byte-order mark (Excel's "CSV UTF-8") is not part of the first column's name
    p = _csv(tmp_path, "\ufeff" + HEADER + "none,flow,6.5,0.65\none-door:4:6,p_block_exit,0.2,0.1\n")
    assert p.read_bytes().startswith(b"\xef\xbb\xbf")
    tg = load_targets(str(p))
    assert [(t.scene, t.observable, t.value, t.uncertainty) for t in tg] == [
        ("none", "flow", 6.5, 0.65), ("one-door:4:6", "p_block_exit", 0.2, 0.1)]
    # optional columns in any order, quoted fields, blank kind = eq
    p = _csv(tmp_path, 'note,uncertainty,value,observable,scene,kind\n"J, no vestibule",0.65,6.5,flow,none,\n')
    (t,) = load_targets(str(p))
    assert (t.scene, t.value, t.uncertainty, t.kind, t.note) == ("none", 6.5, 0.65, "eq", "J, no vestibule")


@pytest.mark.parametrize("scene, observable", [("none", "mean_inner_density"), ("none", "p_block_vestibule_door"),
                                               ("one-door:4:6", "p_block_inside_vestibule")])
def test_targets_a_layout_cannot_have_are_refused(tmp_path, scene, observable):
    with pytest.raises(ValueError, match=f"not defined for layout '{scene.split(':')[0]}'"):
        Target(scene, observable, 1.0, 0.5)
    p = _csv(tmp_path, HEADER + f"none,flow,6.5,0.65\n{scene},{observable},2.5,0.5\n")
    with pytest.raises(ValueError, match="t.csv line 3, column observable: .*not defined"):
        load_targets(str(p))


def test_bare_room_density_target_fails_before_any_run(tmp_path, capsys):
    p = _csv(tmp_path, HEADER + "none,mean_inner_density,2.5,0.5\n")
    out = tmp_path / "cal"
    rc = main(["calibrate", "--targets", str(p), "--budget", "0", "--final-seeds", "1", "--compare", "",
               "--sens-seeds", "0", "--n", "5", "--time-limit", "1", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "line 2, column observable" in err and len(err.strip().splitlines()) == 1
    assert not (out / "runs.jsonl").exists()


# ------------------------------------------------------------------------------- the run store
def _fake(calls=None, sleep=0.0):
    """A fake engine: flow = 10 − 4 |κ_w,exit − 0.3| + seed noise."""

    def runner(reading, scenes, seeds):
        if calls is not None:
            calls.append(len(seeds))
        if sleep:
            threading.Event().wait(sleep)
        x = reading.kappa_w_exit
        return [{"status": "ok", "finished": True, "flow": 10 - 4 * abs(x - 0.3) + 0.3 * np.sin(7.0 * k),
                 "mean_inner_density": None, "mean_overlap": None, "p_block_exit": None,
                 "p_block_vestibule_door": None, "p_block_inside_vestibule": None} for k in seeds]

    return runner


def _cal(out, runner, **kw):
    return Calibrator([Target("none", "flow", 10.0, 0.5)], READINGS["spec"],
                      SearchSpace(continuous=(("kappa_w_exit", 0.0, 1.0),)), out, runner=runner,
                      log=kw.pop("log", lambda s: None), poll_s=0.02, **kw)


def _lines(out):
    return (out / "runs.jsonl").read_bytes().split(b"\n")


def test_torn_last_line_is_cut_and_its_run_redone(tmp_path):
    r = READINGS["spec"]
    cal = _cal(tmp_path, _fake())
    cal.runs(r, [0, 1, 2])
    whole = _lines(tmp_path)
    assert whole[-1] == b"" and len(whole) == 4
    torn = b"\n".join(whole[:2]) + b"\n" + whole[2][: len(whole[2]) // 2]  # seed 2's line half written
    (tmp_path / "runs.jsonl").write_bytes(torn)
    calls = []
    with pytest.warns(RuntimeWarning, match="torn last line"):
        cal2 = _cal(tmp_path, _fake(calls))
    assert len(cal2.cache) == 2
    res = cal2.runs(r, [0, 1, 2, 3])
    assert calls == [2] and cal2.simulated == 2  # seed 2 again and the new seed 3
    rows = [json.loads(x) for x in _lines(tmp_path) if x]
    assert sorted(x["seed"] for x in rows) == [0, 1, 2, 3]  # each line whole, each run once
    assert [x["flow"] for x in res["none"][:3]] == [x["flow"] for x in cal.runs(r, [0, 1, 2])["none"]]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cal3 = _cal(tmp_path, _fake(calls))
    cal3.runs(r, [0, 1, 2, 3])
    assert cal3.simulated == 0


def test_a_torn_tail_written_meanwhile_is_cut_before_the_next_append(tmp_path):
    r = READINGS["spec"]
    cal = _cal(tmp_path, _fake())
    cal.runs(r, [0])
    with open(tmp_path / "runs.jsonl", "ab") as f:
        f.write(b'{"key": "x", "sce')  # another writer died mid-line after this calibrator opened the store
    with pytest.warns(RuntimeWarning, match="torn"):
        cal.runs(r, [0, 1])
    rows = [json.loads(x) for x in _lines(tmp_path) if x]
    assert [x["seed"] for x in rows] == [0, 1]


def test_two_concurrent_calibrations_share_the_work(tmp_path):
    """Two calibrations of the same search on one folder: every run stored once, simulated once,
    and both reach the same trials."""
    cals = [_cal(tmp_path, _fake(sleep=0.01)) for _ in range(2)]
    results: list = [None, None]

    def go(i):
        results[i] = cals[i].search(budget=8, seeds=2, max_seeds=6, searcher="tpe", seed=3)

    th = [threading.Thread(target=go, args=(i,)) for i in range(2)]
    for t in th:
        t.start()
    for t in th:
        t.join(timeout=120)
    assert not any(t.is_alive() for t in th)
    rows = [json.loads(x) for x in _lines(tmp_path) if x]
    keys = [x["key"] for x in rows]
    assert len(keys) == len(set(keys)) == cals[0].simulated + cals[1].simulated
    assert [t["chi2"] for t in results[0]["trials"]] == [t["chi2"] for t in results[1]["trials"]]
    assert json.loads((tmp_path / "claims.json").read_text()) == {}  # all released


_TWO_PROC = """
import json, sys
sys.path.insert(0, {tests!r})
from test_calibrate_inputs import _cal, _fake
cal = _cal(sys.argv[1], _fake(sleep=0.02))
res = cal.search(budget=6, seeds=2, max_seeds=4, searcher="tpe", seed=3)
print(json.dumps({{"simulated": cal.simulated, "chi2": [t["chi2"] for t in res["trials"]]}}))
"""


def test_two_calibrate_processes_on_one_folder_store_each_run_once(tmp_path):
    import pathlib
    import sys

    import evacgym

    script = tmp_path / "cal.py"
    script.write_text(_TWO_PROC.format(tests=str(pathlib.Path(__file__).parent)))
    env = dict(os.environ, PYTHONPATH=str(pathlib.Path(evacgym.__file__).parent.parent))
    out = tmp_path / "cal"
    procs = [subprocess.Popen([sys.executable, str(script), str(out)], stdout=subprocess.PIPE, env=env, text=True)
             for _ in range(2)]
    res = [json.loads(p.communicate(timeout=120)[0].strip().splitlines()[-1]) for p in procs]
    assert all(p.returncode == 0 for p in procs)
    keys = [json.loads(x)["key"] for x in _lines(out) if x]
    assert len(keys) == len(set(keys)) == res[0]["simulated"] + res[1]["simulated"]
    assert res[0]["chi2"] == res[1]["chi2"]


def test_a_live_claim_is_waited_for_and_a_dead_one_taken_over(tmp_path):
    r = READINGS["spec"]
    a = _cal(tmp_path, _fake())
    waiting = threading.Event()
    b = _cal(tmp_path, _fake(), log=lambda s: waiting.set() if "waiting" in s else None)
    keys = [a._key(r, "none", k) for k in (0, 1)]
    mine, taken = a._claim(keys)
    assert mine == keys and taken == []
    out: dict = {}
    th = threading.Thread(target=lambda: out.setdefault("res", b.runs(r, [0, 1])))
    th.start()
    assert waiting.wait(timeout=30)  # b found a's claims and waits
    assert b.simulated == 0
    a.runs(r, [0, 1])
    th.join(timeout=30)
    assert not th.is_alive() and b.simulated == 0 and b.by_other == 2 and a.simulated == 2
    # a claim of a process that is gone is stale: taken over
    dead = subprocess.Popen(["true"])
    dead.wait()
    key = a._key(r, "none", 2)
    claims = {key: [a.owner[0], dead.pid, "gone"]}
    (tmp_path / "claims.json").write_text(json.dumps(claims))
    c = _cal(tmp_path, _fake())
    c.runs(r, [2])
    assert c.simulated == 1


# ------------------------------------------------------------------------------- symlinks
def test_a_store_symlinked_out_of_the_folder_is_refused(tmp_path):
    out = tmp_path / "cal"
    out.mkdir()
    foreign = tmp_path / "foreign.jsonl"
    foreign.write_text("precious\n")
    (out / "runs.jsonl").symlink_to(foreign)
    with pytest.raises(ValueError, match="outside the output folder") as exc:
        _cal(out, _fake()).runs(READINGS["spec"], [0])
    assert "\n" not in str(exc.value)
    assert foreign.read_text() == "precious\n"
    # a link that stays inside the folder is fine
    (out / "runs.jsonl").unlink()
    (out / "store").mkdir()
    (out / "runs.jsonl").symlink_to(out / "store" / "runs.jsonl")
    _cal(out, _fake()).runs(READINGS["spec"], [0])
    assert len((out / "store" / "runs.jsonl").read_text().splitlines()) == 1


@pytest.mark.parametrize("name", ["runs.jsonl", "readings", "calibration.json"])
def test_cli_refuses_links_out_of_the_folder_before_any_run(tmp_path, capsys, name):
    out = tmp_path / "cal"
    out.mkdir()
    foreign = tmp_path / "elsewhere"
    if name == "readings":
        foreign.mkdir()
    else:
        foreign.write_text("precious\n")
    (out / name).symlink_to(foreign)
    rc = main(["calibrate", "--budget", "0", "--final-seeds", "1", "--compare", "", "--sens-seeds", "0",
               "--n", "5", "--time-limit", "1", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "outside the output folder" in err and len(err.strip().splitlines()) == 1
    assert (foreign.is_dir() and not any(foreign.iterdir())) or foreign.read_text() == "precious\n"
    assert not (out / "runs.jsonl").exists() or name == "runs.jsonl"


# ------------------------------------------------------------------------------- checks before runs
@pytest.mark.parametrize("extra, what", [
    (["--compare", "spec,nosuch"], "--compare 'nosuch'"),
    (["--dt", "0"], "--dt"),
    (["--integrator", "euler"], "--integrator"),
    (["--vd", "-1"], "--vd"),
    (["--name", ""], "name"),
    (["--scheduler", " "], "--scheduler"),
])
def test_arguments_are_checked_before_any_run(tmp_path, capsys, extra, what):
    out = tmp_path / "cal"
    rc = main(["calibrate", "--option", "kappa_w_exit=0:1", "--searcher", "grid", "--grid-points", "2",
               "--budget", "2", "--seeds", "1", "--max-seeds", "1", "--final-seeds", "1", "--sens-seeds", "0",
               "--n", "5", "--time-limit", "1", "--out", str(out), *extra])
    err = capsys.readouterr().err
    assert rc == 2 and what in err and len(err.strip().splitlines()) == 1
    assert not (out / "runs.jsonl").exists()


def test_an_unwritable_output_is_found_before_any_run(tmp_path, capsys):
    out = tmp_path / "cal"
    (out / "calibration.md").mkdir(parents=True)  # a folder where the report goes
    rc = main(["calibrate", "--budget", "0", "--final-seeds", "1", "--compare", "", "--sens-seeds", "0",
               "--n", "5", "--time-limit", "1", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "calibration.md" in err and "folder" in err
    assert not (out / "runs.jsonl").exists()


# ------------------------------------------------------------------------------- Dask
def test_dask_runs_equal_local_runs(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    from evacgym.runs.executors import DaskExecutor

    targets = [Target("none", "flow", 3.0, 0.5), Target("one-door:4:6", "mean_inner_density", 0.5, 0.1)]
    reading = READINGS["paper-literal"].replace(name="x", kappa_w_exit=0.5)
    kw = dict(n_agents=8, time_limit=8.0, log=lambda s: None)
    local = Calibrator(targets, reading, SearchSpace(), tmp_path / "local", **kw).evaluate(reading, 2)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        cal = Calibrator(targets, reading, SearchSpace(), tmp_path / "dask", executor=DaskExecutor(client=client), **kw)
        remote = cal.evaluate(reading, 2)
    assert cal.simulated == 4
    assert remote["chi2"] == local["chi2"] and np.isfinite(local["chi2"])
    assert remote["stats"] == local["stats"]
    rows = {p: sorted(((json.loads(x)["key"], json.dumps({k: v for k, v in json.loads(x).items()}, sort_keys=True))
                       for x in (tmp_path / p / "runs.jsonl").read_text().splitlines()))
            for p in ("local", "dask")}
    assert rows["local"] == rows["dask"]


# --------------------------------------------------------------------------- engine versions
def test_runs_of_another_engine_version_are_never_reused(tmp_path, monkeypatch):
    """The run key hashes the engine version (engine 0.2.0's stores, written before it did, keep their
    keys under 0.2.0 only): a store resumed under another engine simulates every run anew."""
    import evacgym

    from evacgym.studies.calibrate.study import UNKEYED_ENGINE

    first = json.loads((ROOT / "docs/fidelity/landscape/spec/runs.jsonl").read_text().splitlines()[0])
    cal = Calibrator([Target("none", "flow", 6.0, 0.5)], READINGS["spec"], SearchSpace(), tmp_path,
                     runner=_fake(), log=lambda s: None, n_agents=first["n_agents"], time_limit=first["time_limit"])
    monkeypatch.setattr(evacgym, "ENGINE_VERSION", UNKEYED_ENGINE)
    assert cal._key(READINGS["spec"], first["scene"], first["seed"]) == first["key"]  # the committed 0.2.0 row
    old = cal._key(READINGS["spec"], "none", 0)
    monkeypatch.setattr(evacgym, "ENGINE_VERSION", "0.3.0")
    assert cal._key(READINGS["spec"], first["scene"], first["seed"]) != first["key"]
    assert cal._key(READINGS["spec"], "none", 0) != old
    # a store of 0.2.0 runs, resumed under 0.3.0: its runs are simulated again, and say their version
    calls: list = []
    monkeypatch.setattr(evacgym, "ENGINE_VERSION", UNKEYED_ENGINE)
    _cal(tmp_path, _fake(calls)).runs(READINGS["spec"], [0, 1])
    monkeypatch.setattr(evacgym, "ENGINE_VERSION", "0.3.0")
    c = _cal(tmp_path, _fake(calls))
    c.runs(READINGS["spec"], [0, 1])
    assert c.simulated == 2 and calls == [2, 2]
    versions = [json.loads(x)["engine_version"] for x in _lines(tmp_path) if x]
    assert versions == [UNKEYED_ENGINE] * 2 + ["0.3.0"] * 2
