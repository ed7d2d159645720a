"""The gp searcher (optuna's GPSampler) and the coarse box grid of a many-number design family."""

import math

import numpy as np
import pytest

from evacgym.agents import DesignProblem, make_searcher, run_search
from evacgym.agents.design_problem import DesignEvaluator
from evacgym.agents.searchers import SEARCHERS, GPSearcher, GridSearcher, box_grid, sublattice

TINY = dict(n_agents=20, dt=5e-4, time_limit=30.0, k=1, seed_pool=8)


@pytest.fixture(scope="module")
def fv():
    return DesignProblem(family="free-vestibule", **TINY)


def _in_box(problem, design):
    return all(lo - 1e-12 <= v <= hi + 1e-12 for v, (lo, hi) in zip(design, problem.bounds.values()))


def test_gp_is_registered_deterministic_and_in_bounds(fv):
    pytest.importorskip("torch")
    assert SEARCHERS["gp"] is GPSearcher
    with DesignEvaluator(fv) as ev:
        # budget past the 3 startup trials, so the GP itself proposes designs
        runs = [run_search(make_searcher("gp", fv, seed=3, batch=2, n_startup=3), ev, 8, checkpoints=[4])
                for _ in range(2)]
        other = run_search(make_searcher("gp", fv, seed=4, batch=2, n_startup=3), ev, 8)
    a, b = runs
    assert a.recommendations == b.recommendations and set(a.recommendations) >= {4, 8}
    assert [h["design"] for h in a.history] == [h["design"] for h in b.history]
    assert [h["design"] for h in a.history] != [h["design"] for h in other.history]
    assert a.spent == 8 and len(a.history) == 8
    for h in a.history:
        assert _in_box(fv, tuple(h["design"].values())) and np.isfinite(h["reward"])
    # the GP's proposals after the startup are not the startup sampler's: it was fitted and used
    assert len({tuple(h["design"].values()) for h in a.history}) == 8
    best = max(a.history, key=lambda h: h["reward"])
    assert a.design == tuple(best["design"].values())  # recommends the best trial


def test_gp_differs_from_tpe_once_the_model_proposes(fv):
    pytest.importorskip("torch")
    with DesignEvaluator(fv) as ev:
        g = run_search(make_searcher("gp", fv, seed=1, batch=2, n_startup=2), ev, 6)
        t = run_search(make_searcher("tpe", fv, seed=1, batch=2, n_startup=2), ev, 6)
    # same seeded random start, then each model its own proposals
    assert [h["design"] for h in g.history[:2]] == [h["design"] for h in t.history[:2]]
    assert [h["design"] for h in g.history[2:]] != [h["design"] for h in t.history[2:]]


def test_box_grid_levels_and_counts():
    bounds = [(0.0, 1.0)] * 10
    for n in (1, 20, 100, 300, 1000):
        g = box_grid([[0.5]] * 10, bounds, n)
        assert 1 <= len(g) <= n and len(set(g)) == len(g)
        assert len(g) > n / 2 or n < 2  # as many as fit: within a factor 2 of the budget
        for j in range(10):
            levels = sorted({x[j] for x in g})
            c = len(levels)
            assert levels == pytest.approx([(i + 0.5) / c for i in range(c)])  # cell centres
    assert box_grid([[0.5]] * 10, bounds, 1) == [tuple([0.5] * 10)]
    assert len(box_grid([[0.5]] * 10, bounds, 100)) == 96  # 2^5 * 3
    # a fixed parameter (lo == hi) keeps its value; a lattice parameter keeps its lattice
    g = box_grid([[2.0], [0.0], [1.0, 2.0, 3.0]], [(2.0, 2.0), (-1.0, 1.0), (1.0, 3.0)], 6)
    assert {x[0] for x in g} == {2.0} and {x[2] for x in g} <= {1.0, 2.0, 3.0} and len(g) == 6
    # no continuous parameter: exactly the sub-lattice
    lats = [[2, 3, 4, 5], list(range(2, 15))]
    assert box_grid(lats, [(2, 5), (2, 14)], 10) == sublattice(lats, 10)
    with pytest.raises(ValueError, match="n_designs"):
        box_grid([[0.0]], [(0.0, 1.0)], 0)


def test_grid_spreads_over_the_box_of_a_family_without_lattice(fv):
    assert len(fv.grid) == 1
    g = GridSearcher(fv, n_designs=8)
    assert g.box and g.info()["box"] and len(g.designs) == 8
    assert all(_in_box(fv, x) for x in g.designs)
    paper = GridSearcher(DesignProblem(**TINY), n_designs=10)  # the paper's grid: as before
    assert not paper.box and paper.designs == sublattice(paper.problem.lattices, 10)
    with pytest.raises(ValueError, match="n_designs"):
        GridSearcher(fv)
    assert math.prod(len({x[j] for x in g.designs}) for j in range(fv.dim)) == 8
