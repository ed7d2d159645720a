"""``evacgym calibrate``: fit reading options (continuous and categorical) to target observables.

:mod:`~evacgym.studies.calibrate.config` (``Config``), :mod:`~evacgym.studies.calibrate.study`
(targets, the ``Calibrator``, ``run(config, executor) -> Result``), :mod:`~evacgym.studies.calibrate.targets`
(shape targets), :mod:`~evacgym.studies.calibrate.report` (``write``) and
:mod:`~evacgym.studies.calibrate.cli` (the command line, exposed here).
"""
from .cli import add_arguments, run  # noqa: F401
