"""evacgym compare: every searcher on a tiny budget, fresh re-evaluation seeds (asserted), outputs."""

import json

import pytest

from evacgym.agents import DesignProblem
from evacgym.agents.design_problem import DesignEvaluator
from evacgym.cli import main
from evacgym.studies.compare import study as compare

TINY = ["--layout", "one-door", "--n-agents", "20", "--dt", "5e-4", "--time-limit", "30", "--k", "1", "--seed-pool", "6",
        "--budgets", "0.1", "--searcher-seeds", "1", "--reeval-seeds", "2", "--reference-seeds", "1",
        "--batch", "2", "--workers", "0", "--no-progress"]
DOORS = ["--door-layout", "one-door", "--door-n-agents", "20", "--door-time-limit", "10", "--door-seeds", "2", "--door-select-seeds", "1",
         "--controllers", "always-open,best-static,density-threshold"]


def test_compare_cli_end_to_end(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", "--out", str(out), *TINY, *DOORS]) == 0
    text = capsys.readouterr().out
    assert "| searcher |" in text and "| controller |" in text
    for name in ("compare.md", "compare.json", "compare.png", "runs.sqlite"):
        assert (out / name).exists(), name
    res = json.loads((out / "compare.json").read_text())
    d = res["design"]["one-door"]
    assert {r["searcher"] for r in d["table"]} == set(compare.SEARCHER_NAMES)
    fresh = set(d["reeval"]["seeds"])
    p = DesignProblem(n_agents=20, dt=5e-4, time_limit=30.0, k=1, seed_pool=6)
    assert "design_summary" in res and (out / "summary.png").exists()
    for run in d["runs"]:
        assert not fresh & set(run["seeds_seen"])           # never re-evaluated on seen seeds
        assert run["spent"] <= max(d["budgets"])
        assert all(h["spent"] <= run["budget"] for h in run["history"])
        for dd, ww in run["recommendations"].values():
            assert p.d_bounds[0] <= dd <= p.d_bounds[1] and p.w_bounds[0] <= ww <= p.w_bounds[1]
            assert dd == round(dd) and ww == round(ww)      # --resolution 1 (default): whole diameters
        for h in run["history"]:
            assert h["d"] == round(h["d"]) and h["w"] == round(h["w"])
    assert not fresh & set(d["reference"]["seeds"])
    doors = res["doors"]["one-door"]
    assert [r["controller"] for r in doors["table"]] == ["always-open", "best-static", "density-threshold"]
    assert not set(doors["seeds"]) & set(doors["best_static_selection"]["seeds"])
    # rerun resumes from the store: no new simulations, same table
    assert main(["compare", "--out", str(out), "--part", "design", *TINY]) == 0
    res2 = json.loads((out / "compare.json").read_text())
    assert res2["design"]["one-door"]["simulations_executed"] == 0
    assert [r["J"] for r in res2["design"]["one-door"]["table"]] == [r["J"] for r in d["table"]]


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
    from evacgym.runs.stats import mean_ci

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
    assert "design" not in res and res["doors"]["one-door"]["env"]["dt"] > 0
    # the figure shows the table's numbers: a panel per measurement, a bar per controller
    fig_rows = [r["controller"] for r in res["doors"]["one-door"]["table"]]
    assert fig_rows == ["always-open", "best-static", "density-threshold"]


def test_plot_refuses_an_empty_result(tmp_path):
    with pytest.raises(ValueError, match="nothing to plot"):
        compare._plot({"config": {}}, tmp_path / "x.png")


def test_design_summary_scores_and_budget_to_ci():
    """The summary: score = J / J*, IQM with a bootstrap interval, and the budget from which on the
    searcher stays within the optimum's interval (a dip at a larger budget moves it)."""
    def res(layout, js_by_budget, opt_J=10.0, opt_ci=0.5):
        table = [{"searcher": "cma", "budget": b, "fraction": b / 104, "J": sum(js) / len(js),
                  "runs": [{"J": j} for j in js]} for b, js in js_by_budget.items()]
        return {"searchers": ["cma"], "grid_budget": 104, "table": table,
                "problem": {"d_grid": [2, 3, 4, 5], "w_grid": list(range(2, 15))},
                "reference": {"seeds": list(range(10)), "J_optimum": {"reeval": {"J": opt_J, "J_ci": opt_ci}}}}

    by = {"one-door": res("one-door", {4: [8.0, 9.0, 9.6], 26: [9.8, 9.9, 9.0], 104: [9.7, 9.8, 10.1]}),
          "two-door": res("two-door", {4: [9.0, 9.0, 9.0], 26: [9.6, 9.6, 9.6], 104: [9.2, 9.4, 9.5]})}
    s = compare.design_summary(by, reps=200)
    one = next(r for r in s["budget_to_ci"] if r["layout"] == "one-door")
    two = next(r for r in s["budget_to_ci"] if r["layout"] == "two-door")
    assert one["budget_to_ci"] == 26 and one["budget_to_ci_all"] == 104      # 9.0 < 9.5 at 26
    assert one["budget_to_ci_fraction"] == pytest.approx(26 / 104)
    assert one["budget_to_ci_fraction_of_reference"] == pytest.approx(26 / 520)
    assert two["budget_to_ci"] is None                                        # 9.6 at 26, then 9.37 at 104: it dips
    c26 = next(c for c in s["curves"] if c["fraction"] == pytest.approx(26 / 104))
    assert c26["n_runs"] == 6 and c26["within_ci"] == pytest.approx(5 / 6)
    lo, hi = c26["score_iqm_ci"]
    assert lo <= c26["score_iqm"] <= hi and 0.9 < c26["score_iqm"] < 1.0


def test_iqm_and_stratified_bootstrap():
    from evacgym.runs.stats import iqm, stratified_bootstrap_ci

    assert iqm([1, 2, 3, 4, 100, 5, 6, 7]) == pytest.approx(4.5)        # the middle half: 3, 4, 5, 6
    m, lo, hi = stratified_bootstrap_ci([[1.0] * 5, [2.0] * 5], reps=100)
    assert m == lo == hi == 1.5                                            # no spread inside strata
    m, lo, hi = stratified_bootstrap_ci([[0.0, 1.0, 2.0, 3.0], [10.0, 11.0, 12.0, 13.0]], reps=500)
    assert lo < m < hi
    assert stratified_bootstrap_ci([[0.0, 1.0, 2.0, 3.0], [10.0, 11.0, 12.0, 13.0]], reps=500) == (m, lo, hi)
    with pytest.raises(ValueError, match="strata"):
        stratified_bootstrap_ci([[1.0], []])
    with pytest.raises(ValueError, match="reps"):
        stratified_bootstrap_ci([[1.0]], reps=5)


def test_pooled_ppo_row_counts_training_seeds():
    base = [{"seed": s, "flow": 5.0, "t_e": 20.0, "mean_overlap": 0.01, "finished": True, "return": -2.0,
             "mean_inner_density": 2.0, "mean_opening": 1.0} for s in range(4)]

    def model(f):
        return [dict(e, flow=f + 0.1 * e["seed"]) for e in base]

    row = compare._pooled_row("ppo (2 seeds)", [model(6.0), model(4.0)], base)
    assert row["J"] == pytest.approx(5.15) and row["dJ_vs_best_static"]["mean"] == pytest.approx(0.15)
    assert row["J_ci"] > 1.0          # the two training seeds disagree by 2 p/s: a wide interval
    assert row["n"] == 8 and row["n_unfinished"] == 0


def test_pooled_row_keeps_each_column_one_crowd_when_a_model_misses_one():
    """Two models equal but for crowd 0, which the second did not finish: the pooled ΔJ is over
    crowds 1-3 for both (each column one crowd), not a shifted pairing of crowd j with crowd j + 1."""
    base = [{"seed": s, "flow": 5.0, "flow_censored": 5.0, "t_e": 20.0, "mean_overlap": 0.01, "finished": True,
             "return": -2.0, "mean_inner_density": 2.0, "mean_opening": 1.0} for s in range(4)]
    a = [dict(e, flow=5.0 + e["seed"], flow_censored=5.0 + e["seed"]) for e in base]
    b = [dict(e, flow=None, flow_censored=4.5, t_e=None, finished=False) if e["seed"] == 0 else dict(e) for e in a]
    row = compare._pooled_row("ppo (2 seeds)", [a, b], base)
    d = row["dJ_vs_best_static"]
    assert d["mean"] == pytest.approx(2.0) and d["n"] == 6  # crowds 1, 2, 3: +1, +2, +3 in both models
    assert d["ci"] == pytest.approx(compare.two_level_ci([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]])[1])
    assert row["unfinished_where_best_static_finished"] == 1
    c = row["dJ_censored_vs_best_static"]  # every crowd, the unfinished one at its bound (4.5 − 5)
    assert c["n"] == 8 and c["mean"] == pytest.approx((0 + 1 + 2 + 3 + (-0.5) + 1 + 2 + 3) / 8)
    from evacgym.studies.compare.report import _unfinished_text

    text = _unfinished_text(row)
    assert "left 1 crowd(s) unfinished that the best static opening evacuated" in text and "flatters it" in text
    assert _unfinished_text(dict(row, unfinished_where_best_static_finished=0)) == ""


