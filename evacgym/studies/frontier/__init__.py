"""The flow–overlap front of a design family (``evacgym frontier``): multi-objective samplers, their
fronts re-evaluated on fresh seeds, hypervolume against the budget, the env's weighted-sum optimum.

The study is :mod:`evacgym.studies.frontier.study` (``run(config) -> result``, :class:`Config`), its
writer :mod:`~evacgym.studies.frontier.report` and its command :mod:`~evacgym.studies.frontier.cli`.
"""
from .cli import add_arguments, run  # noqa: F401
