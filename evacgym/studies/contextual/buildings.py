"""Contextual design of buildings never seen: one policy trained across building instances vs a
search per instance, at equal total simulations (``evacgym contextual --layout building``).

The task: a building instance (context) is drawn by
:class:`evacgym.sfm.building_contexts.BuildingContextGenerator` — crowd size ``N``, the width budget
of its five openings, the three rooms' widths, their depth and the corridor's width; a design is the
building's ten numbers (five width shares, five positions as fractions of their spans; family
``building-ctx``); the objective is the flow ``J`` [persons/s] of one evacuation (the effective flow
of :func:`evacgym.envs.rewards.effective_flow`: an unfinished run scores what left by the time limit).

Contexts: ``--train-contexts`` training buildings (stream ``[seed, 0x7A1]``) and ``--test-contexts``
held-out buildings (stream ``[seed, 0x7E57]``), drawn from the same ranges and **disjoint** (the
training draw excludes the test set; asserted).

Equal total simulations: every method is charged ``B = --budget`` simulations in all (one simulation
= one evacuation of one design in one building on one initial condition):

* ``surrogate`` — :class:`evacgym.agents.contextual.ContextualSurrogate` fitted to ``log J`` of ``B``
  simulations: simulation ``i`` in training building ``i mod M`` at design ``i`` of a 10-D Latin
  hypercube of the design box (stream ``[seed, 0x7A1, 1]``), initial condition ``TRAIN_SEED_BASE + i``;
  inputs the seven context numbers and the ten design numbers. At test time it only evaluates its
  model: **0 simulations** (counted: the study's run counter before and after every ``act``).
  Why a surrogate and not PPO on a contextual design env: at budgets of hundreds of simulations a
  17-input ridge model with cross-validated degree is far more sample-efficient than a policy
  gradient (the existing ``(v_d, N)`` benchmark shows PPO well behind the surrogate there), it is
  deterministic and cheap, and it needs no new env.
* ``cma`` / ``tpe`` / ``random`` — the project's searchers (:mod:`evacgym.agents.searchers`) run
  **per test building** with ``B // n_test`` simulations each (so ``n_test · (B // n_test) <= B`` in
  all), on ``DesignProblem(family="building-ctx")`` with the building's six lengths pinned
  (``bounds`` ``(v, v)``), ``k = 1``, reward ``J`` (``reference=None``, ``overlap_weight = 0``),
  initial conditions from ``range(seed_pool)``; CMA-ES with the 10-D default population (10).
* ``default`` — the packaged building's default design in every building (0 simulations; a floor).

Evaluation: every method's design in every test building is re-evaluated on ``--reeval-seeds``
fresh initial conditions (``REEVAL_SEED_BASE + j``, asserted unseen by training and search), the
same seeds for every method (paired). The reference, "best per-instance", is the per-instance
searcher with the highest mean fresh-seed ``J`` over the test buildings (picked on the evaluation
seeds, which flatters the reference: conservative for the policy). Per method and test building:
regret ``J_ref − J_method`` [p/s] and relative regret ``(J_ref − J_method) / J_ref``; over buildings
their mean with a bootstrap 95 % interval (resampling buildings, and fresh seeds within each
building, paired; percentile). The goal of issue 25 item 3: the policy's mean relative regret within
5 % with 0 simulations at test time.

Resumable: every run goes through one :class:`~evacgym.runs.cache.CachedRuns` on the result store, so
a rerun with the same settings simulates only what is missing (the searchers are deterministic given
their seeds, so they ask again for the same designs).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..._seeds import TRAIN_SEED_BASE
from .study import _Sims, _effective_flow, _lhs, bootstrap_regret

__all__ = ["BuildingSettings", "building_study", "split_contexts", "training_designs", "BUILDING_METHODS",
           "SEARCH_METHODS", "parse_context_ranges"]

#: Methods of the building study, in the default order.
BUILDING_METHODS = ("surrogate", "surrogate-lcb", "default", "cma", "tpe", "random")
#: ``act``'s pessimism of the ``surrogate-lcb`` method: the design maximising mean − 1 posterior s.d. of
#: log J (fixed before any run; :class:`~evacgym.agents.contextual.ContextualSurrogate`).
LCB_PESSIMISM = 1.0
#: The per-instance searchers among them.
SEARCH_METHODS = ("cma", "tpe", "random")


def parse_context_ranges(text: Any) -> dict[str, tuple[float, float]]:
    """``--contexts``: ``NAME=LOW:HIGH`` items separated by commas (``n_agents=150:450,depth=8:12``;
    ``NAME=V`` fixes one), or a mapping; ``""``: the generator's defaults. Checked by the generator."""
    from ...sfm.building_contexts import CONTEXT_NAMES, BuildingContextGenerator

    if isinstance(text, Mapping):
        out = {str(k): tuple(float(x) for x in v) for k, v in text.items()}
    else:
        out = {}
        for item in [x.strip() for x in str(text or "").split(",") if x.strip()]:
            name, eq, val = item.partition("=")
            parts = val.split(":")
            try:
                nums = tuple(float(x) for x in parts)
            except ValueError:
                nums = ()
            if not eq or name.strip() not in CONTEXT_NAMES or len(nums) not in (1, 2) or name.strip() in out:
                raise ValueError(f"--contexts must be NAME=LOW:HIGH items (NAME once each, among "
                                 f"{','.join(CONTEXT_NAMES)}) separated by commas, got {item!r}")
            out[name.strip()] = (nums[0], nums[-1])
    try:
        BuildingContextGenerator(out)
    except ValueError as exc:
        raise ValueError(f"--contexts: {exc}") from None
    return out


