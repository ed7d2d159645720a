"""Many independent scenes advanced by one compiled call, in parallel over scenes.

A :class:`Batch` holds ``B`` :class:`~evacgym.sfm.simulate.Simulation` objects — each with its own
layout, parameters, seed, agent count, integrator, step and door state — and advances them with
:func:`advance_many`: each scene's own serial step loop (:func:`evacgym.sfm.integrate.advance`,
compiled with ``nogil``) runs on a pool of threads, in this process, with no copy of the state.
A scene's arithmetic is exactly that of running it alone,
so its result is bitwise identical to ``Simulation.step`` for any thread count and any batch
composition. Scenes that are finished (or failed) take no work; a slot can be refilled with a new
scene (:meth:`Batch.replace`, what a vector env's autoreset needs).

:func:`simulate_many` runs whole measured evacuations (:class:`~evacgym.sfm.simulate.Evacuation`)
through one batch: ``simulate_many(scenes, seeds)`` gives the results ``simulate`` would give one
by one.

Threads: ``threads=`` (default: numba's thread count, i.e. the cores); scenes are handed out one
at a time, the one with most work first, so that long scenes do not hold up the others.

Why threads and not one ``prange`` over scenes: a ``prange`` body cannot take the state's
``NamedTuple``s in a tuple (numba's parallel loops reject nested tuples), and numba's typed lists
of them cost 1.3–2.4 s of compilation at the first use in every process even when cached
(measured here), which a vector env made in a subprocess would pay each time.
"""

from __future__ import annotations

import time as _time
from typing import Any, Callable, Sequence

from concurrent.futures import ThreadPoolExecutor, wait

import numpy as np
from numba.core import config as _numba_config  # the default thread count

from .errors import SimulationError
from .geometry import Layout
from .integrate import advance
from .numerics import NUMERICS_FIELDS, Numerics, resolve_numerics
from .simulate import EvacuationResult, Evacuation, Scenario, Simulation, _check_options
from .state import FAULT_NONE

__all__ = ["Batch", "advance_many", "simulate_many"]


def advance_many(sims: Sequence[Simulation], n_steps: np.ndarray, n_target: np.ndarray, pool: ThreadPoolExecutor | None
                 ) -> np.ndarray:
    """Advance ``sims[b]`` by up to ``n_steps[b]`` steps (stopping at ``n_target[b]`` evacuated) for
    every ``b`` with ``n_steps[b] > 0``, on the threads of ``pool`` (``None``: in this thread);
    returns the steps each took. :func:`~evacgym.sfm.integrate.advance` releases the GIL, so the
    scenes run in parallel."""
    taken = np.zeros(len(sims), dtype=np.int64)

    def one(b: int) -> None:
        s = sims[b]
        taken[b] = advance(s._agents, s._control, s._geometry, s._scratch, s._settings, s._tally, s._fault,
                           int(n_steps[b]), int(n_target[b]))

    todo = [b for b in range(len(sims)) if n_steps[b] > 0]
    # longest first: the scene with most work left starts first, so no thread idles at the end
    todo.sort(key=lambda b: -int(n_steps[b]) * sims[b].n_active)
    if pool is None:
        for b in todo:
            one(b)
    else:
        for f in [pool.submit(one, b) for b in todo]:
            f.result()
    return taken


def _check_distinct(sims: Sequence[Simulation]) -> None:
    """One Simulation object in two slots would be stepped by two threads at once: refuse it."""
    seen: dict[int, int] = {}
    for b, s in enumerate(sims):
        c = seen.setdefault(id(s), b)
        if c != b:
            raise ValueError(f"sims[{c}] and sims[{b}] are the same Simulation object; each slot needs its own "
                             "(two threads would step one state)")


def _int_array(name: str, value, size: int) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value), (size,))
    if not np.issubdtype(arr.dtype, np.integer) or (arr < 0).any():
        raise ValueError(f"{name} must be non-negative integers (one or one per scene), got {value!r}")
    return arr.astype(np.int64)


