"""``evacgym reproduce`` report rows and J-vs-w marks (issue 22 item 4): one row per SPEC §6 line
(by id) and per other statement of the paper's Results, "not measured in this plan" where the plan
lacks a statement's points, the paper's and our peaks on the J-vs-w figures, and a plan that runs in
pieces and resumes after a kill."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

from evacgym.cli import main
from evacgym.studies.reproduce import analysis as A
from evacgym.studies.reproduce import figures as F
from evacgym.studies.reproduce.cli import ESTIMATE_FRACTION, EXIT_MORE
from evacgym.studies.reproduce.config import PRESETS
from evacgym.studies.reproduce.study import plan_tasks

ROOT = Path(__file__).resolve().parents[2]

#: The first column of the SPEC §6 table (copied from SPEC.md, backticks dropped), in its order.
SPEC_TABLE = ("flow, no vestibule, v_d = 6", "best 1-door vestibule, v_d = 6", "best 2-doors vestibule, v_d = 6",
              "1-door, small w ≤ 4 and large w > 10", "2-doors, d = 2", "inner-vestibule density at the optimum",
              "1-door blocking, d = 4", "overlap", "no vestibule, flow vs door width, v_d = 6, w < 7", "N = 600")

#: A small plan: 19 runs of 20 agents (d 2, 4; w 4, 8; v_d 3, 6; one seed; no large crowd).
SMALL = ["--n", "20", "--seeds", "1", "--seeds-large", "0", "--dt", "5e-4", "--time-limit", "30", "--d", "2,4",
         "--w", "4,8", "--none-w", "2,4", "--no-progress"]


def _layouts():
    return A.layouts()


def _pt(layout, d, w, v_d, J, ci=0.2, n=200, **kw):
    return {"layout": layout, "d": d, "w": w, "v_d": v_d, "n_agents": n, "J": J, "J_ci": ci, "n_runs": 10,
            "n_unfinished": 0, "n_error": 0, **kw}


def _rows(plan, points):
    return {r["id"]: r for r in A.analyse(plan, points, [])["rows"]}


# --- the rows ------------------------------------------------------------------------------------

def test_every_spec_row_is_a_statement_in_order():
    spec = [s for s in A.STATEMENTS if s.id in A.SPEC_IDS]
    assert len(spec) == len(SPEC_TABLE)
    for st, line in zip(spec, SPEC_TABLE):
        assert st.source == "SPEC §6"
        assert st.quantity.format(n_large=600).startswith(line), (st.id, line)
    ids = [s.id for s in A.STATEMENTS]
    assert len(set(ids)) == len(ids)
    # the paper's statements beyond SPEC §6 that the brief names
    assert {"2doors-vd3-d4", "2doors-vd3-d5", "2doors-d4-peak", "2doors-d5", "2doors-d3-plateau",
            "1door-beats-2doors", "1door-extremes-vd3"} <= set(ids) - set(A.SPEC_IDS)


def test_full_plan_measures_every_statement_and_quick_names_what_it_lacks():
    full = _rows(PRESETS["full"], [])
    assert list(full) == [s.id for s in A.STATEMENTS]
    # no runs yet: measurable everywhere, nothing decided
    assert {r["agrees"] for r in full.values()} == {"n/a"}
    quick = _rows(PRESETS["quick"], [])
    lacking = {k for k, r in quick.items() if r["agrees"] == A.NOT_MEASURED}
    assert lacking == {"2doors-vd3-d5", "2doors-d5", "2doors-d3-plateau"}  # the quick grid has d = 2, 4 only
    assert "d = 5" in quick["2doors-d5"]["ours"] and "d = 3" in quick["2doors-d3-plateau"]["ours"]
    # without v_d = 6 no SPEC §6 number is measured; the v_d = 3 statements still are
    at3 = _rows(dataclasses.replace(PRESETS["full"], v_d=[3.0], main_vd=3.0, none_vd=[3.0]), [])
    assert all(at3[i]["agrees"] == A.NOT_MEASURED for i in A.SPEC_IDS)
    assert at3["2doors-vd3-d4"]["agrees"] == "n/a" and at3["1door-extremes-vd3"]["agrees"] == "n/a"


def _two_vd3_points(peak_w: float) -> list[dict]:
    none, _, two = _layouts()
    ps = [_pt(none, None, 4.0, 3.0, 6.0)]
    for w in (4.0, 6.0, 8.0, 10.0, 12.0):
        J = 8.0 if w == peak_w else (5.0 if w < 6 else 6.8)
        ps.append(_pt(two, 4.0, w, 3.0, J))
    return ps


def test_two_doors_vd3_peak_is_decided_from_the_curve():
    plan = dataclasses.replace(PRESETS["full"], d=[4.0])
    assert _rows(plan, _two_vd3_points(8.0))["2doors-vd3-d4"]["agrees"] == "yes"
    row = _rows(plan, _two_vd3_points(10.0))["2doors-vd3-d4"]
    assert row["agrees"] == "no" and "peak at w = 10" in row["ours"]
    assert _rows(plan, _two_vd3_points(8.0))["2doors-vd3-d5"]["agrees"] == A.NOT_MEASURED


def test_one_door_beats_two_doors_and_d3_plateau():
    none, one, two = _layouts()
    base = [_pt(none, None, 4.0, 6.0, 6.0)]
    one_c = [_pt(one, 4.0, w, 6.0, J) for w, J in ((4.0, 6.0), (6.0, 10.0), (8.0, 8.0))]
    two_c = [_pt(two, 4.0, w, 6.0, J) for w, J in ((4.0, 3.0), (6.0, 7.0), (8.0, 10.5), (10.0, 9.0))]
    plan = dataclasses.replace(PRESETS["full"], d=[3.0, 4.0])
    assert _rows(plan, base + one_c + two_c)["1door-beats-2doors"]["agrees"] == "yes"
    swapped = [dict(p, J=p["J"] + 5) if p["w"] == 4.0 else p for p in two_c]  # 2-doors above at w = 4
    assert _rows(plan, base + one_c + swapped)["1door-beats-2doors"]["agrees"] == "no"
    plateau = [_pt(two, 3.0, w, 6.0, J) for w, J in ((4.0, 4.0), (8.0, 7.5), (12.0, 8.0), (14.0, 8.1))]
    assert _rows(plan, base + plateau)["2doors-d3-plateau"]["agrees"] == "yes"
    falling = [dict(p, J=5.0) if p["w"] == 14.0 else p for p in plateau]
    assert _rows(plan, base + falling)["2doors-d3-plateau"]["agrees"] == "no"


# --- the figures ---------------------------------------------------------------------------------

def test_paper_peaks_come_from_the_families():
    none, one, two = _layouts()
    assert A.paper_peaks(one, 6.0) == [(4.0, 6.0, 11.0)]
    assert A.paper_peaks(one, 3.0) == []
    assert [(d, w) for d, w, _ in A.paper_peaks(two, 3.0)] == [(4.0, 8.0), (5.0, 8.0)]
    assert A.paper_peaks(two, 6.0)[0] == (4.0, 8.0, 11.0)


def _gid(ax, gid):
    return [a for a in [*ax.lines, *ax.patches, *ax.collections] if a.get_gid() == gid]


def test_flow_vs_w_figure_marks_the_papers_and_our_peak():
    import matplotlib.pyplot as plt

    none, _, two = _layouts()
    ps = [_pt(none, None, 4.0, 6.0, 6.0, ci=0.4)]
    ps += [_pt(two, d, w, 6.0, J) for d, w, J in ((4.0, 6.0, 7.0), (4.0, 8.0, 9.0), (4.0, 10.0, 8.2),
                                                  (5.0, 8.0, 8.5), (5.0, 10.0, 7.0))]
    fig = F.flow_vs_w_figure(ps, two, 6.0, 200, A.paper_peaks(two, 6.0))
    ax = fig.axes[0]
    paper = _gid(ax, F.PAPER_PEAK_GID)
    vlines = [a for a in paper if len(set(a.get_xdata())) == 1 and len(a.get_xdata()) == 2]
    assert [a.get_xdata()[0] for a in vlines] == [8.0]
    assert "paper's peak" in vlines[0].get_label() and "d = 4, 5" in vlines[0].get_label()
    marks = [a for a in paper if a not in vlines]
    assert [(a.get_xdata()[0], a.get_ydata()[0]) for a in marks] == [(8.0, 11.0)]
    [ours] = _gid(ax, F.OUR_PEAK_GID)
    assert (ours.get_xdata()[0], ours.get_ydata()[0]) == (8.0, 9.0)
    [box] = [c for c in ax.containers if c.lines[0] is ours]  # the errorbar holds the legend label
    assert box.get_label() == "our peak: d = 4, w = 8, J = 9.00 ± 0.20"
    assert len(_gid(ax, F.BARE_ROOM_GID)) == 2  # the line and its band
    plt.close(fig)
    fig = F.flow_vs_w_figure(ps, two, 6.0, 200, [])
    assert not _gid(fig.axes[0], F.PAPER_PEAK_GID) and "no peak" in fig.axes[0].get_title()
    plt.close(fig)


# --- pieces, resume, estimate, scheduler ---------------------------------------------------------

def _count(db: Path) -> int:
    try:
        con = sqlite3.connect(db, timeout=5)
        try:
            return con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        finally:
            con.close()
    except sqlite3.OperationalError:
        return 0


def _planned(args: list[str]) -> int:
    """How many runs the plan of ``evacgym reproduce`` arguments ``args`` has."""
    import argparse

    from evacgym.studies.reproduce import add_arguments
    from evacgym.studies.reproduce.config import plan_from_args

    p = argparse.ArgumentParser()
    add_arguments(p)
    return len(plan_tasks(plan_from_args(p.parse_args(args[1:]))))


def test_max_runs_pieces_resume_to_the_whole_plan(tmp_path, capsys):
    out = tmp_path / "p"
    args = ["reproduce", "--quick", "--out", str(out), *SMALL, "--workers", "0", "--max-runs", "10"]
    total = _planned(args)
    codes = []
    while not codes or codes[-1] == EXIT_MORE:
        codes.append(main(args))
        assert len(codes) <= total
    assert codes == [EXIT_MORE] * (len(codes) - 1) + [0] and len(codes) == -(-total // 10)
    assert _count(out / "runs.sqlite") == total
    report = (out / "REPORT.md").read_text()
    assert f"{total} runs (" in report
    assert "--max-runs" in capsys.readouterr().err


def test_a_killed_run_continues(tmp_path, capsys):
    out = tmp_path / "k"
    args = ["reproduce", "--quick", "--out", str(out), *SMALL, "--workers", "1"]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    child = subprocess.Popen([sys.executable, "-m", "evacgym.cli", *args], env=env, start_new_session=True,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    db = out / "runs.sqlite"
    deadline = time.monotonic() + 240  # a safety net only: the child is killed after its second row
    try:
        while _count(db) < 2 and child.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        if child.poll() is None:
            os.killpg(child.pid, signal.SIGKILL)  # the child and its worker process
        child.wait()
    killed_at = _count(db)  # the child is dead: no row lands after this
    total = _planned(args)
    assert 2 <= killed_at < total, killed_at
    assert main(args) == 0
    assert f"{killed_at} already in" in capsys.readouterr().err
    con = sqlite3.connect(db)
    keys = [k for (k,) in con.execute("SELECT key FROM runs")]
    con.close()
    assert len(keys) == len(set(keys)) == total


def test_estimate_without_a_value_samples_the_default_fraction(tmp_path, capsys):
    out = tmp_path / "e"
    assert main(["reproduce", "--quick", "--out", str(out), *SMALL, "--workers", "0", "--estimate"]) == 0
    est = json.loads((out / "estimate.json").read_text())
    assert est["fraction"] == ESTIMATE_FRACTION and est["core_hours"] > 0
    printed = capsys.readouterr().out
    assert f"{est['runs']} runs planned" in printed and "core-hours" in printed


def test_scheduler_reaches_the_executor(tmp_path, monkeypatch):
    from evacgym.runs import executors

    seen = []

    def fake(workers=None, scheduler=None):
        seen.append((workers, scheduler))
        return executors.SerialExecutor()

    monkeypatch.setattr(executors, "make_executor", fake)
    out = tmp_path / "s"
    assert main(["reproduce", "--quick", "--out", str(out), *SMALL, "--workers", "3", "--scheduler",
                 "tcp://127.0.0.1:1", "--max-runs", "1"]) == EXIT_MORE
    assert seen == [(3, "tcp://127.0.0.1:1")] and _count(out / "runs.sqlite") == 1


def test_max_runs_is_checked(tmp_path):
    assert main(["reproduce", "--quick", "--out", str(tmp_path / "x"), *SMALL, "--max-runs", "0"]) == 2
