"""Design searchers for ``evacgym/VestibuleDesign-v1`` (or ``-v0``): one ask/tell interface, counted simulations.

A *design* is one value per parameter of the problem's scene family, a tuple in schema order
(:data:`~evacgym.agents.design_problem.Design`) inside the problem's box: the vestibule geometry
``(d, w)`` in agent diameters for the paper's ``VestibuleDesign-v1``, any number of parameters for
another family (``Design-v0``). Every searcher has the same interface:

* ``ask(n) -> list[design]``: up to ``n`` designs to evaluate next (``[]``: the searcher has nothing
  more to propose, e.g. a finished grid);
* ``tell(designs, evaluations)``: their :class:`Evaluation` (the env's reward and raw measurements);
* ``recommend() -> design``: the design it would choose now.

Searchers think in generations (a grid, a CMA-ES population, a batch of TPE trials, a rollout of
``n_envs`` env steps for the SB3 agents): ``ask`` deals the current generation out in pieces of any
size and the searcher only updates when the whole generation is told, so how the driver splits
the work (budget checkpoints, parallel batches) never changes what a searcher does.

Searchers (:data:`SEARCHERS`):

========== ===================================================================================
``grid``    the problem's lattice, the paper's grid ``PAPER_D_GRID × PAPER_W_GRID`` (or an evenly
            spread sub-lattice that fits the budget); every design on the *same* initial
            conditions (common random numbers, as in the paper); recommends the best mean
            reward. Not an anytime method: a smaller budget means a coarser grid (:func:`sublattice`).
            A parameter without a lattice (one value, a box of non-zero width) is spread over its
            box instead (:func:`box_grid`): a mixed-level full factorial at cell centres.
``random``  uniform in the box; recommends the best evaluation seen.
``cma``     CMA-ES (``cma``) on the normalised box ``[-1, 1]^P`` with bounds; recommends the
            distribution mean (``xfavorite``), which is less fooled by noise than the best sample.
``tpe``     Optuna's TPE (multivariate, constant liar for batches); recommends the best trial.
``gp``      Optuna's Gaussian-process sampler (``GPSampler``: Matérn-5/2 kernel, log-EI, running
            trials of a batch conditioned on; needs torch and scipy); recommends the best trial.
``ppo``,    Stable-Baselines3 agents trained on the env's observation, action space and reward
``sac``     (:mod:`evacgym.agents.sb3_design`); recommend the deterministic action.
========== ===================================================================================

Evaluations come from any *evaluator* (an object with ``evaluate_many(requests)``, see
:class:`~evacgym.agents.design_problem.Evaluator`), passed to the driver (:func:`run_searches`):
:class:`evacgym.agents.design_problem.DesignEvaluator` runs the simulations of a batch on an
executor (this process, local processes or Dask), caches them (optionally in a result store, so a
study resumes) and turns them into exactly the reward of
:class:`~evacgym.envs.design.VestibuleDesignEnv` (:func:`~evacgym.agents.design_problem.evaluation_from_rows`,
tested equal).

Modules: :mod:`~evacgym.agents.design_problem` (problem, evaluations), :mod:`~evacgym.agents.searcher_base`
(the ask/tell base), this module (the searchers and their registry), :mod:`~evacgym.agents.search_driver`
(budgets, checkpoints, lockstep runs), :mod:`~evacgym.agents.sb3_design` (PPO/SAC searchers). The
public names of all of them are importable from here and from :mod:`evacgym.agents`.

*Simulations spent* by a searcher: ``k`` per evaluation (one run per initial condition), counted
whether or not the run was already in the cache (a cache only saves wall time). The paired
no-vestibule reference runs are a fixed overhead of at most ``seed_pool`` runs, reported apart.

Seeds: a run of a searcher with seed ``s`` draws the initial conditions of each evaluation from
``range(seed_pool)`` (as the env does) with ``numpy.random.default_rng([s, 0xD5])``; the searchers'
own randomness comes from ``s`` too, and their use of global RNGs (CMA-ES uses ``numpy.random``,
SB3 uses torch's and numpy's) is isolated per searcher (:func:`_private_rng`), so the same seed gives
the same design whether a searcher runs alone or in lockstep with others (:func:`run_searches`).

cma, optuna, torch and stable-baselines3 are imported inside the classes that need them.
"""


from __future__ import annotations

import math
import warnings
from typing import Any, Callable, Sequence

import numpy as np

from .design_problem import REEVAL_SEED_BASE, Design, DesignProblem, Evaluation, Evaluator, evaluation_from_rows
from .sb3_design import PPOSearcher, SACSearcher
from .search_driver import SearchRun, run_search, run_searches
from .searcher_base import DesignSearcher, _private_rng

