"""Every bad input gets a clear one-line error: the CLI (simulate, sweep), the results store, the
output files' mode, concurrent sweeps sharing one store, and the Pedestrians env's inputs."""

from __future__ import annotations

import os
import sqlite3
import stat
import subprocess
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import warnings

import pytest

from evacgym import _fileio
from evacgym.cli import main
from evacgym.runs.store import ResultStore, claim_task
from evacgym.runs.sweep import SweepSpec, grid_from_mapping, run_sweep
from evacgym.runs.executors import SerialExecutor

REPO = Path(__file__).resolve().parents[2]
SMALL = ["--n", "20", "--dt", "5e-4", "--time-limit", "5"]
SWEEP = ["sweep", "--n", "20", "--dt", "5e-4", "--time-limit", "5", "--no-progress", "--workers", "0", "--table", "0"]


from cli_helpers import Ran, cli  # noqa: E402,F401  (shared with the other CLI tests)


def one_line_error(p: Ran, code: int | tuple[int, ...], *words: str) -> str:
    codes = (code,) if isinstance(code, int) else code
    assert p.returncode in codes, (p.returncode, p.stderr)
    assert "Traceback" not in p.stderr, p.stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.strip() and not ln.startswith("sweep:")]
    assert len(lines) == 1, p.stderr
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


# ----------------------------------------------------------------------------------- simulate
@pytest.mark.parametrize("args, code, words", [
    (["--dt", "0.05"], 1, ["simulation failed", "dt = 0.05"]),
    (["--vd", "20", "--time-limit", "300"], 1, ["simulation failed", "overlap"]),
    (["--seed", str(2**63)], 2, ["--seed", "2**63" if False else "9223372036854775807"]),
    (["--seed", "-1"], 2, ["--seed"]),
    (["--fps", "0"], 2, ["--fps"]),
    (["--vd", "nan"], 2, ["--vd"]),
    (["--time-limit", "inf"], 2, ["--time-limit"]),
])
def test_simulate_bad_runs_and_inputs_are_one_line(args, code, words):
    base = [a for a in SMALL if True]
    if "--time-limit" in args:
        i = base.index("--time-limit")
        del base[i:i + 2]
    if "--dt" in args:
        i = base.index("--dt")
        del base[i:i + 2]
    one_line_error(cli(["simulate", *base, *args]), code, *words)


