"""``evacgym reproduce``: run the sweeps the paper needs, then write its figures and REPORT.md.

:mod:`~evacgym.studies.reproduce.config` (``Config``, ``Plan``), :mod:`~evacgym.studies.reproduce.study`
(``run(config, executor) -> Result``), :mod:`~evacgym.studies.reproduce.analysis` (the SPEC §6 checks),
:mod:`~evacgym.studies.reproduce.report` and :mod:`~evacgym.studies.reproduce.figures` (``write``:
figures, REPORT.md) and :mod:`~evacgym.studies.reproduce.cli` (the command line, exposed here).
"""
from .cli import add_arguments, run  # noqa: F401
