"""Compare design searchers under equal simulation budgets, and door controllers (``evacgym compare``).

The study is :mod:`evacgym.studies.compare.study`; this package exposes its CLI glue.
"""
from .study import add_arguments, run  # noqa: F401
