"""evacgym.agents — controllers, policies and design searchers (they act on :mod:`evacgym.envs`).

Layering: this package imports :mod:`evacgym.sfm` and :mod:`evacgym.envs` only; running simulations
in bulk (executors, stores, sweeps) is :mod:`evacgym.evaluation`'s job, so the searchers take their
evaluator as an argument (:class:`evacgym.agents.design_evaluator.DesignEvaluator`).
"""
from .sfm_policy import sfm_policy  # noqa: F401
from .grid_search import GridSearchResult, best_point  # noqa: F401
from .design_problem import REEVAL_SEED_BASE, DesignProblem, Evaluation, Evaluator, evaluation_from_rows  # noqa: F401
from .searcher_base import DesignSearcher  # noqa: F401
from .searchers import (SEARCHERS, CMAESSearcher, GridSearcher, PPOSearcher, RandomSearcher,  # noqa: F401
                        SACSearcher, TPESearcher, make_searcher, subgrid)
from .search_driver import SearchRun, run_search, run_searches  # noqa: F401
from .door_controllers import (AlwaysOpen, DensityThreshold, PolicyController, StaticOpening,  # noqa: F401
                               evaluate_controller)
