"""evacgym.agents"""
from .sfm_policy import sfm_policy  # noqa: E402,F401
from .grid_search import GridSearchResult, grid_search  # noqa: E402,F401
