"""Base of the design searchers: the ask/tell protocol and per-searcher global RNG states.

:class:`DesignSearcher` deals generations out through ``ask`` and updates when a whole generation
is told (see :mod:`evacgym.agents.searchers`). :func:`_private_rng` isolates a searcher's use of the
global RNGs (python's ``random``, ``numpy.random``, torch's when loaded).
"""

from __future__ import annotations

import contextlib
import random
import sys
from typing import Iterator, Sequence

import numpy as np

from .design_problem import Design, DesignProblem, Evaluation

__all__ = ["DesignSearcher"]


# ----------------------------------------------------------------------------- global RNGs
class _RNGState:
    """Saved states of the global RNGs (python, numpy, torch when loaded) of one searcher."""

    def __init__(self, seed: int) -> None:
        r = random.Random(seed)
        self.py = r.getstate()
        ns = np.random.RandomState(seed % 2**32)
        self.np = ns.get_state()
        self.torch = None
        self.seed = seed


@contextlib.contextmanager
def _private_rng(state: _RNGState) -> Iterator[None]:
    """Run a searcher's code with its own global RNG states (and put the caller's back after)."""
    outer_py, outer_np = random.getstate(), np.random.get_state()
    torch = sys.modules.get("torch")
    outer_t = torch.get_rng_state() if torch is not None else None
    random.setstate(state.py)
    np.random.set_state(state.np)
    if torch is not None:
        if state.torch is None:
            g = torch.Generator().manual_seed(state.seed)
            state.torch = g.get_state()
        torch.set_rng_state(state.torch)
    try:
        yield
    finally:
        state.py, state.np = random.getstate(), np.random.get_state()
        random.setstate(outer_py)
        np.random.set_state(outer_np)
        torch = sys.modules.get("torch")
        if torch is not None:
            state.torch = torch.get_rng_state()
            if outer_t is not None:
                torch.set_rng_state(outer_t)


# ----------------------------------------------------------------------------------- searchers
class DesignSearcher:
    """Base class: deals generations out through ``ask``, updates when a generation is told.

    Subclasses implement :meth:`_generation` (the next list of designs, or ``[]`` when done),
    :meth:`_update` (the told generation) and optionally :meth:`recommend` (default: the best
    evaluation seen by reward).
    """

    name = "base"
    #: all evaluations use the same initial conditions (the grid's common random numbers)
    common_seeds = False
    #: a prefix of a longer run is the run of a smaller budget (False for the grid)
    anytime = True

    def __init__(self, problem: DesignProblem, seed: int = 0, batch: int = 4) -> None:
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or not 1 <= batch <= 4096:
            raise ValueError(f"batch must be an integer in [1, 4096], got {batch!r}")
        self.problem = problem
        self.seed = int(seed)
        self.batch = int(batch)
        self.history: list[Evaluation] = []
        self._queue: list[Design] = []
        self._gen: list[Design] = []
        self._told: dict[int, Evaluation] = {}
        self._dealt = 0
        self._pending: list[tuple[int, Design]] = []
        self._done = False
        self._rng_state = _RNGState(self.seed)

    # -- the interface
    def ask(self, n: int | None = None) -> list[Design]:
        """Up to ``n`` designs (default: the rest of the current generation); ``[]`` when done."""
        if n is not None and (isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0):
            raise ValueError(f"n must be an integer >= 0, got {n!r}")
        if n == 0:
            return []
        with _private_rng(self._rng_state):
            if not self._queue and not self._done:
                if self._gen and len(self._told) < len(self._gen):
                    raise RuntimeError(f"{self.name}: tell the outstanding designs before asking for more")
                if self._gen:
                    gen = [self._told[i] for i in range(len(self._gen))]
                    self._gen, self._told, self._dealt = [], {}, 0
                    self._update(gen)
                nxt = [self.problem.clip(*(float(v) for v in x)) for x in self._generation()]
                if not nxt:
                    self._done = True
                self._gen, self._queue = list(nxt), list(nxt)
            k = len(self._queue) if n is None else min(int(n), len(self._queue))
            out, self._queue = self._queue[:k], self._queue[k:]
            self._pending += [(self._dealt + i, x) for i, x in enumerate(out)]
            self._dealt += k
            return out

    def tell(self, designs: Sequence[Design], evaluations: Sequence[Evaluation]) -> None:
        """Report the evaluations of designs returned by :meth:`ask` (in any grouping, in order)."""
        if len(designs) != len(evaluations):
            raise ValueError(f"designs and evaluations must have the same length, got {len(designs)} and "
                             f"{len(evaluations)}")
        pending = self._pending
        def text(x) -> str:
            return "(" + ", ".join(f"{float(v):g}" for v in x) + ")"

        for x, ev in zip(designs, evaluations):
            if not pending:
                raise ValueError(f"{self.name}: told design {text(x)} that was not asked for")
            i, want = pending.pop(0)
            if len(x) != len(want) or any(abs(a - float(b)) > 1e-12 for a, b in zip(want, x)):
                raise ValueError(f"{self.name}: told design {text(x)} but {text(want)} was asked for next")
            self._told[i] = ev
            self.history.append(ev)
        self._pending = pending

    def recommend(self) -> Design:
        """The design this searcher would choose now (default: best reward seen)."""
        if not self.history:
            raise RuntimeError(f"{self.name}: nothing evaluated yet")
        best = max(self.history, key=lambda e: e.reward)
        return best.design

    def close(self) -> None:
        """Release resources (threads of the SB3 searchers)."""

    # -- for subclasses
    def _generation(self) -> list[Design]:  # pragma: no cover - abstract
        raise NotImplementedError

    def _update(self, evaluations: list[Evaluation]) -> None:
        pass

    def info(self) -> dict:
        return {"name": self.name, "seed": self.seed, "batch": self.batch}
