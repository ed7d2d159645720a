"""evacgym compare: every searcher on a tiny budget, fresh re-evaluation seeds (asserted), outputs."""

import json

import pytest

from evacgym.agents import DesignProblem
from evacgym.evaluation.design_evaluator import DesignEvaluator
from evacgym.cli import main
from evacgym.evaluation import compare

TINY = ["--n-agents", "20", "--dt", "5e-4", "--time-limit", "30", "--k", "1", "--seed-pool", "6",
        "--budgets", "0.1", "--searcher-seeds", "1", "--reeval-seeds", "2", "--reference-seeds", "1",
        "--batch", "2", "--workers", "0", "--no-progress"]
DOORS = ["--door-n-agents", "20", "--door-time-limit", "10", "--door-seeds", "2", "--door-select-seeds", "1",
         "--controllers", "always-open,best-static,density-threshold"]


def test_compare_cli_end_to_end(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", "--out", str(out), *TINY, *DOORS]) == 0
    text = capsys.readouterr().out
    assert "| searcher |" in text and "| controller |" in text
    for name in ("compare.md", "compare.json", "compare.png", "runs.sqlite"):
        assert (out / name).exists(), name
    res = json.loads((out / "compare.json").read_text())
    d = res["design"]
    assert {r["searcher"] for r in d["table"]} == set(compare.SEARCHER_NAMES)
    fresh = set(d["reeval"]["seeds"])
    p = DesignProblem(n_agents=20, dt=5e-4, time_limit=30.0, k=1, seed_pool=6)
    for run in d["runs"]:
        assert not fresh & set(run["seeds_seen"])           # never re-evaluated on seen seeds
        assert run["spent"] <= max(d["budgets"])
        assert all(h["spent"] <= run["budget"] for h in run["history"])
        for dd, ww in run["recommendations"].values():
            assert p.d_bounds[0] <= dd <= p.d_bounds[1] and p.w_bounds[0] <= ww <= p.w_bounds[1]
    assert not fresh & set(d["reference"]["seeds"])
    doors = res["doors"]
    assert [r["controller"] for r in doors["table"]] == ["always-open", "best-static", "density-threshold"]
    assert not set(doors["seeds"]) & set(doors["best_static_selection"]["seeds"])
    # rerun resumes from the store: no new simulations, same table
    assert main(["compare", "--out", str(out), "--part", "design", *TINY]) == 0
    res2 = json.loads((out / "compare.json").read_text())
    assert res2["design"]["simulations_executed"] == 0
    assert [r["J"] for r in res2["design"]["table"]] == [r["J"] for r in d["table"]]


def test_reeval_seed_overlap_is_caught(monkeypatch):
    import evacgym.agents.searchers as s

    p = DesignProblem(n_agents=20, dt=5e-4, time_limit=30.0, k=1, seed_pool=6)
    monkeypatch.setattr(s, "REEVAL_SEED_BASE", 0)  # fresh seeds would start inside the search pool
    with DesignEvaluator(p) as ev, pytest.raises(AssertionError, match="re-evaluation seeds"):
        compare.compare_designs(p, ev, searchers=["random"], budgets=[2], searcher_seeds=1, reeval_seeds=6,
                                reference_seeds=0, batch=2, progress=False)


def test_budgets_and_errors(tmp_path):
    assert compare.budgets_from_fractions([0.1, 0.25, 0.5, 1], 104, 2) == [10, 26, 52, 104]
    assert compare.budgets_from_fractions([0.001], 52, 1) == [1]
    with pytest.raises(ValueError, match="budget fractions"):
        compare.budgets_from_fractions([0], 52, 1)
    assert main(["compare", "--out", str(tmp_path), "--searchers", "grid,bogus"]) == 2
    assert main(["compare", "--out", str(tmp_path), "--budgets", "x"]) == 2


def test_two_level_ci():
    # one searcher seed: the ordinary t interval over the fresh seeds
    from evacgym.evaluation.stats import mean_ci

    m, ci = compare.two_level_ci([[1.0, 2.0, 4.0]])
    ref = mean_ci([1.0, 2.0, 4.0])
    assert m == pytest.approx(ref["mean"]) and ci == pytest.approx(ref["ci"])
    # identical designs across searcher seeds: the fresh-seed noise still counts (no zero-width interval)
    m, ci = compare.two_level_ci([[1.0, 2.0, 4.0]] * 3)
    assert ci == pytest.approx(ref["ci"])
    # different designs, no evaluation noise: the searcher-seed spread counts
    m, ci = compare.two_level_ci([[1.0, 1.0], [3.0, 3.0]])
    assert m == 2.0 and ci > 0


def test_compare_doors_alone_writes_compare_png(tmp_path, capsys):
    """Every compare writes compare.png, the doors part alone too (it used to write none)."""
    import matplotlib.image as mpimg

    out = tmp_path / "doors"
    assert main(["compare", "--out", str(out), "--part", "doors", "--workers", "0", "--no-progress", *DOORS]) == 0
    assert "compare.png" in capsys.readouterr().out
    img = mpimg.imread(out / "compare.png")
    assert img.shape[0] > 200 and img.shape[1] > 800  # one row of three panels
    res = json.loads((out / "compare.json").read_text())
    assert "design" not in res and res["doors"]["env"]["dt"] > 0
    # the figure shows the table's numbers: a panel per measurement, a bar per controller
    fig_rows = [r["controller"] for r in res["doors"]["table"]]
    assert fig_rows == ["always-open", "best-static", "density-threshold"]


def test_plot_refuses_an_empty_result(tmp_path):
    with pytest.raises(ValueError, match="nothing to plot"):
        compare._plot({"config": {}}, tmp_path / "x.png")