class Batch:
    """``B`` simulations stepped together (in parallel over scenes).

    Args:
        sims: the scenes; each must be serial (``parallel=False``): the batch is parallel over scenes.
        threads: threads stepping scenes (default numba's thread count), in ``[1, NUMBA_NUM_THREADS]``.
        numerics: a :class:`~evacgym.sfm.numerics.Numerics` (or dict of its fields) whose ``threads``
            is the batch's (each scene keeps its own numerics; ``parallel`` must be False);
            ``threads=`` that contradicts it is a ``ValueError``.

    A scene whose guard fails stops there: its :class:`SimulationError` is in ``errors[b]`` and it
    takes no further steps (until :meth:`replace`d).
    """

    def __init__(self, sims: Sequence[Simulation], *, threads: int | None = None,
                 numerics: Numerics | dict | None = None) -> None:
        sims = list(sims)
        if not sims:
            raise ValueError("sims must hold at least one Simulation")
        for b, s in enumerate(sims):
            self._check(b, s)
        _check_distinct(sims)
        num = resolve_numerics(numerics, {} if threads is None else {"threads": threads}, "Batch")
        if num.parallel:
            raise ValueError("numerics.parallel must be False for a Batch (it runs each scene serially and parallel "
                             "over scenes)")
        self.threads = num.threads if num.threads is not None else int(_numba_config.NUMBA_NUM_THREADS)
        self._executor: ThreadPoolExecutor | None = None
        self.sims = sims
        self.errors: list[SimulationError | None] = [None] * len(sims)

    @staticmethod
    def _check(b: int, sim: Simulation) -> None:
        if not isinstance(sim, Simulation):
            raise TypeError(f"sims[{b}] must be a Simulation, got {type(sim).__name__}")
        if sim.parallel:
            raise ValueError(f"sims[{b}] has parallel=True; a batch runs each scene serially and parallel over scenes")

    def __len__(self) -> int:
        return len(self.sims)

    def __getitem__(self, b: int) -> Simulation:
        return self.sims[b]

    def _pool(self) -> ThreadPoolExecutor | None:
        if self.threads <= 1 or len(self.sims) <= 1:
            return None
        if self._executor is None:
            self._executor = ThreadPoolExecutor(max_workers=self.threads, thread_name_prefix="evacgym-batch")
        return self._executor

    def close(self) -> None:
        """Stop the batch's threads (a later ``step`` starts them again)."""
        if self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor = None

    def __enter__(self) -> "Batch":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - interpreter shutdown order varies
        try:
            self.close()
        except Exception:
            pass

    def replace(self, b: int, sim: Simulation) -> None:
        """Put a new scene in slot ``b`` (its error, if any, is cleared). ``sim`` may not be in
        another slot (two threads would step one state); to move scenes between slots use
        :meth:`assign`."""
        if isinstance(b, bool) or not isinstance(b, (int, np.integer)) or not 0 <= b < len(self.sims):
            raise ValueError(f"slot must be an integer in [0, {len(self.sims)}), got {b!r}")
        self._check(b, sim)
        for c, other in enumerate(self.sims):
            if other is sim and c != b:
                raise ValueError(f"sims[{b}]: this Simulation is already in slot {c}; one Simulation object may "
                                 "fill one slot only (two threads would step the same state)")
        self.sims[b] = sim
        self.errors[b] = None

    def assign(self, sims: Sequence[Simulation]) -> None:
        """Fill every slot at once (``len(sims)`` must equal ``len(self)``); a slot whose scene
        changes has its error cleared. The scenes may move between slots but must be distinct."""
        sims = list(sims)
        if len(sims) != len(self.sims):
            raise ValueError(f"sims must hold {len(self.sims)} Simulations (one per slot), got {len(sims)}")
        for b, s in enumerate(sims):
            self._check(b, s)
        _check_distinct(sims)
        self.errors = [e if s is old else None for e, s, old in zip(self.errors, sims, self.sims)]
        self.sims = sims

    def map(self, fn: Callable[[int], Any], costs: Sequence[float] | None = None) -> list:
        """``[fn(b) for b in range(len(self))]``, the calls on the batch's threads, the costliest
        first (``costs``: one estimate per slot, e.g. its last call's seconds; default the scenes'
        active agents), so that no thread idles long at the end. ``fn(b)`` may touch scene ``b``
        only (its env, its Simulation); it runs in parallel with the others where it is in
        ``nogil`` compiled code (the step loop, ``Simulation.slide_walls``), so a vector env steps
        whole env steps here. If calls raise, the first exception in slot order is raised once
        every call has ended."""
        B = len(self.sims)
        pool = self._pool()
        if pool is None:
            return [fn(b) for b in range(B)]
        key = [float(c) for c in costs] if costs is not None else [float(s.n_active) for s in self.sims]
        if len(key) != B:
            raise ValueError(f"costs must hold {B} values (one per slot), got {len(key)}")
        order = sorted(range(B), key=lambda b: -key[b])
        futures = {b: pool.submit(fn, b) for b in order}
        wait(futures.values())
        return [futures[b].result() for b in range(B)]

    def step(self, n_steps: int | Sequence[int] = 1, *, stop_at_evacuated: int | Sequence[int] | None = None
             ) -> np.ndarray:
        """Advance every scene by ``n_steps`` (one value or one per scene; 0 skips a scene), scene
        ``b`` stopping early once ``stop_at_evacuated[b]`` agents have left. Returns the steps
        each scene took. Failed scenes take none; see ``errors``."""
        B = len(self.sims)
        _check_distinct(self.sims)  # ``sims`` is a public list: it may have been edited in place
        todo = _int_array("n_steps", n_steps, B).copy()
        if stop_at_evacuated is None:
            target = np.array([s.n_agents + 1 for s in self.sims], dtype=np.int64)
        else:
            target = _int_array("stop_at_evacuated", stop_at_evacuated, B)
        taken = np.zeros(B, dtype=np.int64)
        for b in range(B):
            if self.errors[b] is not None:
                todo[b] = 0
        pool = self._pool()
        while True:
            idx = [b for b in range(B) if todo[b] > 0]
            if not idx:
                break
            got = advance_many(self.sims, todo, target, pool)
            again = False
            for b in idx:
                taken[b] += got[b]
                todo[b] -= got[b]
                sim = self.sims[b]
                if sim._fault.code[0] != FAULT_NONE:
                    try:
                        sim._raise()
                    except SimulationError as exc:
                        self.errors[b] = exc
                    todo[b] = 0
                elif sim._grow():
                    again = True  # interrupted for a larger buffer: resume
                else:
                    todo[b] = 0  # ran its steps or reached its target
            if not again:
                break
        return taken


