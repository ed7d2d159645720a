"""evacgym.studies — one subpackage per study command.

* :mod:`evacgym.studies.reproduce` (``evacgym reproduce``: the paper's figures and report);
* :mod:`evacgym.studies.compare` (``evacgym compare``: design searchers and door controllers);
* :mod:`evacgym.studies.contextual` (``evacgym contextual``: a contextual design policy vs searches);
* :mod:`evacgym.studies.calibrate` (``evacgym calibrate``: fit readings to target observables);
* :mod:`evacgym.studies.verify`: checks of the engine itself (``bench``, ``batch-bench``,
  ``accuracy``, ``stress``), apart from the paper's and the learning studies.

Each study package exposes ``add_arguments(parser)`` and ``run(args) -> int`` (the CLI glue that
:mod:`evacgym.cli` dispatches to); the work is in its ``study`` module. Studies are the top layer
below the CLI: they may import every other package, and nothing but :mod:`evacgym.cli` imports them.
"""
