"""evacgym.agents"""
from .sfm_policy import sfm_policy  # noqa: E402,F401
