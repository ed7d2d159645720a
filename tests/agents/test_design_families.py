"""Design problems, searchers and ``evacgym compare`` over any scene family's n-number design: the
test pillar family (3 numbers), free-vestibule (5) and a family scored without a reference scene;
the paper's (d, w) problems keep their form."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from evacgym.agents import DesignProblem, make_searcher, run_search, subgrid, sublattice
from evacgym.agents.design_problem import DesignEvaluator, evaluation_from_rows
from evacgym.cli import main
from evacgym.envs.design import DesignEnv, VestibuleDesignEnv
from evacgym.envs.rewards import design_reward
from evacgym.sfm import register_family
from evacgym.sfm.families import unregister_family
from pillar_family import PILLAR

TINY = dict(n_agents=15, dt=1e-3, time_limit=30.0, k=1, seed_pool=6)


@pytest.fixture(scope="module")
def pillar():
    register_family(PILLAR)
    yield PILLAR
    unregister_family(PILLAR.name)


@pytest.fixture(scope="module")
def problem(pillar):
    return DesignProblem(family="pillar-test", lattice={"radius": (0.3, 0.6)}, **TINY)


@pytest.fixture(scope="module")
def evaluator(problem):
    with DesignEvaluator(problem) as ev:
        yield ev


def _in_box(problem, design) -> bool:
    return len(design) == problem.dim and all(lo - 1e-12 <= v <= hi + 1e-12
                                              for v, (lo, hi) in zip(design, problem.bounds.values()))


def test_a_pillar_problem_reads_the_schema(problem):
    assert problem.family == problem.layout == "pillar-test" and not problem.paper
    assert problem.names == ("distance", "offset", "radius")
    lo, hi = PILLAR.box()
    assert [b[0] for b in problem.bounds.values()] == list(lo) and [b[1] for b in problem.bounds.values()] == list(hi)
    assert problem.grid == [(2.5, 0.0, 0.3), (2.5, 0.0, 0.6)] and problem.grid_budget == 2
    assert problem.reference == "paired" and problem.d_grid is None and problem.d_bounds is None
    assert isinstance(problem.make_env(), DesignEnv) and not isinstance(problem.make_env(), VestibuleDesignEnv)
    x = (3.0, -1.0, 0.4)
    assert problem.as_design({"radius": 0.4, "offset": -1.0, "distance": 3.0}) == x == problem.as_design(list(x))
    assert problem.to_design(problem.to_action(*x)) == pytest.approx(x)
    assert problem.clip(9.0, -9.0, 0.5) == (4.0, -2.0, 0.5)
    d = problem.to_dict()
    assert d["family"] == "pillar-test" and d["params"] == list(problem.names)
    assert d["lattice"]["radius"] == [0.3, 0.6] and d["bounds"]["offset"] == [-2.0, 2.0]
    json.dumps(d)


def test_bad_family_problems_name_what_is_wrong(pillar):
    with pytest.raises(ValueError, match="has no parameter"):
        DesignProblem(family="pillar-test", bounds={"height": (0, 1)}, **TINY)
    with pytest.raises(ValueError, match="d_bounds/d_grid: family 'pillar-test' has no parameter 'd'"):
        DesignProblem(family="pillar-test", d_bounds=(2, 4), **TINY)
    with pytest.raises(ValueError, match=r"radius must be in \[0.2, 0.8\] m"):
        DesignProblem(family="pillar-test", bounds={"radius": (0.1, 0.5)}, **TINY)
    with pytest.raises(ValueError, match="outside"):
        DesignProblem(family="pillar-test", bounds={"radius": (0.2, 0.4)}, lattice={"radius": (0.5,)}, **TINY)
    with pytest.raises(ValueError, match="family and layout"):
        DesignProblem(family="pillar-test", layout="one-door", **TINY)
    with pytest.raises(ValueError, match="family: layout must be a registered scene family"):
        DesignProblem(family="no-such-family", **TINY)
    p = DesignProblem(family="pillar-test", **TINY)
    with pytest.raises(ValueError, match="has 3 values"):
        p.as_design(1.0, 2.0)
    with pytest.raises(ValueError, match="missing"):
        p.as_design({"radius": 0.3})


def test_pillar_evaluation_is_the_design_env_reward_and_its_tasks_carry_the_design(problem, evaluator):
    x = (3.0, 0.5, 0.4)
    t = evaluator.design_task(x, 3)
    assert t.layout == "pillar-test" and t.d is None and t.w is None
    assert dict(t.design) == {"distance": 3.0, "offset": 0.5, "radius": 0.4}
    ref = evaluator._reference_task(3)
    assert (ref.layout, ref.w, ref.design) == ("none", 4.0, ())
    env = problem.make_env()
    env.reset(seed=0, options={"seeds": [1, 3]})
    _, r, *_, info = env.step(problem.to_action(*x))
    got = tuple(info["design"][n] for n in problem.names)
    ev = evaluator.evaluate(got, [1, 3])
    assert ev.reward == pytest.approx(r, rel=1e-9, abs=1e-12) and r != 0.0
    assert ev.flow == pytest.approx(info["flow"]) and ev.ref_flow == pytest.approx(info["reference"]["flow"])
    assert ev.design == pytest.approx(got) and ev.d is None and ev.design_values["radius"] == pytest.approx(0.4)
    assert evaluator.evaluate(*got, [1, 3]).reward == ev.reward  # (*design, seeds) as well


def test_without_a_reference_scene_the_score_is_raw(pillar):
    p = DesignProblem(family="pillar-test", reference=None, **TINY)
    x = (2.5, 0.0, 0.5)
    with DesignEvaluator(p) as ev:
        e = ev.evaluate(x, [0, 2])
        assert ev.reference_seeds == set() and e.ref_flow is None
        assert all(t["layout"] == "pillar-test" for t in ev.runs.rows.values())
    assert e.reward == pytest.approx(sum(design_reward(e.flow, e.mean_overlap, None, None)))
    env = p.make_env()
    env.reset(seed=0, options={"seeds": [0, 2]})
    _, r, *_ = env.step(p.to_action(*x))
    assert e.reward == pytest.approx(r, rel=1e-9, abs=1e-12)
    rows = [{"status": "ok", "finished": True, "flow": 2.0, "evacuated": 14, "mean_overlap": 0.01}]
    assert evaluation_from_rows(p, x, [0], rows, None).reward == pytest.approx(sum(design_reward(2.0, 0.01, None, None)))
    with pytest.raises(ValueError, match="refs"):
        evaluation_from_rows(DesignProblem(family="pillar-test", **TINY), x, [0], rows, None)


@pytest.mark.parametrize("name", ["grid", "random", "cma", "tpe", "ppo", "sac"])
def test_every_searcher_on_the_pillar_family(name, problem, evaluator):
    kw = {"n_designs": 2} if name == "grid" else {"batch": 2}
    runs = [run_search(make_searcher(name, problem, seed=3, **kw), evaluator, 4, checkpoints=[2]) for _ in range(2)]
    a, b = runs
    assert a.recommendations == b.recommendations and a.history == b.history  # same seed, same search
    assert set(a.recommendations) >= {2, 4} and 0 < a.spent <= 4
    for design in a.recommendations.values():
        assert _in_box(problem, design)
    for h in a.history:
        assert set(h["design"]) == set(problem.names) and "d" not in h
        assert _in_box(problem, tuple(h["design"][n] for n in problem.names)) and np.isfinite(h["reward"])
    if name == "grid":
        assert {tuple(h["design"].values()) for h in a.history} == set(problem.grid)
    else:  # continuous searchers leave the one-point-per-parameter lattice
        assert len({tuple(h["design"].values()) for h in a.history}) > 1


def test_sublattice_spreads_n_dims_and_is_subgrid_in_two():
    lats = [(1.0, 2.0, 3.0), (0.0, 1.0, 2.0, 3.0, 4.0), (10.0, 20.0, 30.0, 40.0)]
    for n in (1, 5, 12, 30, 59, 60, 100):
        pts = sublattice(lats, n)
        assert len(pts) == len(set(pts)) and len(pts) <= max(n, 1)
        assert all(all(v in lat for v, lat in zip(x, lats)) for x in pts)
        # as many points as some per-parameter counts allow
        best = max(a * b * c for a in range(1, 4) for b in range(1, 6) for c in range(1, 5) if a * b * c <= n)
        assert len(pts) == best
    assert sublattice(lats, 60) == [(a, b, c) for a in lats[0] for b in lats[1] for c in lats[2]]
    # balanced: 12 points as 2 x 3 x 2 (shares 2/3, 3/5, 1/2), not 3 x 1 x 4 or 1 x 3 x 4
    assert [len({x[i] for x in sublattice(lats, 12)}) for i in range(3)] == [2, 3, 2]
    assert sublattice([lats[0], lats[1], (7.0,)], 1) == [(2.0, 2.0, 7.0)]  # one point: every lattice's middle
    d, w = (2.0, 3.0, 4.0, 5.0), tuple(float(v) for v in range(2, 15))
    for n in (1, 3, 5, 10, 26, 52):
        assert sublattice([d, w], n) == subgrid(d, w, n)
    with pytest.raises(ValueError, match="n_designs"):
        sublattice(lats, 0)


def test_free_vestibule_five_numbers_by_random_and_cma():
    p = DesignProblem(family="free-vestibule", **TINY)
    assert p.names == ("d", "w", "offset", "w2", "offset2") and not p.paper and p.dim == 5
    cma = make_searcher("cma", p, seed=1)
    assert cma.batch == 4 + math.floor(3 * math.log(5))  # the CMA-ES default population in 5 dimensions
    with DesignEvaluator(p) as ev:
        for s, budget in ((make_searcher("random", p, seed=1, batch=3), 3), (cma, cma.batch)):
            run = run_search(s, ev, budget)
            assert run.spent == budget and len(run.recommendations[budget]) == 5
            assert _in_box(p, run.design)
            xs = [tuple(h["design"][n] for n in p.names) for h in run.history]
            assert all(_in_box(p, x) for x in xs) and len(set(xs)) == len(xs)
            assert all(list(h["design"]) == list(p.names) and "d" not in h for h in run.history)
            assert len({x[3] for x in xs}) > 1  # the second door's width varies too (all five dimensions move)
            assert all(np.isfinite(h["reward"]) for h in run.history)


def test_the_paper_problems_keep_their_form():
    p = DesignProblem(n_agents=20, dt=5e-4, time_limit=30.0)
    assert p.paper and isinstance(p.make_env(), VestibuleDesignEnv)
    assert list(p.to_dict()) == ["layout", "d_bounds", "w_bounds", "d_grid", "w_grid", "v_d", "n_agents", "k",
                                 "seed_pool", "dt", "time_limit", "evac_fraction", "flow_weight", "overlap_weight",
                                 "resolution"]
    assert p.grid == [(d, w) for d in p.d_grid for w in p.w_grid] and len(p.grid) == 52
    assert p.design_fields((4.0, 6.0)) == {"d": 4.0, "w": 6.0}
    assert DesignProblem(layout="two-door", n_agents=20).family == "two-door"
    assert make_searcher("cma", p).batch == 6


def test_compare_takes_a_family_end_to_end(pillar, tmp_path, capsys):
    out = tmp_path / "pillar"
    argv = ["compare", "--out", str(out), "--part", "design", "--family", "pillar-test", "--lattice", "radius=0.3,0.6",
            "--n-agents", "15", "--dt", "1e-3", "--time-limit", "30", "--k", "1", "--seed-pool", "4",
            "--budgets", "1", "--searcher-seeds", "1", "--reeval-seeds", "2", "--reference-seeds", "1",
            "--batch", "2", "--workers", "0", "--no-progress"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "(distance, offset, radius)" in text and "| searcher |" in text
    res = json.loads((out / "compare.json").read_text())
    assert res["config"]["args"]["lattice"] == ["radius=0.3,0.6"]
    d = res["design"]["pillar-test"]
    assert d["problem"]["family"] == "pillar-test" and d["problem"]["lattice"]["radius"] == [0.3, 0.6]
    assert {r["searcher"] for r in d["table"]} == {"grid", "random", "cma", "tpe", "ppo", "sac"}
    assert [tuple(r["design"].values()) for r in d["reference"]["table"]] == [(2.5, 0.0, 0.3), (2.5, 0.0, 0.6)]
    assert set(d["reference"]["J_optimum"]["design"]) == {"distance", "offset", "radius"}
    fresh = set(d["reeval"]["seeds"])
    p = DesignProblem(family="pillar-test", **TINY)
    for run in d["runs"]:
        assert not fresh & set(run["seeds_seen"])
        for rec in run["recommendations"].values():
            assert _in_box(p, tuple(rec))
        assert all(set(h["design"]) == set(p.names) for h in run["history"])
    for row in d["table"]:
        assert all(set(x["design"]) == set(p.names) and x["J"] > 0 for x in row["runs"])
    assert "design_summary" in res and (out / "summary.png").exists() and (out / "compare.png").exists()
    # the door part takes only families with sliding doors; an unknown family is refused
    assert main(["compare", "--out", str(tmp_path / "x"), "--part", "doors", "--door-layout", "pillar-test"]) == 2
    assert "--door-layout" in capsys.readouterr().err
    assert main(["compare", "--out", str(tmp_path / "y"), "--family", "no-such-family"]) == 2
    assert main(["compare", "--out", str(tmp_path / "z"), "--family", "pillar-test", "--lattice", "height=1"]) == 2
    assert "--lattice" in capsys.readouterr().err
