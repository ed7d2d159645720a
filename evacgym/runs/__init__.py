"""evacgym.runs — many evacuations: sweep tasks, executors, the result store, ensemble statistics,
the grid search, and the ``simulate`` / ``sweep`` commands.

Layering: this package imports :mod:`evacgym.sfm` and the utility modules (``evacgym._fileio``,
``_cliargs``, ``_procs``) only (and the package root for ``__version__``); everything above it
(envs, agents, training, studies) may import it. ``tests/test_layers.py`` checks this.
"""
