"""evacgym.agents"""
from .sfm_policy import sfm_policy  # noqa: E402,F401
from .grid_search import GridSearchResult, grid_search  # noqa: E402,F401
from .searchers import (CMAESSearcher, DesignEvaluator, DesignProblem, DesignSearcher, GridSearcher,  # noqa: E402,F401
                        RandomSearcher, TPESearcher, make_searcher, run_search, run_searches)
from .door_controllers import (AlwaysOpen, DensityThreshold, PolicyController, StaticOpening,  # noqa: E402,F401
                               evaluate_controller)
