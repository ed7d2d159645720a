"""``evacgym reproduce --quick`` on a tiny configuration writes every figure and the report, and
resumes from its store."""

from __future__ import annotations

import json
import sqlite3

import pytest

from evacgym.cli import main
from evacgym.studies.reproduce.study import PRESETS, figure_files, plan_tasks

TINY = ["--n", "20", "--n-large", "30", "--seeds", "2", "--seeds-large", "1", "--dt", "5e-4", "--time-limit", "30",
        "--time-limit-large", "40", "--d", "2,4", "--w", "4,8", "--none-w", "2,4", "--workers", "2", "--no-progress"]


def test_quick_reproduce_writes_every_figure_and_the_report(tmp_path, capsys):
    from evacgym.studies.reproduce.analysis import NOT_MEASURED, SPEC_IDS, STATEMENTS

    out = tmp_path / "rep"
    assert main(["reproduce", "--quick", "--out", str(out), *TINY]) == 0
    printed = capsys.readouterr()
    names = figure_files(PRESETS["quick"].__class__(**{**PRESETS["quick"].to_dict(), "n_large": 30}))
    assert len(names) == 11
    for name in names:
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000, name
    report = (out / "REPORT.md").read_text()
    lines = report.splitlines()
    assert lines[2].startswith("**Reading `exit-slip`**")  # the default reading (PAPER_READING), justified, on top
    assert "docs/fidelity/landscape/" in report
    table = [ln for ln in lines if ln.startswith("| ") and not ln.startswith(("| id", "| ---", "| layout"))]
    rows = {ln.split(" | ")[0][2:]: ln for ln in table[:len(STATEMENTS)]}
    assert list(rows) == [s.id for s in STATEMENTS] and list(rows)[:len(SPEC_IDS)] == list(SPEC_IDS)
    for line in rows.values():
        assert line.rstrip().endswith(("| yes |", "| no |", "| n/a |", f"| {NOT_MEASURED} |")), line
    # TINY has d = 2, 4 and w = 4, 8: no 1-door w = 6 (the paper's optimum), no d = 3 or 5, no w > 10
    for sid in ("optimum-1door", "density-optimum", "1door-extremes", "2doors-d5", "2doors-d3-plateau"):
        assert rows[sid].rstrip().endswith(f"| {NOT_MEASURED} |"), rows[sid]
    for sid in ("flow-none", "optimum-2doors", "2doors-d2", "overlap", "large-crowd"):
        assert not rows[sid].rstrip().endswith(f"| {NOT_MEASURED} |"), rows[sid]
    assert "| large-crowd | SPEC §6 | N = 30 |" in rows["large-crowd"]
    assert "## Grid-search optimum per layout" in report
    optima = [ln for ln in table[len(STATEMENTS):] if ln.startswith(("| one-door", "| two-door"))]
    assert len(optima) == 6  # 2 layouts × (v_d 3, 6 at N = 20; v_d 6 at N = 30)
    for name in names:
        assert f"({name})" in report
    assert "wrote" in printed.out

    # Re-running resumes: nothing new is run, the store keeps one row per run.
    con = sqlite3.connect(out / "runs.sqlite")
    n = con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
    con.close()
    assert main(["reproduce", "--quick", "--out", str(out), *TINY]) == 0
    assert f"{n} already in" in capsys.readouterr().err
    con = sqlite3.connect(out / "runs.sqlite")
    assert con.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == n
    con.close()


def test_presets_cover_the_paper_grid():
    full = PRESETS["full"]
    assert full.seeds == 30 and full.d == [2.0, 3.0, 4.0, 5.0] and {3.0, 6.0} <= set(full.v_d)
    assert 6.0 in full.w_one and 8.0 in full.w_two and full.n_large == 600
    quick = plan_tasks(PRESETS["quick"])
    assert len({t.key for t in quick}) == len(quick)
    assert {t.layout for t in quick} == {"none", "one-door", "two-door"}


def test_bad_reproduce_arguments_exit_2(tmp_path):
    assert main(["reproduce", "--quick", "--out", str(tmp_path), "--w", "x"]) == 2
    assert main(["reproduce", "--quick", "--out", str(tmp_path), "--seeds", "0"]) == 2


def test_estimate_runs_a_sample_into_the_store_and_extrapolates(tmp_path, capsys):
    out = tmp_path / "est"
    args = ["reproduce", "--quick", "--out", str(out), *TINY]
    assert main([*args, "--estimate", "0.1"]) == 0
    printed = capsys.readouterr().out
    est = json.loads((out / "estimate.json").read_text())
    plan_runs = est["runs"]
    sampled = sum(g["sampled"] for g in est["by_n"].values())
    assert set(est["by_n"]) == {"20", "30"} and 2 <= sampled < plan_runs
    assert sum(g["planned"] for g in est["by_n"].values()) == plan_runs
    assert est["core_hours"] > 0 and all(g["mean_core_s"] > 0 for g in est["by_n"].values())
    assert "core-hours" in printed
    # the sampled runs are in the store: the real run does only the rest
    assert main(args) == 0
    assert f"{sampled} already in" in capsys.readouterr().err


def test_estimate_fraction_is_checked(tmp_path):
    assert main(["reproduce", "--quick", "--out", str(tmp_path / "x"), *TINY, "--estimate", "0"]) == 2


def test_reproduce_reading_goes_into_every_task_and_the_report(tmp_path):
    import argparse

    from evacgym.studies.reproduce import study as R

    p = argparse.ArgumentParser()
    from evacgym.studies.reproduce import add_arguments

    add_arguments(p)
    args = p.parse_args(["--out", str(tmp_path), "--reading", "paper-literal", "--seeds", "1"])
    plan = R.plan_from_args(args)
    tasks = R.plan_tasks(plan)
    assert tasks and all(dict(t.options).get("reading") == "paper-literal" for t in tasks)
    assert "paper-literal" in R._reading_lines(plan)[0]
    with pytest.raises(ValueError):
        R.plan_from_args(p.parse_args(["--out", str(tmp_path), "--reading", "no-such-reading"]))
    # the default is the paper's reading; 'none' runs the engine's options (no reading option at all)
    from evacgym.sfm.readings import PAPER_READING

    default = R.plan_from_args(p.parse_args(["--out", str(tmp_path), "--seeds", "1"]))
    assert default.reading == PAPER_READING
    assert all(dict(t.options).get("reading") == PAPER_READING for t in R.plan_tasks(default))
    bare = R.plan_from_args(p.parse_args(["--out", str(tmp_path), "--seeds", "1", "--reading", "none"]))
    assert bare.reading is None and all("reading" not in dict(t.options) for t in R.plan_tasks(bare))
    assert "--reading none" in R._reading_lines(bare)[0]
    auto = R.plan_from_args(p.parse_args(["--out", str(tmp_path), "--seeds", "1", "--reading", "auto"]))
    assert auto.reading == PAPER_READING  # auto as in compare and train: the paper's layouts, the paper's reading
