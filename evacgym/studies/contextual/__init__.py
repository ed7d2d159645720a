"""Contextual design benchmark: one policy trained once vs a search per crowd, at equal simulations.

The study is :mod:`evacgym.studies.contextual.study`; this package exposes its CLI glue.
"""
from .study import add_arguments, run  # noqa: F401