__all__ = [
    "DesignProblem", "Evaluation", "Evaluator", "evaluation_from_rows", "DesignSearcher", "GridSearcher",
    "RandomSearcher", "CMAESSearcher", "TPESearcher", "PPOSearcher", "SACSearcher", "SearchRun", "run_search",
    "run_searches", "make_searcher", "subgrid", "sublattice", "box_grid", "GPSearcher", "SEARCHERS",
    "REEVAL_SEED_BASE", "Design",
]


def _spread(n: int, length: int) -> list[int]:
    """``n`` indices spread evenly over ``range(length)`` (cell centres; ``n = 1`` -> the middle)."""
    return sorted({int(round((i + 0.5) * length / n - 0.5)) for i in range(n)})


def subgrid(d_grid: Sequence[float], w_grid: Sequence[float], n_designs: int) -> list[Design]:
    """An evenly spread sub-grid of ``d_grid × w_grid`` with at most ``n_designs`` points (as many as
    fit, aspect ratio close to the full grid's); the full grid when it fits."""
    nd, nw = len(d_grid), len(w_grid)
    if n_designs < 1:
        raise ValueError(f"n_designs must be >= 1, got {n_designs!r}")
    if n_designs >= nd * nw:
        return [(float(d), float(w)) for d in d_grid for w in w_grid]
    best = None
    for a in range(1, nd + 1):
        b = min(nw, n_designs // a)
        if b < 1:
            continue
        score = (a * b, -abs(math.log((a / b) / (nd / nw))))
        if best is None or score > best[0]:
            best = (score, a, b)
    _, a, b = best
    return [(float(d_grid[i]), float(w_grid[j])) for i in _spread(a, nd) for j in _spread(b, nw)]


def sublattice(lattices: Sequence[Sequence[float]], n_designs: int) -> list[Design]:
    """An evenly spread sub-lattice of the product of ``lattices`` (one value list per parameter) with
    at most ``n_designs`` points: ``a_i`` values of parameter ``i`` spread over its lattice, the
    product of the ``a_i`` as large as fits and their shares ``a_i / len(lattice_i)`` as equal as
    possible (first parameter major). Two parameters: exactly :func:`subgrid`."""
    lats = [list(v) for v in lattices]
    if not lats or any(not v for v in lats):
        raise ValueError("lattices must be one non-empty value list per parameter")
    if isinstance(n_designs, bool) or not isinstance(n_designs, (int, np.integer)) or n_designs < 1:
        raise ValueError(f"n_designs must be an integer >= 1, got {n_designs!r}")
    if len(lats) == 2:
        return subgrid(lats[0], lats[1], int(n_designs))
    sizes = [len(v) for v in lats]
    if n_designs >= math.prod(sizes):
        counts = sizes
    else:
        best = None

        def walk(i: int, chosen: list[int], prod: int) -> None:
            nonlocal best
            if i == len(sizes) - 1:  # the last parameter takes as many values as fit
                c = min(sizes[i], n_designs // prod)
                if c < 1:
                    return
                cs = chosen + [c]
                x = [math.log(a / n) for a, n in zip(cs, sizes)]
                m = sum(x) / len(x)
                score = (prod * c, -sum(abs(v - m) for v in x))
                if best is None or score > best[0]:
                    best = (score, cs)
                return
            for a in range(1, sizes[i] + 1):
                if prod * a > n_designs:
                    break
                walk(i + 1, chosen + [a], prod * a)

        walk(0, [], 1)
        counts = best[1]
    out: list[tuple[float, ...]] = [()]
    for vals, c in zip(lats, counts):
        out = [x + (float(vals[j]),) for x in out for j in _spread(c, len(vals))]
    return out


def box_grid(lattices: Sequence[Sequence[float]], bounds: Sequence[tuple[float, float]], n_designs: int) -> list[Design]:
    """A coarse grid of at most ``n_designs`` points over a box whose parameters may lack a lattice.

    A parameter with a lattice of two or more values keeps its lattice (values spread evenly over
    it, as :func:`sublattice`); a parameter with one lattice value and a box ``(lo, hi)`` with
    ``hi > lo`` is *continuous*: ``c`` levels at the cell centres ``lo + (j + ½)(hi − lo)/c``
    (``c = 1``: the box centre); a fixed one (``lo == hi``) keeps its value. The level counts are
    grown one at a time, always on the parameter with the fewest levels relative to its lattice
    (continuous parameters count as unbounded; ties: schema order), as long as the product stays
    within ``n_designs`` — a mixed-level full factorial, e.g. ``2⁵ · 3 = 96`` designs for 10
    continuous parameters and ``n_designs = 100``. Without a continuous parameter it is exactly
    :func:`sublattice`.
    """
    lats = [list(v) for v in lattices]
    bnds = [(float(lo), float(hi)) for lo, hi in bounds]
    if len(lats) != len(bnds) or not lats or any(not v for v in lats):
        raise ValueError("lattices and bounds must give one non-empty value list and one (low, high) per parameter")
    if isinstance(n_designs, bool) or not isinstance(n_designs, (int, np.integer)) or n_designs < 1:
        raise ValueError(f"n_designs must be an integer >= 1, got {n_designs!r}")
    cont = [len(v) == 1 and hi > lo for v, (lo, hi) in zip(lats, bnds)]
    if not any(cont):
        return sublattice(lats, int(n_designs))
    sizes = [math.inf if c else len(v) for v, c in zip(lats, cont)]
    counts = [1] * len(lats)
    while True:
        prod = math.prod(counts)
        order = sorted((i for i in range(len(lats)) if counts[i] < sizes[i]),
                       key=lambda i: (counts[i] / sizes[i] if sizes[i] != math.inf else 0.0, counts[i], i))
        grown = False
        for i in order:
            if prod // counts[i] * (counts[i] + 1) <= n_designs:
                counts[i] += 1
                grown = True
                break
        if not grown:
            break
    out: list[tuple[float, ...]] = [()]
    for vals, (lo, hi), c, is_cont in zip(lats, bnds, counts, cont):
        if is_cont:
            levels = [float(lo + (j + 0.5) * (hi - lo) / c) for j in range(c)]
        else:
            levels = [float(vals[j]) for j in _spread(c, len(vals))]
        out = [x + (v,) for x in out for v in levels]
    return out


class GridSearcher(DesignSearcher):
    """The problem's lattice (the paper's grid), or its evenly spread sub-lattice of ``n_designs``
    points (:func:`sublattice`), all on the same seeds.

    ``box``: spread the parameters without a lattice over their box (:func:`box_grid`), the coarse
    grid of a many-number design with the same budget as the other searchers. Default: when the
    problem's whole lattice is one design (a family without lattice steps, e.g. ``building``), where
    a lattice grid would be that one design."""

    name = "grid"
    common_seeds = True
    anytime = False

    def __init__(self, problem: DesignProblem, seed: int = 0, batch: int = 4, n_designs: int | None = None,
                 box: bool | None = None) -> None:
        super().__init__(problem, seed, batch)
        self.box = len(problem.grid) == 1 if box is None else bool(box)
        if n_designs is None:
            if self.box:
                raise ValueError("n_designs: a grid over the box needs a number of designs")
            n_designs = len(problem.grid)
        if self.box:
            self.designs = box_grid(problem.lattices, [problem.bounds[x] for x in problem.names], int(n_designs))
        else:
            self.designs = sublattice(problem.lattices, n_designs)
        self._given = False

    def _generation(self) -> list[Design]:
        if self._given:
            return []
        self._given = True
        return list(self.designs)

    def recommend(self) -> Design:
        if not self.history:
            raise RuntimeError("grid: nothing evaluated yet")
        by: dict[Design, list[float]] = {}
        for e in self.history:
            by.setdefault(e.design, []).append(e.reward)
        return max(by, key=lambda x: (float(np.mean(by[x])), -self.designs.index(x) if x in self.designs else 0))

    def info(self) -> dict:
        return {**super().info(), "n_designs": len(self.designs), **({"box": True} if self.box else {})}


class RandomSearcher(DesignSearcher):
    """Uniform random designs in the box (``numpy.random.default_rng(seed)``), on the lattice with a
    ``resolution`` (the problem rounds them)."""

    name = "random"

    def __init__(self, problem: DesignProblem, seed: int = 0, batch: int = 4) -> None:
        super().__init__(problem, seed, batch)
        self._rng = np.random.default_rng([self.seed, 0xA11])

    def _generation(self) -> list[Design]:
        a = self._rng.uniform(-1.0, 1.0, size=(self.batch, self.problem.dim))
        return [self.problem.to_design(x) for x in a]


class CMAESSearcher(DesignSearcher):
    """CMA-ES (``cma``) on the normalised box with bound handling; maximises the reward.

    ``x0`` the box centre, ``sigma0`` 0.4 (of the half-width 1), population ``batch`` (default
    ``4 + ⌊3 ln P⌋`` for ``P`` parameters, at least 4: 6 for the paper's ``(d, w)``). Recommends the
    distribution mean ``xfavorite``.
    """

    name = "cma"

    def __init__(self, problem: DesignProblem, seed: int = 0, batch: int | None = None, sigma0: float = 0.4) -> None:
        if batch is None:
            batch = 4 + int(math.floor(3 * math.log(max(problem.dim, 1))))
        super().__init__(problem, seed, batch)
        if batch < 2:
            raise ValueError(f"batch (the CMA-ES population) must be >= 2, got {batch!r}")
        if not 0 < sigma0 <= 2:
            raise ValueError(f"sigma0 must be in (0, 2], got {sigma0!r}")
        import cma

        with _private_rng(self._rng_state):
            self.es = cma.CMAEvolutionStrategy(
                [0.0] * problem.dim, sigma0,
                {"bounds": [-1.0, 1.0], "popsize": self.batch, "seed": self.seed + 1, "verbose": -9,
                 "verb_log": 0, "verb_disp": 0, "tolfun": 0, "tolx": 1e-9, "tolfunhist": 0,
                 "tolstagnation": 10**9})
        self._x: list[np.ndarray] = []

    def _generation(self) -> list[Design]:
        self._x = self.es.ask()
        return [self.problem.to_design(np.clip(x, -1, 1)) for x in self._x]

    def _update(self, evaluations: list[Evaluation]) -> None:
        self.es.tell(self._x, [-e.reward for e in evaluations])

    def recommend(self) -> Design:
        if not self.history:
            raise RuntimeError("cma: nothing evaluated yet")
        return self.problem.clip(*self.problem.to_design(np.clip(self.es.mean, -1, 1)))


class TPESearcher(DesignSearcher):
    """Optuna's TPE sampler (``seed``, multivariate, constant liar) on the normalised box, one float
    distribution ``a0, a1, …`` per parameter in schema order.

    ``batch`` trials are asked at a time (parallel TPE); ``n_startup`` random trials first
    (default 8). Recommends the best trial.
    """

    name = "tpe"

    def __init__(self, problem: DesignProblem, seed: int = 0, batch: int = 4, n_startup: int = 8) -> None:
        super().__init__(problem, seed, batch)
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # multivariate / constant_liar are "experimental"
            sampler = optuna.samplers.TPESampler(seed=self.seed, n_startup_trials=int(n_startup), multivariate=True,
                                                 constant_liar=True)
        self.study = optuna.create_study(direction="maximize", sampler=sampler)
        self._dist = {f"a{i}": optuna.distributions.FloatDistribution(-1.0, 1.0) for i in range(problem.dim)}
        self._trials: list[Any] = []

    def _generation(self) -> list[Design]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self._trials = [self.study.ask(self._dist) for _ in range(self.batch)]
        return [self.problem.to_design([t.params[a] for a in self._dist]) for t in self._trials]

    def _update(self, evaluations: list[Evaluation]) -> None:
        for t, e in zip(self._trials, evaluations):
            self.study.tell(t, e.reward)

    def recommend(self) -> Design:
        return super().recommend()


class GPSearcher(TPESearcher):
    """Optuna's Gaussian-process Bayesian optimisation (``GPSampler``, ``seed``) on the normalised box,
    one float distribution per parameter as :class:`TPESearcher`; ``n_startup`` random trials first
    (default 8). ``batch`` trials are asked at a time: the sampler conditions each on the running
    ones of its batch. Recommends the best trial. Each ask refits the GP (cubic in the trials: the
    slowest searcher's bookkeeping at budgets of 1 000 designs, though still small against a
    simulation)."""

    name = "gp"

    def __init__(self, problem: DesignProblem, seed: int = 0, batch: int = 4, n_startup: int = 8) -> None:
        DesignSearcher.__init__(self, problem, seed, batch)
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # GPSampler is "experimental"
            sampler = optuna.samplers.GPSampler(seed=self.seed, n_startup_trials=int(n_startup))
        self.study = optuna.create_study(direction="maximize", sampler=sampler)
        self._dist = {f"a{i}": optuna.distributions.FloatDistribution(-1.0, 1.0) for i in range(problem.dim)}
        self._trials: list[Any] = []


#: searcher name -> factory ``(problem, seed, **kw) -> DesignSearcher``
SEARCHERS: dict[str, Callable[..., DesignSearcher]] = {
    "grid": GridSearcher,
    "random": RandomSearcher,
    "cma": CMAESSearcher,
    "tpe": TPESearcher,
    "gp": GPSearcher,
    "ppo": PPOSearcher,
    "sac": SACSearcher,
}


def make_searcher(name: str, problem: DesignProblem, seed: int = 0, **kw: Any) -> DesignSearcher:
    """A searcher of :data:`SEARCHERS` by name."""
    if name not in SEARCHERS:
        raise ValueError(f"searcher must be one of {tuple(SEARCHERS)}, got {name!r}")
    return SEARCHERS[name](problem, seed, **kw)