def simulate_many(
    scenes: Sequence[Scenario | Layout],
    seeds: Sequence[int | None] | None = None,
    *,
    params: Sequence | None = None,
    threads: int | None = None,
    numerics: Numerics | dict | None = None,
    errors: str = "raise",
    progress: bool = False,
    **kwargs,
) -> list[EvacuationResult | SimulationError]:
    """Run one measured evacuation per scene, all in one batch; the results equal
    ``[simulate(scene, seed=seed, **kwargs) for ...]`` bit for bit.

    Args:
        scenes: :class:`Scenario` or :class:`Layout` per run.
        seeds: seed per run (default ``0, 1, ...``).
        params: ``SFMParams`` per run (default: each scenario's own).
        threads: threads running the batch (default numba's thread count); the same as
            ``numerics.threads``.
        numerics: the numerical choices of every run (:class:`~evacgym.sfm.numerics.Numerics` or a
            dict of its fields; ``parallel`` must be False); the historical keywords (``dt=``, ...)
            in ``kwargs`` are folded into it, a contradiction is a ``ValueError``.
        errors: ``"raise"`` (re-raise the first failing run's :class:`SimulationError` after all
            runs ended) or ``"return"`` (that run's entry is its error).
        progress: a tqdm bar over finished runs.
        kwargs: any other argument of :func:`~evacgym.sfm.simulate.simulate`, the same for every run
            (``parallel`` must be False).

    Returns:
        One :class:`EvacuationResult` (or, with ``errors="return"``, :class:`SimulationError`) per scene.
        ``wall_time_s`` of each is the batch's wall time divided by the number of runs.
    """
    scenes = list(scenes)
    if errors not in ("raise", "return"):
        raise ValueError(f"errors must be 'raise' or 'return', got {errors!r}")
    if seeds is None:
        seeds = list(range(len(scenes)))
    seeds = list(seeds)
    if len(seeds) != len(scenes):
        raise ValueError(f"seeds must have one entry per scene ({len(scenes)}), got {len(seeds)}")
    if params is not None:
        params = list(params)
        if len(params) != len(scenes):
            raise ValueError(f"params must have one entry per scene ({len(scenes)}), got {len(params)}")
    _check_options("simulate_many", kwargs)
    legacy = {k: kwargs.pop(k) for k in NUMERICS_FIELDS if k in kwargs}
    if threads is not None:
        legacy["threads"] = threads
    num = resolve_numerics(numerics, legacy, "simulate_many")
    if num.parallel:
        raise ValueError("parallel must be False in simulate_many (the batch is parallel over scenes)")
    if not scenes:
        return []
    runs = [Evacuation(sc, seed=sd, params=None if params is None else params[b], numerics=num, **kwargs)
            for b, (sc, sd) in enumerate(zip(scenes, seeds))]
    batch = Batch([r.sim for r in runs], numerics=num)
    try:
        return _run_all(runs, batch, errors, progress)
    finally:
        batch.close()


def _run_all(runs: list[Evacuation], batch: Batch, errors: str, progress: bool
             ) -> list[EvacuationResult | SimulationError]:
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(runs), unit="run", desc="evacuations", leave=False)
    t0 = _time.perf_counter()
    live = [b for b in range(len(runs)) if not runs[b].done]
    while live:
        todo = np.zeros(len(runs), dtype=np.int64)
        target = np.array([r.n_target for r in runs], dtype=np.int64)
        for b in live:
            todo[b] = runs[b].steps_to_sample()
        batch.step(todo, stop_at_evacuated=target)
        still = []
        for b in live:
            if batch.errors[b] is None:
                runs[b].sample()
                if not runs[b].done:
                    still.append(b)
                    continue
            if bar is not None:
                bar.update(1)
        live = still
    wall = (_time.perf_counter() - t0) / len(runs)
    if bar is not None:
        bar.close()
    out: list[EvacuationResult | SimulationError] = []
    for b, r in enumerate(runs):
        if batch.errors[b] is not None:
            if errors == "raise":
                raise batch.errors[b]
            out.append(batch.errors[b])
            continue
        r.wall_time_s = wall
        out.append(r.result())
    return out
