"""evacgym.studies.verify — checks of the engine itself, one module per command:
:mod:`~evacgym.studies.verify.bench` (``evacgym bench``), :mod:`~evacgym.studies.verify.batch_bench`
(``evacgym batch-bench``), :mod:`~evacgym.studies.verify.accuracy` (``evacgym accuracy``) and
:mod:`~evacgym.studies.verify.stress` (``evacgym stress``); :mod:`~evacgym.studies.verify.argtypes`
holds their list-valued argument types.
"""
