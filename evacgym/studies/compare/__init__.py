"""Compare design searchers under equal simulation budgets, and door controllers (``evacgym compare``).

The study is :mod:`evacgym.studies.compare.study` (``run(config, executor) -> result``), its settings
:mod:`~evacgym.studies.compare.config` (``Config``), its writer :mod:`~evacgym.studies.compare.report`
and its command :mod:`~evacgym.studies.compare.cli`; this package exposes the command's glue.
"""
from .cli import add_arguments, run  # noqa: F401
