"""``evacgym calibrate --table``: several readings' target reports as one statement × reading table,
ranked by statements met (ties: fewest options away from ``spec``)."""

from __future__ import annotations

import json

import pytest

from evacgym.cli import main
from evacgym.sfm.readings import READINGS
from evacgym.studies.calibrate.table import readings_table


def _report(tmp_path, name, reading, statuses, seed_base=0):
    d = tmp_path / name
    d.mkdir()
    rep = {"reading": {"name": name, **reading}, "n_seeds": 20, "seed_base": seed_base,
           "targets": [{"id": f"t{i}", "kind": "order", "statement": f"s{i}", "status": s} for i, s in enumerate(statuses)]}
    (d / "targets_report.json").write_text(json.dumps(rep))
    return d


def test_table_ranks_by_met_then_departures(tmp_path, capsys):
    spec = READINGS["spec"].options()
    a = _report(tmp_path, "a", dict(spec, kappa_w_exit=0.2), ["met", "met", "not met"], 1000)
    b = _report(tmp_path, "b", spec, ["met", "not met", "met"])
    c = _report(tmp_path, "c", spec, ["undecided", "no data", "met"])
    out = tmp_path / "out"
    assert main(["calibrate", "--table", f"{a},{b},{c}", "--out", str(out)]) == 0
    t = json.loads((out / "readings_table.json").read_text())
    rank = {r["name"]: r["rank"] for r in t["readings"]}
    assert rank == {"b": 1, "a": 2, "c": 3}  # a and b meet 2 each; b has no departure from spec
    assert t["readings"][0]["departures"] == ["kappa_w_exit=0.2"] and t["readings"][0]["seeds"] == [1000, 1019]
    assert [r["status"] for r in t["rows"]][1] == ["met", "not met", "no data"]
    md = (out / "readings_table.md").read_text()
    assert "| t1 | order | met | **not met** | no data |" in md and md in capsys.readouterr().out


def test_reports_of_different_targets_are_refused(tmp_path):
    spec = READINGS["spec"].options()
    a = _report(tmp_path, "a", spec, ["met", "met"])
    b = _report(tmp_path, "b", spec, ["met", "met", "met"])
    from evacgym.studies.calibrate.table import load_report

    with pytest.raises(ValueError, match="score different targets.*'t2'"):
        readings_table([load_report(a), load_report(b)])


def test_a_folder_without_a_report_is_a_one_line_error(tmp_path, capsys):
    assert main(["calibrate", "--table", str(tmp_path / "none"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "--table: no targets_report.json" in err and len(err.strip().splitlines()) == 1
