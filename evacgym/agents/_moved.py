"""Names of :mod:`evacgym.agents` that moved to :mod:`evacgym.evaluation`, kept importable.

They run simulations on executors and result stores, which :mod:`evacgym.agents` must not import
(layers: ``sfm ← envs ← agents ← training, evaluation``). ``from evacgym.agents import DesignEvaluator``
(or ``from evacgym.agents.searchers import ...``) still works, with a ``DeprecationWarning`` naming
the new home. These forwarders are the only imports of :mod:`evacgym.evaluation` in this package
(``tests/test_house_imports.py`` checks that).
"""

from __future__ import annotations

import importlib
import warnings
from typing import Any

__all__ = ["MOVED_TO_EVALUATION"]

#: ``name -> new module``.
MOVED_TO_EVALUATION: dict[str, str] = {
    "DesignEvaluator": "evacgym.evaluation.design_evaluator",
    "PersistentLocalExecutor": "evacgym.evaluation.executors",
    "make_search_executor": "evacgym.evaluation.executors",
    "grid_search": "evacgym.evaluation.grid_search",
}


def _moved(module: str, name: str) -> Any:
    """``name`` from its new home, with a ``DeprecationWarning`` naming it (``module``: where it was asked)."""
    target = MOVED_TO_EVALUATION[name]
    warnings.warn(f"{module}.{name} moved to {target}.{name}; import it from there", DeprecationWarning,
                  stacklevel=3)
    return getattr(importlib.import_module(target), name)
