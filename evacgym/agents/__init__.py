"""evacgym.agents — controllers, policies and design searchers (they act on :mod:`evacgym.envs`).

Layering: this package imports :mod:`evacgym.sfm` and :mod:`evacgym.envs` only; running simulations
in bulk (executors, stores, sweeps) is :mod:`evacgym.evaluation`'s job, so the searchers take their
evaluator as an argument (:class:`evacgym.evaluation.design_evaluator.DesignEvaluator`).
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
from ._moved import MOVED_TO_EVALUATION, _moved  # noqa: F401

from typing import Any as _Any


def grid_search(*args: _Any, **kwargs: _Any) -> _Any:
    """Deprecated alias of :func:`evacgym.evaluation.grid_search.grid_search` (same arguments)."""
    return _moved(__name__, "grid_search")(*args, **kwargs)


def __getattr__(name: str) -> _Any:
    if name in MOVED_TO_EVALUATION:
        return _moved(__name__, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
