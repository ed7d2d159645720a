"""Contextual design benchmark: one policy trained once vs a search per crowd, at equal simulations.

The study is :mod:`evacgym.studies.contextual.study` (``run(config, executor) -> result``), its
settings :mod:`~evacgym.studies.contextual.config` (``Config``), its writer
:mod:`~evacgym.studies.contextual.report` and its command :mod:`~evacgym.studies.contextual.cli`;
this package exposes the command's glue.
"""
from .cli import add_arguments, run  # noqa: F401
