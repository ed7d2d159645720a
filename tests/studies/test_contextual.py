"""The contextual design benchmark: the surrogate policy (numpy), its JSON form, the study's CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from evacgym.agents.contextual import SurrogatePolicy, normalise, poly_exponents
from evacgym.studies.contextual.study import (TRAIN_SEED_BASE, bootstrap_regret, test_contexts as make_test_contexts,
                                           training_points)

VD, NR, DB, WB = (1.0, 6.0), (100, 300), (2.0, 5.0), (2.0, 14.0)


def _synthetic(n=300, seed=0, noise=0.02):
    """A smooth objective whose argmax over (d, w) moves with the context:
    d* (normalised) = 0.6 v - 0.2, w* (normalised) = -0.5 n + 0.1."""
    rng = np.random.default_rng(seed)
    ctx = np.column_stack([rng.uniform(*VD, n), rng.integers(NR[0], NR[1] + 1, n)])
    des = np.column_stack([rng.uniform(*DB, n), rng.uniform(*WB, n)])
    y = _truth(ctx, des) + noise * rng.standard_normal(n)
    return ctx, des, y


def _optimum(ctx):
    v, nn = normalise(ctx[0], *VD), normalise(ctx[1], *NR)
    return 0.6 * v - 0.2, -0.5 * nn + 0.1


def _truth(ctx, des):
    ctx, des = np.atleast_2d(ctx), np.atleast_2d(des)
    v, nn = normalise(ctx[:, 0], *VD), normalise(ctx[:, 1], *NR)
    d, w = normalise(des[:, 0], *DB), normalise(des[:, 1], *WB)
    return 1.0 + 0.3 * v - (d - (0.6 * v - 0.2)) ** 2 - (w - (-0.5 * nn + 0.1)) ** 2


def _fit(seed=0, **kw):
    ctx, des, y = _synthetic()
    return SurrogatePolicy(VD, NR, DB, WB, seed=seed, **kw).fit(ctx, des, y)


def test_poly_exponents_counts():
    assert len(poly_exponents(4, 2)) == 15 and len(poly_exponents(4, 3)) == 35
    assert poly_exponents(4, 0) == [(0, 0, 0, 0)]


@pytest.mark.parametrize("ctx", [(1.5, 120), (3.0, 280), (5.5, 200), (4.2, 150)])
def test_surrogate_recovers_a_context_dependent_optimum(ctx):
    pol = _fit()
    assert pol.degree >= 2  # a quadratic is needed (a linear model has no interior argmax)
    d, w = pol.act(ctx)
    dn, wn = normalise(d, *DB), normalise(w, *WB)
    d_star, w_star = _optimum(ctx)
    assert abs(dn - d_star) < 0.1 and abs(wn - w_star) < 0.1, ((dn, wn), (d_star, w_star))
    # and the chosen design is nearly as good as the truth's optimum
    best = _truth(ctx, [(float(np.interp(d_star, [-1, 1], DB)), float(np.interp(w_star, [-1, 1], WB)))])[0]
    assert _truth(ctx, [(d, w)])[0] > best - 0.02


def test_surrogate_argmax_moves_with_the_context():
    pol = _fit()
    lo, hi = pol.act((1.2, 150)), pol.act((5.8, 150))
    assert hi[0] - lo[0] > 0.5 * (DB[1] - DB[0]) * 0.6  # d* rises with v_d (by 0.6 * 1.84 normalised)


def test_surrogate_json_round_trip():
    pol = _fit()
    again = SurrogatePolicy.from_dict(json.loads(json.dumps(pol.to_dict())))
    X = np.column_stack([np.linspace(1, 6, 7), np.linspace(100, 300, 7)])
    D = np.column_stack([np.linspace(2, 5, 7), np.linspace(14, 2, 7)])
    np.testing.assert_array_equal(pol.predict(X, D), again.predict(X, D))
    for c in X:
        assert pol.act(c) == again.act(c)
    assert again.degree == pol.degree and again.alpha == pol.alpha


def test_surrogate_is_deterministic_and_seed_changes_only_folds():
    a, b = _fit(seed=3).to_dict(), _fit(seed=3).to_dict()
    assert a == b
    c = _fit(seed=4).to_dict()
    assert [r["cv_mse"] for r in c["cv"]] != [r["cv_mse"] for r in a["cv"]]


def test_surrogate_errors():
    pol = SurrogatePolicy(VD, NR, DB, WB)
    with pytest.raises(RuntimeError, match="fit"):
        pol.act((3, 200))
    with pytest.raises(ValueError, match="one value per row"):
        pol.fit([(3, 200)] * 4, [(3, 6)] * 4, [1.0, 2.0])
    with pytest.raises(ValueError, match="finite"):
        pol.fit([(3, 200)] * 4, [(3, 6)] * 4, [1.0, np.nan, 2.0, 3.0])
    fitted = _fit()
    with pytest.raises(ValueError, match="n_agents=400 is outside the training range"):
        fitted.act((3.0, 400))
    with pytest.raises(ValueError, match="degrees"):
        SurrogatePolicy(degrees=(9,))


def test_contexts_and_training_points_are_deterministic_and_disjoint():
    a = make_test_contexts(6, VD, NR, seed=0)
    assert a == make_test_contexts(6, VD, NR, seed=0) and a != make_test_contexts(6, VD, NR, seed=1)
    assert all(VD[0] <= v <= VD[1] and NR[0] <= n <= NR[1] for v, n in a)
    # a Latin hypercube: one point per sixth of each axis
    assert sorted(int((v - VD[0]) / (VD[1] - VD[0]) * 6 - 1e-9) for v, _ in a) == list(range(6))
    tr = training_points(40, VD, NR, DB, WB, seed=0)
    assert tr == training_points(40, VD, NR, DB, WB, seed=0)
    assert [p[4] for p in tr] == [TRAIN_SEED_BASE + i for i in range(40)]
    assert not {(round(v, 2), n) for v, n, *_ in tr} & set(a)


def test_bootstrap_regret():
    opt = [[10.0, 10.0, 10.0], [5.0, 5.0, 5.0]]
    r = bootstrap_regret(opt, opt, reps=200)
    assert r["mean"] == 0 and r["ci"] == [0.0, 0.0] and r["within_5pct"] == 1.0
    m = [[9.0, 9.0, 9.0], [5.0, 5.0, 5.0]]
    r = bootstrap_regret(m, opt, reps=500)
    assert r["mean"] == pytest.approx(0.05) and r["per_context"] == pytest.approx([0.1, 0.0])
    assert r["ci"][0] == pytest.approx(0.0) and r["ci"][1] == pytest.approx(0.1)
    assert r["within_5pct"] == 0.5
    with pytest.raises(ValueError, match="equal"):
        bootstrap_regret([[1.0]], [[1.0, 2.0]])


TINY = ["contextual", "--workers", "0", "--no-progress", "--n-range", "20,30", "--test-contexts", "2", "--budget", "8",
        "--time-limit", "20", "--reference-seeds", "1", "--reeval-seeds", "2", "--ppo-envs", "2", "--bootstrap", "200"]


def test_cli_end_to_end_tiny_and_resume(tmp_path, capsys):
    from evacgym.cli import main

    out = tmp_path / "ctx"
    assert main(TINY + ["--out", str(out)]) == 0
    for name in ("contextual.json", "contextual.md", "contextual.png"):
        assert (out / name).stat().st_size > 0
    res = json.loads((out / "contextual.json").read_text())
    assert set(res["methods"]) == {"surrogate", "ppo", "grid", "cma", "tpe"}
    assert len(res["test_contexts"]) == 2 and res["per_context_budget"] == 4
    sur = res["methods"]["surrogate"]
    assert sur["train_simulations"] == 8 and sur["test_simulations"] == 0
    assert res["methods"]["ppo"]["train_simulations"] == 8
    for name in ("grid", "cma", "tpe"):
        assert res["methods"][name]["train_simulations"] == 0
        assert 1 <= res["methods"][name]["test_simulations"] <= 8
    for m in res["methods"].values():
        assert -1 < m["regret"] < 1 and m["regret_ci"][0] <= m["regret_ci"][1]
        assert len(m["per_context"]) == 2
    # the per-context grid is a sub-grid of the reference's coarse grid (its runs come from the cache)
    from evacgym.studies.contextual.study import COARSE_D, COARSE_W

    assert all(p["design"][0] in COARSE_D and p["design"][1] in COARSE_W for p in res["methods"]["grid"]["per_context"])
    # the saved policy acts again without simulating, and gives the recorded designs
    pol = SurrogatePolicy.from_dict(sur["policy"])
    assert [list(pol.act(c)) for c in res["test_contexts"]] == [p["design"] for p in sur["per_context"]]
    md = (out / "contextual.md").read_text()
    assert "| surrogate |" in md and "mean regret" in md
    # rerun: everything comes from the store, same result
    capsys.readouterr()
    assert main(TINY + ["--out", str(out)]) == 0
    again = json.loads((out / "contextual.json").read_text())
    assert again["simulations_executed"] == 0
    for name in res["methods"]:
        assert again["methods"][name]["per_context"] == res["methods"][name]["per_context"]


@pytest.mark.parametrize("flag,value,needle", [
    ("--vd-range", "0.5,3", "--vd-range must be two numbers LOW,HIGH with 1 <= LOW < HIGH <= 6"),
    ("--vd-range", "3", "--vd-range must be two numbers"),
    ("--n-range", "100,700", "--n-range must be two integers LOW,HIGH with 10 <= LOW < HIGH <= 600"),
    ("--n-range", "300,100", "--n-range must be two integers"),
    ("--methods", "surrogate,sac", "--methods must be a comma-separated subset of surrogate,ppo,grid,cma,tpe"),
    ("--budget", "2", "--budget must be >= max(--test-contexts, 3) = 6"),
])
def test_cli_bad_input_names_the_flag(tmp_path, capsys, flag, value, needle):
    from evacgym.cli import main

    assert main(["contextual", "--out", str(tmp_path / "x"), flag, value]) == 2
    err = capsys.readouterr().err
    assert needle in err and "\n" == err[-1] and err.count("\n") == 1
    assert not (tmp_path / "x" / "runs.sqlite").exists()


@pytest.mark.parametrize("flag,value", [("--test-contexts", "0"), ("--reeval-seeds", "0"), ("--time-limit", "-1")])
def test_cli_bad_numbers_are_usage_errors(tmp_path, capsys, flag, value):
    from evacgym.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["contextual", "--out", str(tmp_path / "x"), flag, value])
    assert exc.value.code == 2
    assert flag in capsys.readouterr().err