def test_simulate_checks_the_trajectory_path_before_the_run(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    p = cli(["simulate", *SMALL, "--trajectory", str(blocker / "run.sqlite")])
    one_line_error(p, 2, "--trajectory", "a file is in the way")
    assert p.stdout == ""  # nothing ran (no table printed)
    (tmp_path / "dir.sqlite").mkdir()
    one_line_error(cli(["simulate", *SMALL, "--trajectory", str(tmp_path / "dir.sqlite")]), 2, "is a folder")
    ro = tmp_path / "ro.sqlite"
    ro.write_text("")
    ro.chmod(0o444)
    one_line_error(cli(["simulate", *SMALL, "--trajectory", str(ro)]), 2, "read-only")


# ------------------------------------------------------------------------------------- sweep
def test_sweep_store_errors_are_one_line(tmp_path):
    (tmp_path / "folder.sqlite").mkdir()
    one_line_error(cli([*SWEEP, "--store", "folder.sqlite"], cwd=tmp_path), 2, "--store", "folder")
    (tmp_path / "corrupt.sqlite").write_bytes(b"this is not sqlite" * 100)
    one_line_error(cli([*SWEEP, "--store", "corrupt.sqlite"], cwd=tmp_path), 2, "corrupt")
    (tmp_path / "blocker").write_text("x")
    one_line_error(cli([*SWEEP, "--store", "blocker/s.sqlite"], cwd=tmp_path), 2, "--store", "in the way")
    one_line_error(cli([*SWEEP, "--store", "ok.sqlite", "--export", "blocker/x.csv"], cwd=tmp_path), 2, "--export")
    one_line_error(cli([*SWEEP, "--store", "ok.sqlite", "--export", "x.txt"], cwd=tmp_path), 2, "--export")
    assert not (tmp_path / "ok.sqlite").exists()  # the export path was checked before anything ran


def test_read_only_store_serves_complete_sweeps_and_refuses_to_run(tmp_path):
    assert cli([*SWEEP, "--store", "s.sqlite", "--seeds", "2"], cwd=tmp_path).returncode == 0
    (tmp_path / "s.sqlite").chmod(0o444)
    for extra in ("s.sqlite-wal", "s.sqlite-shm"):
        if (tmp_path / extra).exists():
            (tmp_path / extra).unlink()
    p = cli([*SWEEP, "--store", "s.sqlite", "--seeds", "2"], cwd=tmp_path)  # every row is there
    assert p.returncode == 0 and "2 already in the store, 0 run now" in p.stdout, p.stderr
    one_line_error(cli([*SWEEP, "--store", "s.sqlite", "--seeds", "3"], cwd=tmp_path), 2, "read-only", "1 of the 3")
    p = cli([*SWEEP, "--store", "s.sqlite", "--seeds", "3", "--dry-run"], cwd=tmp_path)
    assert p.returncode == 0 and "1 to run" in p.stdout


def test_full_disk_during_a_sweep_is_one_line(tmp_path, monkeypatch, capsys):
    def full(self, row):
        raise sqlite3.OperationalError("database or disk is full")

    monkeypatch.setattr(ResultStore, "put", full)
    monkeypatch.chdir(tmp_path)
    assert main([*SWEEP, "--store", "s.sqlite", "--seeds", "1"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == "evacgym sweep: error: database or disk is full"


@pytest.mark.parametrize("args, words", [
    (["--seeds", "3000000", "--dry-run"], ["3000000 tasks", "--max-tasks"]),
    (["--seeds", f"{2**63},1"], ["seeds", "2**63 - 1"]),
    (["--seeds", "3", "--seed-base", str(2**63 - 2)], ["seeds", "2**63 - 1"]),
    (["--option", "parallel=yes"], ["parallel", "true or false"]),
    (["--option", "kappa_w=nan"], ["kappa_w", "finite"]),
    (["--option", "routing=bogus"], ["routing"]),
    (["--option", "sample_interval=-1"], ["sample_interval"]),
    (["--option", "warp=9"], ["warp"]),
])
def test_sweep_inputs_are_checked_before_anything_runs(tmp_path, args, words):
    p = cli([*SWEEP, "--store", "s.sqlite", *args], cwd=tmp_path)
    one_line_error(p, 2, *words)
    if (tmp_path / "s.sqlite").exists():
        with ResultStore(tmp_path / "s.sqlite", readonly=True) as s:
            assert len(s) == 0


def test_plan_cap_can_be_raised(tmp_path):
    p = cli([*SWEEP, "--store", "s.sqlite", "--seeds", "30", "--max-tasks", "10", "--dry-run"], cwd=tmp_path)
    one_line_error(p, 2, "30 tasks", "cap of 10")
    p = cli([*SWEEP, "--store", "s.sqlite", "--seeds", "30", "--max-tasks", "30", "--dry-run"], cwd=tmp_path)
    assert p.returncode == 0 and "30 to run" in p.stdout


def test_strict_boolean_options_are_accepted(tmp_path):
    from evacgym.runs.sweep import check_options

    assert check_options({"parallel": "true"}) == {"parallel": True}
    assert check_options({"parallel": 0}) == {"parallel": False}
    for bad in ("yes", "on", 2, "TRUE!"):
        with pytest.raises(ValueError, match="parallel"):
            check_options({"parallel": bad})


# -------------------------------------------------------------------------- concurrent sweeps
def _tiny(n_seeds: int):
    return SweepSpec([grid_from_mapping({"layout": "none", "n": 20, "seeds": n_seeds, "dt": 5e-4,
                                         "time_limit": 5})]).tasks()


def test_two_processes_share_one_store(tmp_path):
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(REPO)!r})
        from evacgym.cli import main
        sys.exit(main(["sweep", "--layout", "none,one-door", "--w", "4,6", "--n", "20", "--dt", "5e-4",
                       "--time-limit", "8", "--seeds", "8", "--store", "s.sqlite", "--workers", "0",
                       "--no-progress", "--table", "0"]))
    """)
    (tmp_path / "run.py").write_text(script)
    procs = [subprocess.Popen([sys.executable, "run.py"], cwd=tmp_path, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    import re

    def count(pattern: str, text: str) -> int:
        m = re.search(pattern, text)
        return int(m.group(1)) if m else 0

    ran = []
    for out, _ in outs:
        assert "24 tasks:" in out and ", 0 failed" in out, out
        r = count(r"(\d+) run now", out)
        rest = (count(r"(\d+) already in the store", out) + count(r"(\d+) done by another process", out)
                + count(r"(\d+) still running in another process", out))
        assert r + rest == 24, out  # every task accounted for exactly once
        ran.append(r)
    with ResultStore(tmp_path / "s.sqlite") as s:
        rows = s.rows()
        assert len(rows) == 24 and len({r["key"] for r in rows}) == 24
        assert s.claims() == []  # every claim released
        by_worker = {}
        for r in rows:
            by_worker[r["worker"]] = by_worker.get(r["worker"], 0) + 1
    assert sum(ran) == 24  # each task run exactly once, by one of the two
    assert sorted(by_worker.values()) == sorted(x for x in ran if x)  # what each says it ran, it ran


def test_stale_claims_are_taken_over_and_live_ones_respected(tmp_path):
    import socket

    tasks = _tiny(3)
    host = socket.gethostname()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    with ResultStore(tmp_path / "s.sqlite") as store:
        # task 0: claimed by a dead process (stale); task 1: by a live one (this test's parent)
        assert claim_task(store.path, tasks[0].key, host, int(dead)) == "claimed"
        assert claim_task(store.path, tasks[1].key, host, os.getppid()) == "claimed"
        report = run_sweep(tasks, store, SerialExecutor(), progress=False)
        assert report.ran == 2 and report.other_running == 1 and report.by_other == 0
        assert "1 still running in another process" in report.line()
        assert tasks[1].key not in store.done_keys() and tasks[0].key in store.done_keys()
        assert [c["key"] for c in store.claims()] == [tasks[1].key]  # the live claim is left alone
        assert claim_task(store.path, tasks[0].key, host, os.getpid()) == "done"


def test_failed_task_releases_its_claim(tmp_path, monkeypatch):
    import evacgym.runs.executors as ex

    def boom(task):
        raise RuntimeError("worker broke")

    monkeypatch.setattr(ex, "run_task", boom)
    with ResultStore(tmp_path / "s.sqlite") as store:
        report = run_sweep(_tiny(2), store, SerialExecutor(), progress=False)
        assert report.failed == 2 and store.claims() == [] and len(store.failures()) == 2


# ------------------------------------------------------------------------------- file modes
@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_output_files_get_the_umask_mode(tmp_path, umask, mode):
    from evacgym.sfm import Scenario
    from evacgym.sfm.trajectory_io import record_trajectory, write_jupedsim_sqlite

    old = os.umask(umask)
    try:
        assert _fileio.file_mode() == mode
        _fileio.atomic_write_json(tmp_path / "result.json", {"a": 1})
        _fileio.atomic_write_text(tmp_path / "config.json", "{}")
        with ResultStore(tmp_path / "s.sqlite") as s:
            run_sweep(_tiny(1), s, SerialExecutor(), progress=False)
            s.export(tmp_path / "runs.csv")
        traj = record_trajectory(Scenario(layout="none", n_agents=10), seed=0, fps=5, dt=5e-4, time_limit=1.0)
        write_jupedsim_sqlite(tmp_path / "t.sqlite", traj)
    finally:
        os.umask(old)
    for name in ("result.json", "config.json", "runs.csv", "t.sqlite"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == mode, name
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left


def test_atomic_write_leaves_the_old_file_on_failure(tmp_path):
    p = tmp_path / "x.json"
    p.write_text("old")
    with pytest.raises(RuntimeError):
        with _fileio.atomic_path(p) as tmp:
            tmp.write_text("half")
            raise RuntimeError("crash")
    assert p.read_text() == "old" and len(list(tmp_path.iterdir())) == 1


# ------------------------------------------------------------------------------- pedestrians
def test_pedestrians_rejects_float_seeds_warns_on_unknown_options_and_early_render():
    from evacgym.envs.pedestrians import parallel_env

    e = parallel_env(n_agents=5, dt=2e-4, render_mode="rgb_array")
    with pytest.raises(RuntimeError, match="reset"):
        e.render()
    with pytest.raises(RuntimeError, match="reset"):
        e.episode_stats()
    for bad in (3.0, 2.7, -1, True, "3", 2**63):
        with pytest.raises(ValueError, match="seed"):
            e.reset(seed=bad)
    with pytest.warns(UserWarning, match="warp"):  # ignored, as Gymnasium and PettingZoo envs do
        e.reset(seed=0, options={"warp": 1})
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # warned once per env
        e.reset(seed=0, options={"warp": 1})
    with pytest.raises(ValueError, match="options"):
        e.reset(seed=0, options=[1])
    obs, _ = e.reset(seed=np.int64(3), options={})
    assert e.seed_used == 3 and len(obs) == 5
    assert e.render().dtype == np.uint8