def split_contexts(generator, n_train: int, n_test: int, seed: int) -> tuple[list, list]:
    """``(training, test)`` building contexts: test from stream ``[seed, 0x7E57]``, training from
    ``[seed, 0x7A1]`` excluding every test context (disjoint by construction; asserted)."""
    test = generator.sample(n_test, [seed, 0x7E57])
    train = generator.sample(n_train, [seed, 0x7A1], exclude=test)
    assert not set(train) & set(test), "a test building is a training building"
    return train, test


def training_designs(n: int, seed: int) -> np.ndarray:
    """``n`` designs of a Latin hypercube of the 10-D design box (stream ``[seed, 0x7A1, 1]``),
    rows in :data:`~evacgym.sfm.building_contexts.DESIGN_PARAMS` order."""
    from ...sfm.building_contexts import DESIGN_PARAMS

    lo = np.array([p.low for p in DESIGN_PARAMS])
    hi = np.array([p.high for p in DESIGN_PARAMS])
    return np.round(lo + _lhs(np.random.default_rng([seed, 0x7A1, 1]), n, len(lo)) * (hi - lo), 4)


@dataclass(frozen=True)
class BuildingSettings:
    """What :func:`building_study` studies (the CLI's ``Config`` fills it). Units: ``v_d`` m/s,
    ``dt`` and ``time_limit`` s, ``budget`` simulations per method in all."""

    ranges: Mapping[str, Sequence[float]] = field(default_factory=dict)
    n_train: int = 32
    n_test: int = 8
    budget: int = 480
    methods: Sequence[str] = BUILDING_METHODS
    reeval_seeds: int = 5
    seed_pool: int = 30
    v_d: float = 2.0
    dt: float | None = None
    time_limit: float = 100.0
    seed: int = 0
    bootstrap: int = 2000
    batch: int = 4