def test_design_problem_resolution_rounds_to_the_lattice():
    p = DesignProblem(n_agents=20, resolution=1)
    assert p.clip(3.49, 7.51) == (3.0, 8.0) and p.clip(1.2, 14.9) == (2.0, 14.0)
    assert DesignProblem(n_agents=20).clip(3.3, 4.4) == (3.3, 4.4)
    assert "resolution" not in p.env_kwargs()
    with pytest.raises(ValueError, match="resolution"):
        DesignProblem(n_agents=20, resolution=0)


def test_compare_both_layouts_share_a_store_and_a_summary(tmp_path, capsys):
    out = tmp_path / "both"
    args = [a for a in TINY if a not in ("--layout", "one-door")]
    assert main(["compare", "--out", str(out), "--part", "design", "--layout", "one-door,two-door",
                 "--searchers", "grid,random", *args]) == 0
    text = capsys.readouterr().out
    res = json.loads((out / "compare.json").read_text())
    assert list(res["design"]) == ["one-door", "two-door"]
    assert {r["layout"] for r in res["design_summary"]["budget_to_ci"]} == {"one-door", "two-door"}
    assert "## Summary across layouts" in text and "two-door" in text
    assert main(["compare", "--out", str(tmp_path / "x"), "--layout", "one-door,three-door"]) == 2


def test_iqm_is_scipys_trim_mean():
    import numpy as np

    from evacgym.runs.stats import iqm

    trim_mean = pytest.importorskip("scipy.stats").trim_mean   # the reference rliable uses
    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 5, 8, 13, 40):
        x = rng.normal(size=n)
        assert iqm(x) == pytest.approx(trim_mean(x, 0.25), abs=1e-12)
