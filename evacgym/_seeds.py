"""Seeds: the largest one and the bases that keep the seed ranges of training, evaluation and
re-evaluation apart.

A utility module (it imports no other evacgym module). Every seed range that must not overlap
another starts at one of these bases, so a held-out seed is held out by construction; the values
are the ones the studies have always used (the same seeds, the same numbers).
"""

from __future__ import annotations

__all__ = ["MAX_SEED", "EVAL_SEED_BASE", "DOOR_EVAL_SEED_BASE", "TRAIN_SEED_BASE", "REEVAL_SEED_BASE",
           "DOOR_COMPARE_SEED_BASE"]

#: Largest seed: a results store holds seeds as SQLite's signed 64-bit INTEGER (``2**63 - 1``).
MAX_SEED: int = 2**63 - 1

#: Held-out evaluation seeds of the trainers (``evacgym train pedestrians`` / ``design``): they
#: evaluate on ``EVAL_SEED_BASE, EVAL_SEED_BASE + 1, ...``; training draws seeds below it.
EVAL_SEED_BASE: int = 1_000_000
#: Held-out evaluation seeds of door control (``evaluate_controller``, ``train door-control``):
#: episodes ``DOOR_EVAL_SEED_BASE + i``; training episodes draw their seeds in ``[0, base)``.
DOOR_EVAL_SEED_BASE: int = 1_000_000
#: Initial conditions of the contextual study's training simulations (surrogate and PPO):
#: ``TRAIN_SEED_BASE + i``, apart from the searchers' seed pools (which start at 0).
TRAIN_SEED_BASE: int = 1_000_000
#: Re-evaluation seeds of a design search's winners (``REEVAL_SEED_BASE + i``): above every seed
#: pool a search may draw from (``seed_pool < REEVAL_SEED_BASE``) and above the bases above.
REEVAL_SEED_BASE: int = 10_000_000
#: Door-control comparison episodes (``evacgym compare doors``): ``DOOR_COMPARE_SEED_BASE + i``,
#: apart from door-control training (``[0, DOOR_EVAL_SEED_BASE)``) and its evaluation
#: (``DOOR_EVAL_SEED_BASE + i``).
DOOR_COMPARE_SEED_BASE: int = 2_000_000