def building_study(*, executor, store, settings: BuildingSettings, progress: bool = True,
                   on_update: Callable[[dict], None] | None = None) -> dict:
    """Run the building study (see the module doc); returns a JSON-ready dict. ``on_update(result)``
    after the contexts are drawn and after each method."""
    from ...agents.contextual import ContextualSurrogate
    from ...agents.design_problem import REEVAL_SEED_BASE, DesignEvaluator, DesignProblem
    from ...agents.searchers import make_searcher, run_searches
    from ...runs.stats import mean_ci
    from ...sfm.building_contexts import BUILDING_CTX, CONTEXT_NAMES, DESIGN_PARAMS, BuildingContextGenerator

    s = settings
    unknown = [m for m in s.methods if m not in BUILDING_METHODS]
    if unknown or not s.methods:
        raise ValueError(f"methods must be a non-empty subset of {BUILDING_METHODS}, got {list(s.methods)}")
    if s.budget < max(s.n_test, 3):
        raise ValueError(f"budget must be >= max(test contexts, 3) = {max(s.n_test, 3)}, got {s.budget}")
    t0 = time.perf_counter()
    gen = BuildingContextGenerator(s.ranges)
    train, test = split_contexts(gen, s.n_train, s.n_test, s.seed)
    dnames = [p.name for p in DESIGN_PARAMS]

    def problem_of(c) -> DesignProblem:
        L = c.lengths()
        return DesignProblem(family=BUILDING_CTX.name, v_d=s.v_d, n_agents=c.n_agents, k=1, seed_pool=s.seed_pool,
                             dt=s.dt, time_limit=s.time_limit, flow_weight=1.0, overlap_weight=0.0,
                             bounds={k: (v, v) for k, v in L.items()}, lattice={k: (v,) for k, v in L.items()},
                             reference=None)

    base = problem_of(test[0])
    sims = _Sims(executor, store, layout=BUILDING_CTX.name, dt=base.dt, time_limit=s.time_limit, progress=progress)
    evaluators = {c: DesignEvaluator(problem_of(c), runs=sims) for c in test}
    X_train = training_designs(s.budget, s.seed)
    train_seeds = [TRAIN_SEED_BASE + i for i in range(s.budget)]
    fresh = list(range(REEVAL_SEED_BASE, REEVAL_SEED_BASE + s.reeval_seeds))
    assert not set(fresh) & (set(train_seeds) | set(range(s.seed_pool))), "a fresh seed is a training or search seed"
    per_ctx = s.budget // s.n_test

    def full(c, design) -> tuple[float, ...]:
        return tuple(c.lengths().values()) + tuple(float(v) for v in design)

    result: dict[str, Any] = {
        "task": {"family": BUILDING_CTX.name, "objective": "J [p/s] (effective flow, overlap_weight = 0)",
                 "v_d": s.v_d, "dt": base.dt, "time_limit": s.time_limit, "ranges": gen.to_dict(),
                 "context_names": list(CONTEXT_NAMES), "design_names": dnames,
                 "design_box": {p.name: [p.low, p.high] for p in DESIGN_PARAMS}},
        "budget": s.budget, "per_context_budget": per_ctx, "n_train": s.n_train, "n_test": s.n_test, "seed": s.seed,
        "seed_pool": s.seed_pool, "fresh_seeds": fresh,
        "equal_simulations": (f"each method is charged B = {s.budget} simulations in all: the policy's B training "
                              f"runs over {s.n_train} training buildings; each per-instance searcher "
                              f"{per_ctx} runs in each of the {s.n_test} test buildings "
                              f"({per_ctx * s.n_test} in all); re-evaluation runs are not charged"),
        "train_contexts": [c.to_dict() for c in train], "test_contexts": [c.to_dict() for c in test],
        "methods": {}, "method_order": list(s.methods)}
    if on_update:
        on_update(result)

    reev: dict[tuple, Any] = {}

    def reevaluate(designs: Sequence[Sequence[float]]) -> list:
        need = [(c, tuple(d)) for c, d in zip(test, designs) if (c, tuple(d)) not in reev]
        sims.run([evaluators[c].design_task(full(c, d), j) for c, d in need for j in fresh])
        for c, d in need:
            reev[(c, d)] = evaluators[c].evaluate_many([(full(c, d), fresh)])[0]
        return [reev[(c, tuple(d))] for c, d in zip(test, designs)]

    def record(name: str, designs, info: dict) -> None:
        ev = reevaluate(designs)
        result["methods"][name] = {
            "designs": [dict(zip(dnames, (float(v) for v in d))) for d in designs],
            "flows": [list(e.flows) for e in ev], "J": [e.flow for e in ev],
            "J_ci": [mean_ci(e.flows)["ci"] for e in ev], "overlap": [e.mean_overlap for e in ev],
            "mean_J": float(np.mean([e.flow for e in ev])), **info}
        _regrets(result, s.bootstrap, s.seed)
        result["wall_s"] = time.perf_counter() - t0
        result["simulations_executed"] = sims.executed
        if on_update:
            on_update(result)

    ctx_rows = lambda cs: [c.vector() for c in cs]  # noqa: E731
    for name in s.methods:
        tm = time.perf_counter()
        if name in ("surrogate", "surrogate-lcb"):
            sims.phase(f"{name}: training sims")  # the same training runs for both (cached)
            cs = [train[i % len(train)] for i in range(s.budget)]
            train_evals = {c: DesignEvaluator(problem_of(c), runs=sims) for c in train}
            tasks = [train_evals[c].design_task(full(c, x), sd) for c, x, sd in zip(cs, X_train, train_seeds)]
            before = sims.executed
            rows = sims.run(tasks)
            y = np.log(np.maximum([_effective_flow(r, s.time_limit) for r in rows], 1e-3))
            box = {n: tuple(gen.ranges[n]) for n in CONTEXT_NAMES}
            pol = ContextualSurrogate(box, {p.name: (p.low, p.high) for p in DESIGN_PARAMS}, seed=s.seed,
                                      pessimism=LCB_PESSIMISM if name == "surrogate-lcb" else 0.0)
            pol.fit(ctx_rows(cs), X_train, y)
            trained = sims.executed - before
            counter = sims.executed
            designs = [pol.act(c.vector()) for c in test]
            test_sims = sims.executed - counter
            assert test_sims == 0, "the policy simulated at test time"
            record(name, designs, {"train_simulations": len(tasks), "train_simulations_executed": trained,
                                   "test_simulations": test_sims, "policy": pol.to_dict(),
                                   "fit": {"degree": pol.degree, "alpha": pol.alpha, "train_rmse_logJ": pol.train_rmse,
                                           "cv_mse_logJ": min(r["cv_mse"] for r in pol.cv), "var_logJ": float(np.var(y))},
                                   "method_wall_s": time.perf_counter() - tm})
        elif name == "default":
            designs = [tuple(p.default for p in DESIGN_PARAMS)] * len(test)
            record(name, designs, {"train_simulations": 0, "test_simulations": 0,
                                   "method_wall_s": time.perf_counter() - tm})
        else:
            sims.phase(f"{name}: per-instance searches")
            runs = []
            for c in test:
                kw = {"batch": 4 + int(math.floor(3 * math.log(len(DESIGN_PARAMS))))} if name == "cma" else \
                    ({"batch": s.batch} if name == "tpe" else {})
                sr = make_searcher(name, evaluators[c].problem, s.seed, **kw)
                runs += run_searches([(sr, per_ctx)], evaluators[c], parallel=max(s.batch, 6))
            for r in runs:
                assert not set(fresh) & r.seeds_seen
            designs = [tuple(r.design[len(CONTEXT_NAMES) - 1:]) for r in runs]
            record(name, designs, {"train_simulations": 0, "test_simulations": sum(r.spent for r in runs),
                                   "test_simulations_per_context": [r.spent for r in runs],
                                   "method_wall_s": time.perf_counter() - tm})
    sims.close()
    walls = [float(r["wall_time_s"]) for r in sims.rows.values() if r.get("wall_time_s") is not None]
    result["run_wall_s"] = {"runs": len(walls), "median": float(np.median(walls)) if walls else None,
                            "mean": float(np.mean(walls)) if walls else None}
    result["wall_s"] = time.perf_counter() - t0
    result["simulations_executed"] = sims.executed
    result["simulations_total"] = len(sims.rows)
    if progress:
        print(f"building study: {sims.executed} simulations executed, {time.perf_counter() - t0:.0f} s",
              file=sys.stderr)
    return result


