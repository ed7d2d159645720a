"""evacgym.agents — controllers, policies and design searchers (they act on :mod:`evacgym.envs`).

Layering: this package imports :mod:`evacgym.sfm`, :mod:`evacgym.runs` (executors, stores, sweep
tasks, statistics) and :mod:`evacgym.envs`. The searchers take their evaluator as an argument
(:class:`evacgym.agents.design_problem.DesignEvaluator`, or any object with ``evaluate_many``).
"""
from .sfm_policy import sfm_policy  # noqa: F401
from .design_problem import (REEVAL_SEED_BASE, DesignEvaluator, DesignProblem, Evaluation, Evaluator,  # noqa: F401
                             evaluation_from_rows)
from .searcher_base import DesignSearcher  # noqa: F401
from .searchers import (SEARCHERS, CMAESSearcher, GridSearcher, PPOSearcher, RandomSearcher,  # noqa: F401
                        SACSearcher, TPESearcher, make_searcher, subgrid, sublattice)
from .search_driver import SearchRun, run_search, run_searches  # noqa: F401
from .door_controllers import (AlwaysOpen, DensityThreshold, PolicyController, StaticOpening,  # noqa: F401
                               evaluate_controller)
