"""The study commands check every input before any simulation and lose no work (issue 20): output
paths first, one-line usage errors naming the flag (exit 2), a dry run that creates nothing, sweep
files of the wrong types, links that leave the output folder, and runs keyed by a reading's content."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import os
from dataclasses import dataclass
from pathlib import Path

import pytest

from evacgym.cli import main


from cli_helpers import Ran, cli  # noqa: E402,F401  (shared with the other CLI tests)


def one_line_error(p: Ran, code: int, *words: str) -> str:
    """The single stderr line of a failed command, checked for its exit code and ``words``."""
    assert p.returncode == code, (p.returncode, p.stdout, p.stderr)
    assert "Traceback" not in p.stderr, p.stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.strip() and not ln.startswith("sweep:")]
    assert len(lines) == 1, p.stderr
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


SWEEP = ["sweep", "--n", "20", "--dt", "5e-4", "--time-limit", "2", "--no-progress", "--workers", "0",
         "--table", "0"]


def _no_runs(monkeypatch, *modules_and_names):
    """Make the named compute functions fail loudly: a check that comes after them is too late."""
    def boom(*a, **k):
        raise AssertionError("a simulation started before the inputs were checked")
    for mod, name in modules_and_names:
        monkeypatch.setattr(mod, name, boom)


# ------------------------------------------------------------------------ sweep: dry run (case 2)
def test_sweep_dry_run_creates_no_store_and_no_folder(tmp_path):
    p = cli([*SWEEP, "--store", "sub/s.sqlite", "--seeds", "2", "--export", "out/x.csv", "--dry-run"], cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "2 to run" in p.stdout
    assert sorted(os.listdir(tmp_path)) == []  # no store, no folders, no export


def test_sweep_dry_run_still_refuses_an_uncreatable_store(tmp_path):
    (tmp_path / "blocker").write_text("x")
    one_line_error(cli([*SWEEP, "--store", "blocker/s.sqlite", "--dry-run"], cwd=tmp_path), 2, "--store", "in the way")


# ----------------------------------------------------------------- sweep: huge ranges (case 3)
def test_huge_sweep_ranges_hit_the_cap_not_a_quadratic_dedup(tmp_path):
    # 99 999 vestibule widths x 99 999 door widths: the cap error must come, and come from the plan
    # size (the value lists are deduplicated in linear time)
    p = cli([*SWEEP, "--layout", "one-door", "--d", "1:99999", "--w", "1:99999", "--dry-run"], cwd=tmp_path)
    one_line_error(p, 2, "cap of", "--max-tasks")


def test_parse_values_drops_duplicates_in_first_seen_order():
    from evacgym.runs.sweep import parse_values

    assert parse_values("w", "4,2:4,2.0,6") == [4.0, 2.0, 3.0, 6.0]
    assert parse_values("n", [5, "1:3", 5.0], integer=True) == [5, 1, 2, 3]


# ------------------------------------------------------- sweep files of the wrong types (case 4)
@pytest.mark.parametrize("content, words", [
    ({"layout": 5}, ["layout", "string or a list of strings"]),
    ({"layout": ["one-door", 3]}, ["layout", "string or a list of strings"]),
    ({"options": "routing=centre"}, ["options", "table/object"]),
    ({"options": [1, 2]}, ["options", "table/object"]),
    ({"grid": 5}, ["grid", "table"]),
    ({"grid": [5]}, ["grid", "table/object"]),
    ({"grid": [{"layout": "none", "options": 3}]}, ["options", "table/object"]),
    ({"store": 5}, ["store", "file path"]),
    ({"store": ["a.sqlite"]}, ["store", "file path"]),
])
def test_sweep_file_of_wrong_types_is_one_line(tmp_path, content, words):
    f = tmp_path / "sweep.json"
    f.write_text(json.dumps({"n": 20, "dt": 5e-4, "time_limit": 2, **content}))
    p = cli(["sweep", "--file", str(f), "--store", "s.sqlite", "--dry-run", "--workers", "0"], cwd=tmp_path)
    line = one_line_error(p, 2, "sweep.json", *words)
    assert "Traceback" not in line
    assert not (tmp_path / "s.sqlite").exists()


def test_sweep_toml_file_with_a_wrong_store_type(tmp_path):
    f = tmp_path / "sweep.toml"
    f.write_text("store = 5\nlayout = 'none'\nn = 20\n")
    one_line_error(cli(["sweep", "--file", str(f), "--dry-run"], cwd=tmp_path), 2, "store", "file path")


# ------------------------------------------------------------ sweep --option arrays (case 5)
def test_sweep_option_that_takes_an_array_is_one_line(tmp_path):
    p = cli([*SWEEP, "--store", "s.sqlite", "--option", "stages=[0,0]"], cwd=tmp_path)
    one_line_error(p, 2, "--option", "stages", "cannot be set")
    assert not (tmp_path / "s.sqlite").exists()


def test_sweep_option_list_for_a_scalar_option_is_one_line(tmp_path):
    one_line_error(cli([*SWEEP, "--store", "s.sqlite", "--option", "kappa_w=[1,2]"], cwd=tmp_path), 2, "kappa_w")


# ------------------------------------------------------------- links leaving the folder (case 9)
def test_sweep_store_through_a_dangling_link_out_of_the_folder_is_refused(tmp_path):
    work, elsewhere = tmp_path / "work", tmp_path / "elsewhere"
    work.mkdir()
    elsewhere.mkdir()
    (work / "s.sqlite").symlink_to(elsewhere / "db.sqlite")  # dangling
    for extra in ([], ["--dry-run"]):
        one_line_error(cli([*SWEEP, "--store", "s.sqlite", *extra], cwd=work), 2, "--store", "link", "outside")
    assert os.listdir(elsewhere) == []  # no database written through the link


def test_links_within_the_folder_are_accepted_and_others_refused_everywhere(tmp_path):
    from evacgym._fileio import check_link, check_writable
    from evacgym.runs.store import ResultStore

    (tmp_path / "sub").mkdir()
    (tmp_path / "in.sqlite").symlink_to(tmp_path / "sub" / "real.sqlite")
    check_link(tmp_path / "in.sqlite")  # stays in the folder: fine
    (tmp_path / "out.json").symlink_to(tmp_path.parent / "escaped.json")
    with pytest.raises(ValueError, match="outside its folder"):
        check_writable(tmp_path / "out.json", "--out")
    with pytest.raises(ValueError, match="outside its folder"):
        ResultStore(tmp_path / "out.json")
    assert not (tmp_path.parent / "escaped.json").exists()


# ------------------------------------------------ runs keyed by the reading's content (case 10)
def _reading_file(path: Path, name: str, kappa_w_exit: float) -> None:
    from evacgym.sfm.readings import READINGS

    d = READINGS["spec"].replace(name=name, justification="test", kappa_w_exit=kappa_w_exit).to_dict()
    path.write_text(json.dumps({"reading": d}))


def test_sweep_rows_follow_the_reading_files_content_not_its_path(tmp_path):
    from evacgym.runs.store import ResultStore

    rf = tmp_path / "r.json"
    _reading_file(rf, "first", 1.0)
    args = [*SWEEP, "--store", "s.sqlite", "--seeds", "1", "--option", f"reading={rf}"]
    assert cli(args, cwd=tmp_path).returncode == 0
    _reading_file(rf, "second", 0.5)  # edited in place
    p = cli(args, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "0 already in the store, 1 run now" in p.stdout, p.stdout
    with ResultStore(tmp_path / "s.sqlite", readonly=True) as s:
        rows = s.rows()
    assert len(rows) == 2
    names = sorted(json.loads(r["options"])["reading"]["name"] for r in rows)
    assert names == ["first", "second"]  # each row says which content it ran
    assert cli(args, cwd=tmp_path).returncode == 0  # unchanged content: reused
    with ResultStore(tmp_path / "s.sqlite", readonly=True) as s:
        assert len(s) == 2


def test_named_readings_keep_their_key_and_old_rows_are_found():
    from evacgym.runs.sweep import Grid

    t = Grid(layouts=["none"], options={"reading": "paper-literal"}).tasks()[0]
    assert dict(t.options)["reading"] == "paper-literal"  # the name, as today's main stores it
    blob = json.dumps(t.to_dict(), sort_keys=True, separators=(",", ":"))
    import hashlib

    assert t.key == hashlib.sha1(blob.encode()).hexdigest()[:20]
    assert '"reading":"paper-literal"' in blob


def test_reproduce_tasks_follow_the_reading_files_content(tmp_path):
    from evacgym.studies.reproduce import study as R

    rf = tmp_path / "r.json"
    _reading_file(rf, "mine", 1.0)
    plan = R.Plan(name="t", d=[4.0], w_one=[6.0], w_two=[8.0], v_d=[6.0], seeds=1, none_w=[4.0], none_vd=[6.0],
                  seeds_large=0, n=20, reading=str(rf))
    before = {t.key for t in R.plan_tasks(plan)}
    assert before == {t.key for t in R.plan_tasks(plan)}  # same content, same keys
    _reading_file(rf, "mine", 0.25)  # same name, other numbers
    after = {t.key for t in R.plan_tasks(plan)}
    assert before.isdisjoint(after)
    moved = tmp_path / "moved.json"
    rf.rename(moved)  # the same content elsewhere keeps its rows
    assert {t.key for t in R.plan_tasks(dataclasses.replace(plan, reading=str(moved)))} == after


# --------------------------------------------- output paths before any simulation (case 1)
@pytest.fixture
def blocked(tmp_path):
    """A path whose folder cannot be created (a file is in the way): 'File exists' after the study."""
    (tmp_path / "blocker").write_text("x")
    return tmp_path / "blocker" / "out.json"


def test_accuracy_checks_out_and_plot_before_any_run(monkeypatch, blocked, tmp_path):
    from evacgym.studies.verify import accuracy as A

    _no_runs(monkeypatch, (A, "_ensemble"), (A, "_trajectory_run"), (A, "preflight"))
    base = ["accuracy", "--seeds", "1", "--n", "4", "--traj-seeds", "0", "--layouts", "none"]
    one_line_error(cli([*base, "--out", str(blocked), "--plot", ""]), 2, "--out", "in the way")
    one_line_error(cli([*base, "--out", str(tmp_path / "a.json"), "--plot", str(tmp_path / "blocker" / "a.png")]),
                   2, "--plot", "in the way")


def test_bench_checks_out_before_any_run(monkeypatch, blocked):
    from evacgym.studies.verify import bench as B

    _no_runs(monkeypatch, (B, "time_to_solution"), (B, "warm_state"), (B, "bench_size"))
    one_line_error(cli(["bench", "--sizes", "20", "--threads", "1", "--out", str(blocked)]), 2, "--out", "in the way")


def test_bench_skips_step_is_checked_before_any_run(monkeypatch, tmp_path):
    from evacgym.studies.verify import bench as B

    _no_runs(monkeypatch, (B, "time_to_solution"), (B, "warm_state"), (B, "bench_size"))
    p = cli(["bench", "--sizes", "20", "--threads", "1", "--skips", "--dt", "1.5e-3", "--out", str(tmp_path / "b.json")])
    one_line_error(p, 2, "--dt", "divides the 0.5 s sample interval")


def test_stress_checks_out_before_any_case(monkeypatch, blocked):
    from evacgym.studies.verify import stress as S

    _no_runs(monkeypatch, (S, "_run_case"))
    one_line_error(cli(["stress", "--quick", "--out", str(blocked)]), 2, "--out", "in the way")


def test_batch_bench_checks_out_and_scene_before_any_run(monkeypatch, blocked, tmp_path):
    from evacgym.studies.verify import batch_bench as BB

    _no_runs(monkeypatch, (BB, "bench"), (BB, "bench_door"), (BB, "bench_design"))
    one_line_error(cli(["batch-bench", "--runs", "1", "--out", str(blocked)]), 2, "--out", "in the way")
    one_line_error(cli(["batch-bench", "--vd", "-1", "--out", str(tmp_path / "b.json")]), 2, "--vd")
    one_line_error(cli(["batch-bench", "--d", "nan", "--out", str(tmp_path / "b.json")]), 2, "--d")


def test_compare_checks_door_options_before_the_design_part(monkeypatch, tmp_path):
    from evacgym.studies.compare import study as C

    _no_runs(monkeypatch, (C, "compare_designs"), (C, "compare_doors"))
    base = ["compare", "--out", str(tmp_path / "c"), "--no-progress", "--workers", "0"]
    one_line_error(cli([*base, "--door-layout", "three-door"]), 2, "--door-layout")
    one_line_error(cli([*base, "--door-ppo", str(tmp_path / "none.zip")]), 2, "--door-ppo", "none.zip")
    one_line_error(cli([*base, "--threshold-initial", "2"]), 2, "--threshold-initial")
    one_line_error(cli([*base, "--door-vd", "-3"]), 2, "door options", "v_d")
    (tmp_path / "blocker").write_text("x")
    one_line_error(cli(["compare", "--out", str(tmp_path / "blocker" / "c")]), 2, "--out", "in the way")
    assert not (tmp_path / "c" / "compare.json").exists()


# --------------------------------------------------- --dt of compare and contextual (case 6)
@pytest.mark.parametrize("command", ["compare", "contextual"])
def test_compare_and_contextual_dt_must_divide_the_sample_interval(command, tmp_path):
    p = cli([command, "--dt", "1.5e-3", "--out", str(tmp_path / "o")])
    one_line_error(p, 2, "--dt", "divides the 0.5 s sample interval", "2.5e-3")
    assert not (tmp_path / "o").exists()


def test_valid_steps_parse():
    from evacgym._cliargs import check_step, step_arg

    assert [step_arg()(t) for t in ("1e-4", "2.5e-3", "0.05")] == [1e-4, 2.5e-3, 0.05]
    for bad in (1.5e-3, 3e-4, 0.0, 0.06, float("nan")):
        with pytest.raises(ValueError, match="--dt"):
            check_step(bad)


# --------------------------------------------------------- accuracy candidates (case 7)
def test_accuracy_candidate_with_an_unknown_key_is_one_line(tmp_path):
    p = cli(["accuracy", "--candidates", "split:1e-3:nosuch=1", "--out", str(tmp_path / "a.json")])
    one_line_error(p, 2, "--candidates", "split:0.001:nosuch=1", "unknown key 'nosuch'", "skin", "far_every")


def test_accuracy_candidate_keys_are_typed():
    from evacgym.studies.verify.accuracy import check_candidates, parse_candidates

    check_candidates(parse_candidates("split:1e-3:skin=0.3,split:1e-3:far_every=2"))
    with pytest.raises(ValueError, match="far_every must be an integer"):
        check_candidates(parse_candidates("split:1e-3:far_every=1.5"))
    with pytest.raises(ValueError, match="unknown key 'mts'"):
        check_candidates(parse_candidates("split:1e-3:mts=2"))
    with pytest.raises(Exception, match="finite"):
        parse_candidates("split:1e-3:skin=nan")


def test_accuracy_candidate_values_are_checked_before_the_study(monkeypatch, tmp_path):
    from evacgym.studies.verify import accuracy as A

    _no_runs(monkeypatch, (A, "_ensemble"), (A, "_trajectory_run"))
    p = cli(["accuracy", "--candidates", "split:1e-3:skin=-1", "--seeds", "1", "--n", "4", "--traj-seeds", "0",
             "--layouts", "none", "--out", str(tmp_path / "a.json"), "--plot", ""])
    one_line_error(p, 2, "--candidates", "skin")
    assert not (tmp_path / "a.json").exists()


# ---------------------------------------------------------------- empty lists (case 8)
@pytest.mark.parametrize("argv, flag", [
    (["stress", "--integrators", ""], "--integrators"),
    (["stress", "--integrators", " , "], "--integrators"),
    (["stress", "--integrators", "euler"], "--integrators"),
    (["bench", "--sizes", ""], "--sizes"),
    (["bench", "--threads", ","], "--threads"),
    (["accuracy", "--candidates", ""], "--candidates"),
    (["accuracy", "--layouts", ""], "--layouts"),
    (["accuracy", "--traj-dts", ""], "--traj-dts"),
    (["compare", "--searchers", ""], "--searchers"),
    (["compare", "--controllers", ""], "--controllers"),
    (["compare", "--budgets", ""], "--budgets"),
    (["compare", "--layout", ""], "--layout"),
    (["compare", "--door-layout", ""], "--door-layout"),
    (["contextual", "--methods", ""], "--methods"),
    (["sweep", "--layout", "", "--dry-run"], "--layout"),
    (["sweep", "--vd", "", "--dry-run"], "--vd"),
    (["reproduce", "--d", ""], "d"),
])
def test_empty_comma_lists_are_usage_errors(argv, flag, monkeypatch, tmp_path):
    from evacgym.studies.verify import stress as S

    _no_runs(monkeypatch, (S, "_run_case"))
    if argv[0] in ("compare", "contextual", "reproduce"):
        argv = [*argv, "--out", str(tmp_path / "o")]
    if argv[0] in ("stress", "bench", "accuracy"):
        argv = [*argv, "--out", str(tmp_path / "o.json")]
    one_line_error(cli(argv, cwd=tmp_path), 2, flag)
