"""``evacgym calibrate``: fit reading options (continuous and categorical) to target observables.

The study is :mod:`evacgym.studies.calibrate.study`; this package exposes its CLI glue.
"""
from .study import add_arguments, run  # noqa: F401