def _regrets(result: dict, reps: int, seed: int) -> None:
    """Fill ``result["reference"]`` (the best per-instance searcher so far) and every method's
    regret against it (mean over test buildings, bootstrap 95 % interval; absolute and relative)."""
    ms = result["methods"]
    searchers = [n for n in SEARCH_METHODS if n in ms]
    if not searchers:
        result["reference"] = None
        return
    ref = max(searchers, key=lambda n: (ms[n]["mean_J"], -SEARCH_METHODS.index(n)))
    result["reference"] = ref
    o = np.asarray(ms[ref]["flows"], dtype=float)
    for name, m in ms.items():
        f = np.asarray(m["flows"], dtype=float)
        br = bootstrap_regret(f, o, reps=reps, seed=seed)
        per_abs = o.mean(axis=1) - f.mean(axis=1)
        rng = np.random.default_rng([seed, 0xAB5])
        nc, nf = f.shape
        ic = rng.integers(0, nc, size=(reps, nc))
        jf = rng.integers(0, nf, size=(reps, nc, nf))
        ab = (o[ic[..., None], jf].mean(axis=2) - f[ic[..., None], jf].mean(axis=2)).mean(axis=1)
        m["vs"] = ref
        m["regret"] = br["mean"]
        m["regret_ci"] = br["ci"]
        m["regret_per_context"] = br["per_context"]
        m["within_5pct"] = br["within_5pct"]
        m["regret_abs"] = float(per_abs.mean())
        m["regret_abs_ci"] = [float(x) for x in np.percentile(ab, [2.5, 97.5])]
        m["regret_abs_per_context"] = [float(x) for x in per_abs]
