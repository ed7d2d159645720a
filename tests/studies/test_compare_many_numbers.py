"""evacgym compare on a many-number family: absolute budgets (numbers of designs), the coarse grid of
the same budget, the best design found by anyone, searchers against the grid, resume, errors."""

import json

import pytest

from evacgym.cli import main
from evacgym.studies.compare import study as compare
from evacgym.studies.compare.config import Config, parse_budgets

FV = ["--part", "design", "--family", "free-vestibule", "--n-agents", "20", "--dt", "5e-4", "--time-limit", "30",
      "--k", "1", "--seed-pool", "6", "--resolution", "0", "--searcher-seeds", "2", "--reeval-seeds", "2",
      "--reference-seeds", "0", "--batch", "2", "--workers", "0", "--no-progress"]


def test_parse_budgets_units_and_errors():
    assert parse_budgets("0.1,0.5,1") == ("fraction", [0.1, 0.5, 1.0])
    assert parse_budgets("100,300,1000") == ("designs", [100.0, 300.0, 1000.0])
    assert parse_budgets([2, 5]) == ("designs", [2.0, 5.0])
    for bad in ("1.5", "0", "-3", "2.5", "nan", "inf"):
        with pytest.raises(ValueError, match=r"--budgets must be fractions in \(0, 1\].*whole numbers of designs >= 2"):
            parse_budgets(bad)
    with pytest.raises(ValueError, match="not both"):
        parse_budgets("0.5,100")
    with pytest.raises(ValueError, match="--budgets"):
        Config(part="design", budgets="0.5,100")
    with pytest.raises(ValueError, match="numbers of designs, not fractions"):
        Config(part="design", budgets="10,20").budget_fractions


def test_fractions_of_a_one_design_lattice_are_refused(tmp_path, capsys):
    argv = ["compare", "--out", str(tmp_path / "c"), *FV, "--budgets", "0.5", "--searchers", "random"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--budgets" in err[0] and "lattice of one design" in err[0]
    assert not (tmp_path / "c" / "runs.sqlite").exists()  # refused before any simulation


def test_absolute_budgets_end_to_end_and_resume(tmp_path, capsys):
    out = tmp_path / "fv"
    argv = ["compare", "--out", str(out), *FV, "--budgets", "4,8", "--searchers", "grid,random,cma,tpe"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "Best design found by anyone" in text and "Against the grid of the same budget" in text
    assert "## Summary across families" in text
    res = json.loads((out / "compare.json").read_text())
    d = res["design"]["free-vestibule"]
    assert d["budget_unit"] == "designs" and d["budgets"] == [4, 8]   # k = 1: simulations = designs
    assert {r["designs"] for r in d["table"]} == {4, 8}
    fresh = set(d["reeval"]["seeds"])
    for run in d["runs"]:
        assert not fresh & set(run["seeds_seen"]) and run["spent"] <= run["budget"]
    # the grid of each budget: that many designs spread over the box, not the one-design lattice
    grids = [r for r in d["runs"] if r["searcher"] == "grid"]
    for r in grids:
        assert len(r["history"]) == r["budget"] and r["info"]["box"]
        assert len({json.dumps(h["design"], sort_keys=True) for h in r["history"]}) == r["budget"]
    # best found by anyone: the highest re-evaluated J over every searcher, seed and budget
    allruns = [x for r in d["table"] for x in r["runs"]]
    best = d["best_found"]["by_J"]
    assert best["J"] == max(x["J"] for x in allruns)
    assert d["best_found"]["by_reward"]["reward"] == max(x["reward"] for x in allruns)
    # every non-grid searcher against the grid at each budget, paired
    vs = d["vs_grid"]
    assert {(v["searcher"], v["designs"]) for v in vs} == {(s, b) for s in ("random", "cma", "tpe") for b in (4, 8)}
    for v in vs:
        row = next(r for r in d["table"] if r["searcher"] == v["searcher"] and r["designs"] == v["designs"])
        grid = next(r for r in d["table"] if r["searcher"] == "grid" and r["designs"] == v["designs"])
        assert v["dJ"] == pytest.approx(row["J"] - grid["J"])  # paired mean difference = difference of means
        assert v["gain"] == pytest.approx(v["dJ"] / grid["J"])
    summ = res["design_summary"]
    assert summ["budget_unit"] == "designs" and summ["optimum"] == {"free-vestibule": "best found"}
    assert {c["designs"] for c in summ["curves"]} == {4, 8}
    # scored against the best design confirmed on a second set of fresh seeds, which no selection used
    conf = best["confirmed"]
    assert not set(conf["seeds"]) & fresh and min(conf["seeds"]) > max(fresh)
    assert all(r["optimum_J"] == conf["J"] for r in summ["budget_to_ci"])
    assert "confirmed" in d["best_found"]["by_reward"]
    assert (out / "summary.png").exists() and (out / "compare.png").exists()
    # a rerun resumes from the store: nothing simulated, same table
    assert main(argv) == 0
    res2 = json.loads((out / "compare.json").read_text())
    assert res2["design"]["free-vestibule"]["simulations_executed"] == 0
    assert [r["J"] for r in res2["design"]["free-vestibule"]["table"]] == [r["J"] for r in d["table"]]


def _row(name, b, flows, overlaps):
    runs = [{"seed": i, "J": sum(f) / len(f), "overlap": sum(o) / len(o), "reward": 0.0, "J_ci": None,
             "_values": {"J": f, "overlap": o, "reward": [0.0] * len(f)}} for i, (f, o) in enumerate(zip(flows, overlaps))]
    J = sum(r["J"] for r in runs) / len(runs)
    O = sum(r["overlap"] for r in runs) / len(runs)
    return {"searcher": name, "budget": b, "designs": b, "J": J, "overlap": O, "runs": runs}


def test_versus_grid_goal_needs_the_gain_interval_above_ten_percent_at_no_more_overlap():
    grid = _row("grid", 10, [[10.0, 10.2, 9.8], [10.1, 9.9, 10.0]], [[0.01] * 3, [0.01] * 3])
    clear = _row("cma", 10, [[12.0, 12.3, 11.9], [12.1, 12.2, 12.0]], [[0.01, 0.009, 0.008], [0.01, 0.009, 0.01]])
    small = _row("tpe", 10, [[10.5, 10.6, 10.4], [10.6, 10.5, 10.5]], [[0.01] * 3, [0.01] * 3])
    crowded = _row("gp", 10, [[12.0, 12.3, 11.9], [12.1, 12.2, 12.0]], [[0.05, 0.06, 0.05], [0.05, 0.06, 0.055]])
    got = {v["searcher"]: v for v in compare.versus_grid([grid, clear, small, crowded])}
    assert got["cma"]["goal_met"] and got["cma"]["gain_ci"][0] >= 0.10
    assert not got["tpe"]["goal_met"] and 0 < got["tpe"]["gain"] < 0.10   # better, but not by 10 %
    assert not got["gp"]["goal_met"] and got["gp"]["doverlap"] > 0            # the gain comes with more overlap
    best = compare.best_found([grid, clear, small, crowded])
    # one run's design (not a searcher's average): seed 1 of cma or gp, mean of 12.1, 12.2, 12.0
    assert best["by_J"]["searcher"] in ("cma", "gp") and best["by_J"]["seed"] == 1
    assert best["by_J"]["J"] == pytest.approx(12.1) and "_values" not in best["by_J"]
