"""``evacgym reproduce``: run the sweeps the paper needs, then write its figures and REPORT.md.

The study is :mod:`evacgym.studies.reproduce.study` (figures:
:mod:`evacgym.studies.reproduce.figures`); this package exposes its CLI glue.
"""
from .study import add_arguments, run  # noqa: F401
