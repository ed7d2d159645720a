"""Design searchers: tiny budgets on a tiny configuration; bounds, determinism, counting, reward."""

import numpy as np
import pytest

from evacgym.agents import (REEVAL_SEED_BASE, DesignProblem, GridSearcher, RandomSearcher, make_searcher, run_search,
                            run_searches, subgrid)
from evacgym.agents.design_problem import DesignEvaluator

TINY = dict(n_agents=20, dt=5e-4, time_limit=30.0, k=1, seed_pool=8)


@pytest.fixture(scope="module")
def problem():
    return DesignProblem(**TINY)


@pytest.fixture(scope="module")
def evaluator(problem):
    return DesignEvaluator(problem)


def _in_box(problem, design):
    d, w = design
    return problem.d_bounds[0] <= d <= problem.d_bounds[1] and problem.w_bounds[0] <= w <= problem.w_bounds[1]


@pytest.mark.parametrize("name", ["grid", "random", "cma", "tpe", "ppo", "sac"])
def test_every_searcher_tiny_budget_in_bounds_and_deterministic(name, problem, evaluator):
    kw = {"n_designs": 4} if name == "grid" else {}
    budget = 8
    runs = [run_search(make_searcher(name, problem, seed=5, **kw), evaluator, budget, checkpoints=[4]) for _ in range(2)]
    a, b = runs
    assert a.recommendations == b.recommendations  # same seed -> same design
    assert [h["d"] for h in a.history] == [h["d"] for h in b.history]
    assert a.spent <= budget and a.spent == sum(len(h["seeds"]) for h in a.history)
    assert set(a.recommendations) >= {4, 8}
    for design in a.recommendations.values():
        assert _in_box(problem, design)
    for h in a.history:
        assert _in_box(problem, (h["d"], h["w"]))
        assert all(0 <= s < problem.seed_pool for s in h["seeds"])
        assert np.isfinite(h["reward"])


def test_same_design_alone_or_in_lockstep(problem, evaluator):
    """Global RNGs are private per searcher: interleaving with others changes nothing."""
    alone = run_search(make_searcher("cma", problem, seed=2, batch=4), evaluator, 8)
    mixed = run_searches([(make_searcher("cma", problem, seed=2, batch=4), 8),
                          (make_searcher("cma", problem, seed=3, batch=4), 8),
                          (make_searcher("ppo", problem, seed=2), 8)], evaluator)
    assert mixed[0].recommendations == alone.recommendations
    assert [h["w"] for h in mixed[0].history] == [h["w"] for h in alone.history]


def test_evaluator_reward_equals_env_reward(problem, evaluator):
    env = problem.make_env()
    env.reset(seed=0, options={"seeds": [1, 3]})
    d, w = 3.3, 7.7
    _, r, *_, info = env.step(problem.to_action(d, w))
    dd, ww = info["d"], info["w"]
    ev = evaluator.evaluate(dd, ww, [1, 3])
    assert ev.reward == pytest.approx(r, rel=1e-9, abs=1e-12)
    assert ev.flow == pytest.approx(info["flow"]) and ev.mean_overlap == pytest.approx(info["mean_overlap"])
    assert ev.ref_flow == pytest.approx(info["reference"]["flow"])


def test_counting_and_cache(problem):
    ev = DesignEvaluator(problem)
    run = run_search(RandomSearcher(problem, seed=0, batch=3), ev, 7)
    assert run.spent == 7 and len(run.history) == 7
    before = ev.runs_executed
    run2 = run_search(RandomSearcher(problem, seed=0, batch=3), ev, 7)
    assert ev.runs_executed == before  # cached: no new simulations, still counted as spent
    assert run2.spent == 7


def test_grid_uses_common_seeds_and_subgrid(problem, evaluator):
    g = GridSearcher(problem, seed=1, n_designs=6)
    assert len(g.designs) <= 6 and set(g.designs) <= set(problem.grid)
    run = run_search(g, evaluator, 100)
    assert run.spent == len(g.designs)  # the grid stops when it is done
    assert len({tuple(h["seeds"]) for h in run.history}) == 1
    assert subgrid(problem.d_grid, problem.w_grid, 1000) == problem.grid
    assert len(subgrid(problem.d_grid, problem.w_grid, 5)) == 5


def test_reeval_seeds_are_outside_the_pool(problem):
    assert REEVAL_SEED_BASE > problem.seed_pool


def test_clear_errors(problem, evaluator):
    with pytest.raises(ValueError, match="searcher must be one of"):
        make_searcher("nope", problem)
    with pytest.raises(ValueError, match="budget"):
        run_search(RandomSearcher(problem), evaluator, 0)
    with pytest.raises(ValueError, match="seed"):
        RandomSearcher(problem, seed=-1)
    with pytest.raises(ValueError, match="n_agents"):
        DesignProblem(n_agents=0)
    with pytest.raises(ValueError, match="seed_pool"):
        DesignProblem(seed_pool=None)
    with pytest.raises(ValueError, match="hyper"):
        make_searcher("ppo", problem, bogus=1)


def test_a_reading_reaches_the_env_and_the_evaluator_alike():
    """Under a reading the evaluator's runs are the env's (same reward), differ from the engine's
    options, and the problem's record names the reading."""
    read = DesignProblem(**TINY, reading="exit-slip")
    env = read.make_env()
    assert env.reading == "exit-slip"
    env.reset(seed=0, options={"seeds": [2]})
    _, r, *_, info = env.step(read.to_action(4.0, 6.0))
    ev = DesignEvaluator(read).evaluate(info["d"], info["w"], [2])
    assert ev.reward == pytest.approx(r, rel=1e-9, abs=1e-12)
    plain = DesignEvaluator(DesignProblem(**TINY)).evaluate(info["d"], info["w"], [2])
    assert plain.flow != ev.flow  # the reading changes the runs (removal, wall frictions)
    assert read.to_dict()["reading"] == "exit-slip" and "reading" not in DesignProblem(**TINY).to_dict()
