"""``evacgym/VestibuleDesign-v1`` (and ``-v0``, the engine's options): choose the geometry of a closed vestibule, one evacuation per step.

The crowd model is the Social Force Model of Sticco, Frank & Dorso, "Faster and safer evacuations
induced by closed vestibules" (:mod:`evacgym.sfm`). An episode is one design decision: a
contextual bandit (the context is the crowd: desired speed and number of agents).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import fields as dataclass_fields
from typing import Any, Mapping, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..sfm import DIAMETER, SceneFamily, Scenario, SFMParams, Simulation, get_family, simulate
from ..sfm.numerics import Numerics, given_numerics
from ..sfm.batch import simulate_many
from ..sfm.paper_families import ONE_DOOR, TWO_DOOR
from . import _checks
from ._config import Crowd, CrowdContext, DesignReward, Episode, fold
from .rewards import OVERLAP_FLOOR, design_reward, effective_flow
from .render import FrameRendering

__all__ = [
    "DesignEnv", "VestibuleDesignEnv", "PAPER_D_GRID", "PAPER_W_GRID", "PAPER_OPTIMUM",
    "design_to_action", "action_to_design", "reference_cache_clear", "design_reward", "OVERLAP_FLOOR",
]

#: The paper's vestibule widths ``d`` [agent diameters] (Figs. 4 and 7).
PAPER_D_GRID: tuple[float, ...] = (2.0, 3.0, 4.0, 5.0)
#: Vestibule door widths ``w`` [agent diameters] on the paper's integer grid. The figures are not in
#: the source we have; the text discusses ``w`` from 2 to beyond 10, so we use 2..14.
PAPER_W_GRID: tuple[float, ...] = tuple(float(w) for w in range(2, 15))
#: The paper's best designs at ``v_d = 6`` m/s, N = 200: ``(d, w)`` per layout.
PAPER_OPTIMUM: dict[str, tuple[float, float]] = {ONE_DOOR.name: (4.0, 6.0), TWO_DOOR.name: (4.0, 8.0)}

#: Measurements dropped from ``info`` because they are wall-clock timings (not reproducible).
_TIMING_KEYS = ("wall_time_s", "ns_per_agent_step")

# No-vestibule reference runs, shared by all environments of a process: key -> run summary.
_REFERENCE: OrderedDict = OrderedDict()
_REFERENCE_MAX = 4096


def reference_cache_clear() -> None:
    """Forget the cached no-vestibule reference runs of this process."""
    _REFERENCE.clear()


def action_to_design(action, d_bounds: Sequence[float], w_bounds: Sequence[float]) -> tuple[float, float]:
    """Map a normalised action in ``[-1, 1]²`` (clipped; NaN raises) to ``(d, w)`` in the bounds:
    ``d = d_lo + (a₀ + 1)/2 · (d_hi − d_lo)``, likewise ``w``."""
    a = _checks.vector_action(action, 2)
    d = d_bounds[0] + 0.5 * (a[0] + 1.0) * (d_bounds[1] - d_bounds[0])
    w = w_bounds[0] + 0.5 * (a[1] + 1.0) * (w_bounds[1] - w_bounds[0])
    return float(d), float(w)


def design_to_action(d: float, w: float, d_bounds: Sequence[float], w_bounds: Sequence[float]) -> np.ndarray:
    """Inverse of :func:`action_to_design` (``float32``; a bound of zero width maps to 0)."""
    def norm(v, lo, hi):
        return 0.0 if hi == lo else 2.0 * (v - lo) / (hi - lo) - 1.0
    return np.array([norm(d, *d_bounds), norm(w, *w_bounds)], dtype=np.float32)


def _context_spec(name: str, spec, low: float, high: float, integral: bool):
    """``None`` or ``("uniform", lo, hi)`` or ``("choice", [values])``, validated."""
    if spec is None:
        return None
    if not isinstance(spec, (tuple, list)) or not spec or spec[0] not in ("uniform", "choice"):
        raise ValueError(f"context[{name!r}] must be ('uniform', low, high) or ('choice', [values]), got {spec!r}")
    f = (lambda n, v: _checks.integer(n, v, int(low), int(high))) if integral else \
        (lambda n, v: _checks.number(n, v, low, high))
    if spec[0] == "uniform":
        if len(spec) != 3:
            raise ValueError(f"context[{name!r}] must be ('uniform', low, high), got {spec!r}")
        lo, hi = f(f"context[{name!r}] low", spec[1]), f(f"context[{name!r}] high", spec[2])
        if hi < lo:
            raise ValueError(f"context[{name!r}] must have low <= high, got {spec!r}")
        return ("uniform", lo, hi)
    if len(spec) != 2 or not isinstance(spec[1], (tuple, list)) or not spec[1]:
        raise ValueError(f"context[{name!r}] must be ('choice', [values]), got {spec!r}")
    return ("choice", tuple(f(f"context[{name!r}] value", v) for v in spec[1]))


def _clean(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in _TIMING_KEYS}


class DesignEnv(FrameRendering, gym.Env):
    """
    ## Description

    The design task of any registered scene family (:mod:`evacgym.sfm.families`): one step picks a
    design (the family's parameters), runs ``k`` evacuations of a crowd of ``n_agents`` with desired
    speed ``v_d`` and rewards a high flow and a low overlap relative to the family's reference scene
    (the bare room for the paper's vestibules) with the same crowds. One step per episode: a
    contextual bandit. ``gymnasium.make("evacgym/Design-v0", family="two-door")``;
    ``evacgym/VestibuleDesign-v1`` is the paper's task under the paper's reading, with its ``(d, w)``
    helpers (``-v0``: the engine's options).

    ## Action Space

    ``action_type="continuous"`` (default): ``Box(-1, 1, (P,), float32)`` with one entry per family
    parameter in schema order, each mapped affinely onto the parameter's design bounds (the schema's
    ``[low, high]``, or ``bounds={name: (lo, hi)}``); outside values are clipped, NaN or a wrong shape
    raises ``ValueError``. ``action_type="discrete"``: ``Discrete(∏ len(lattice))`` over the product of
    the parameters' lattices (the schema's steps, or ``lattice={name: values}``), last parameter
    fastest. :meth:`design_values` / :meth:`action_values` convert.

    ## Observation Space

    ``Box(-1, 1, (2,), float32)``: the context ``(v_d, N)`` normalised over ``v_d_bounds`` and
    ``n_agents_bounds``, as in VestibuleDesign.

    ## Rewards

    ``r = flow_weight · (J̄ / J̄₀ − 1) − overlap_weight · (Ō / max(Ō₀, 1 mm) − 1)`` against the family's
    reference scene with the same seeds (``reference="paired"``), or the raw
    ``flow_weight · J̄ − overlap_weight · Ō / D`` with ``reference=None`` (the only choice for a
    family without a reference scene). ``info["design"]`` holds the design; every parameter is also
    a key of ``info``.

    ## Starting State, Episode End, Arguments

    As VestibuleDesign (context draws, ``seed_pool``, ``reset(options=...)``, one step per
    episode), with ``family`` (a registered name or a :class:`~evacgym.sfm.families.SceneFamily`),
    ``bounds`` and ``lattice`` in place of ``layout``, ``d_bounds``/``w_bounds`` and the grids.

    ## Version History

    * v0: initial version.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 1}
    _window_title = "evacgym Design-v0"

    def __init__(
        self,
        family: str | SceneFamily = ONE_DOOR.name,
        *,
        action_type: str = "continuous",
        bounds: Mapping[str, Sequence[float]] | None = None,
        lattice: Mapping[str, Sequence[float]] | None = None,
        crowd: "CrowdContext | Crowd | dict | None" = None,
        k: int = 1,
        seed_pool: int | None = 30,
        reward: "DesignReward | dict | None" = None,
        episode: "Episode | dict | None" = None,
        reading=None,
        numerics: "Numerics | dict | None" = None,
        render_mode: str | None = None,
        render_time: float = 7.0,
        **options: Any,
    ) -> None:
        from ..sfm.readings import get_reading

        where = type(self).__name__
        num_options = {k_: options.pop(k_) for k_ in ("dt", "parallel", "threads") if k_ in options}
        if isinstance(crowd, Crowd) and not isinstance(crowd, CrowdContext):  # a plain crowd: no draws
            crowd = CrowdContext(**{f.name: getattr(crowd, f.name) for f in dataclass_fields(Crowd)})
        groups = fold(where, options, {
            "crowd": (crowd, CrowdContext, ("v_d", "n_agents", "sfm_params", "context", "v_d_bounds",
                                            "n_agents_bounds")),
            "reward": (reward, DesignReward, ("reference", "flow_weight", "overlap_weight")),
            "episode": (episode, Episode, ("time_limit", "evac_fraction")),
        }, extra=("dt", "parallel", "threads"))
        #: the grouped settings (``crowd=``, ``reward=``, ``episode=``), options folded in
        self.crowd, self.reward_settings, self.episode = groups["crowd"], groups["reward"], groups["episode"]
        if self.crowd.params is not None:
            raise ValueError(f"crowd.params applies to Pedestrians-v0 only; {where} takes crowd.sfm_params (a dict)")
        v_d, n_agents, context = self.crowd.v_d, self.crowd.n_agents, self.crowd.context
        v_d_bounds, n_agents_bounds, sfm_params = self.crowd.v_d_bounds, self.crowd.n_agents_bounds, self.crowd.sfm_params
        reference = self.reward_settings.reference
        flow_weight, overlap_weight = self.reward_settings.flow_weight, self.reward_settings.overlap_weight
        time_limit, evac_fraction = self.episode.time_limit, self.episode.evac_fraction

        get_reading(reading)  # validate now: a name of evacgym.sfm.readings.READINGS, a Reading or a JSON path
        self.reading = reading
        try:
            self.family = get_family(family)
        except ValueError as exc:
            raise ValueError(f"family: {exc}") from None
        if not self.family.params:
            raise ValueError(f"family {self.family.name!r} has no design parameters")
        self.action_type = _checks.choice("action_type", action_type, ("continuous", "discrete"))
        self.bounds, self.lattice = self._design_space(bounds, lattice)
        self.reference_scene = self.family.reference
        self.v_d_bounds = _checks.bounds("v_d_bounds", v_d_bounds, 0.0, 20.0)
        self.n_agents_bounds = _checks.bounds("n_agents_bounds", n_agents_bounds, 1, 1000, integral=True)
        self.v_d = _checks.number("v_d", v_d, *self.v_d_bounds)
        if self.v_d <= 0:
            raise ValueError(f"v_d must be > 0 m/s, got {v_d!r}")
        self.n_agents = _checks.integer("n_agents", n_agents, *self.n_agents_bounds)
        context = dict(context or {})
        unknown = set(context) - {"v_d", "n_agents"}
        if unknown:
            raise ValueError(f"context keys must be among ('v_d', 'n_agents'), got {sorted(unknown)}")
        self.context = {
            "v_d": _context_spec("v_d", context.get("v_d"), max(self.v_d_bounds[0], 1e-3), self.v_d_bounds[1], False),
            "n_agents": _context_spec("n_agents", context.get("n_agents"), *self.n_agents_bounds, True),
        }
        self.k = _checks.integer("k", k, 1, 1000)
        if seed_pool is not None:
            seed_pool = _checks.integer("seed_pool", seed_pool, self.k, 2**31 - 1)
        self.seed_pool = seed_pool
        self.reference = reference
        if reference not in ("paired", None):
            raise ValueError(f"reference must be 'paired' or None, got {reference!r}")
        if reference == "paired" and self.reference_scene is None:
            raise ValueError(f"reference='paired' needs a family with a reference scene; {self.family.name!r} has none "
                             "(pass reference=None)")
        self.flow_weight = _checks.number("flow_weight", flow_weight, 0.0)
        self.overlap_weight = _checks.number("overlap_weight", overlap_weight, 0.0)
        # the numerical choices: numerics= and the env's own dt / parallel / threads, one Numerics
        self.numerics = given_numerics(numerics, where, dt=num_options.get("dt"),
                                       parallel=bool(num_options.get("parallel")) or None,
                                       threads=num_options.get("threads"))
        self.dt = self.numerics.dt
        self.time_limit = _checks.number("time_limit", time_limit, 0.0, 1e5, low_open=True)
        self.evac_fraction = _checks.number("evac_fraction", evac_fraction, 0.0, 1.0, low_open=True)
        self.sfm_params = dict(sfm_params or {})
        SFMParams.paper(v_d=self.v_d, **self.sfm_params)  # validate now
        self.parallel = self.numerics.parallel
        self.threads = self.numerics.threads
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.render_time = _checks.number("render_time", render_time, 0.0)

        self.observation_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        n_par = len(self.bounds)
        if self.action_type == "continuous":
            self.action_space = spaces.Box(-1.0, 1.0, (n_par,), dtype=np.float32)
        else:
            self.action_space = spaces.Discrete(int(np.prod([len(v) for v in self.lattice.values()])))
        self._episode: dict | None = None
        self._done = True
        self._snapshot = None
        self._renderer = None
        self._window = None

    def _design_space(self, bounds, lattice) -> tuple[dict, dict]:
        """The design box and lattice per parameter: the family's schema, overridden by name."""
        fam = self.family
        bounds, lattice = dict(bounds or {}), dict(lattice or {})
        for what, given in (("bounds", bounds), ("lattice", lattice)):
            unknown = set(given) - set(fam.param_names)
            if unknown:
                raise ValueError(f"{what}: family {fam.name!r} has no parameter(s) {sorted(unknown)}; "
                                 f"its parameters are {fam.param_names}")
        box, grid = {}, {}
        for p in fam.params:
            lo, hi = given = bounds.get(p.name, (p.low, p.high))
            if not isinstance(given, (tuple, list)) or len(given) != 2:
                raise ValueError(f"bounds[{p.name!r}] must be a (low, high) pair, got {given!r}")
            lo, hi = p.check(lo), p.check(hi)
            if hi < lo:
                raise ValueError(f"bounds[{p.name!r}] must have low <= high, got {given!r}")
            box[p.name] = (lo, hi)
            vals = lattice.get(p.name)
            vals = p.lattice() if vals is None else tuple(p.check(v) for v in vals)
            if not vals:
                raise ValueError(f"lattice[{p.name!r}] must not be empty")
            grid[p.name] = tuple(float(v) for v in vals)
        return box, grid

    # ------------------------------------------------------------- design helpers (dicts)
    def design_values(self, action) -> dict[str, float]:
        """The design ``{parameter: value}`` of an action of this env's action space: a continuous
        action maps affinely from ``[-1, 1]`` (clipped; NaN raises) onto each parameter's bounds; a
        discrete one indexes the lattice (schema order, last parameter fastest)."""
        names = list(self.bounds)
        if self.action_type == "continuous":
            a = _checks.vector_action(action, len(names))
            return {n: float(lo + 0.5 * (x + 1.0) * (hi - lo)) for n, x, (lo, hi) in zip(names, a, self.bounds.values())}
        i = action
        if isinstance(i, np.ndarray) and i.shape == () and np.issubdtype(i.dtype, np.integer):
            i = int(i)
        n = self.action_space.n
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < n:
            raise ValueError(f"action must be an integer lattice index in [0, {n - 1}], got {action!r}")
        out, rest = {}, int(i)
        for name in reversed(names):
            vals = self.lattice[name]
            rest, j = divmod(rest, len(vals))
            out[name] = vals[j]
        return {n: out[n] for n in names}

    def action_values(self, design: Mapping[str, float]) -> np.ndarray:
        """The continuous action of a design (inverse of :meth:`design_values`; ``float32``)."""
        out = []
        for name, (lo, hi) in self.bounds.items():
            v = float(design[name])
            out.append(0.0 if hi == lo else 2.0 * (v - lo) / (hi - lo) - 1.0)
        return np.array(out, dtype=np.float32)

    def _scenario(self, design: Mapping[str, float], v_d: float, n: int) -> Scenario:
        d, w = design.get("d"), design.get("w")
        rest = {k: v for k, v in design.items() if k not in ("d", "w")}
        return Scenario(layout=self.family.name, d=d, w=w, v_d=v_d, n_agents=n, design=rest)

    def _reference(self, v_d: float, n: int) -> Scenario:
        fam, values = self.reference_scene
        vals = dict(values)
        d, w = vals.pop("d", None), vals.pop("w", None)
        return Scenario(layout=fam, d=d, w=w, v_d=v_d, n_agents=n, design=vals)

    def _design_info(self, plan: dict) -> dict:
        return {"design": dict(plan["design"]), **plan["design"], "layout": self.family.name}

    # ------------------------------------------------------------------------ context
    def _norm(self, v: float, lo: float, hi: float) -> float:
        return 0.0 if hi == lo else float(np.clip(2.0 * (v - lo) / (hi - lo) - 1.0, -1.0, 1.0))

    def _draw(self, name: str, fixed):
        spec = self.context[name]
        if spec is None:
            return fixed
        if spec[0] == "choice":
            return spec[1][int(self.np_random.integers(len(spec[1])))]
        if name == "n_agents":
            return int(self.np_random.integers(spec[1], spec[2] + 1))
        return float(self.np_random.uniform(spec[1], spec[2]))

    def _observation(self) -> np.ndarray:
        e = self._episode
        return np.array([self._norm(e["v_d"], *self.v_d_bounds),
                         self._norm(e["n_agents"], *self.n_agents_bounds)], dtype=np.float32)

    # ------------------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"v_d", "n_agents", "seeds"}
        if unknown:
            raise ValueError(f"reset options must be among ('v_d', 'n_agents', 'seeds'), got {sorted(unknown)}")
        v_d = self._draw("v_d", self.v_d)
        n = self._draw("n_agents", self.n_agents)
        if self.seed_pool is not None:
            seeds = [int(s) for s in self.np_random.choice(self.seed_pool, size=self.k, replace=False)]
        else:
            seeds = [int(s) for s in self.np_random.integers(0, 2**31 - 1, size=self.k)]
        if "v_d" in options:
            v_d = _checks.number("v_d", options["v_d"], *self.v_d_bounds)
            if v_d <= 0:
                raise ValueError(f"v_d must be > 0 m/s, got {options['v_d']!r}")
        if "n_agents" in options:
            n = _checks.integer("n_agents", options["n_agents"], *self.n_agents_bounds)
        if "seeds" in options:
            s = options["seeds"]
            if not isinstance(s, (list, tuple, np.ndarray)) or len(s) < 1:
                raise ValueError(f"seeds must be a non-empty sequence of integers >= 0, got {s!r}")
            seeds = [_checks.integer("seeds value", v, 0) for v in s]
        self._episode = {"v_d": float(v_d), "n_agents": int(n), "seeds": seeds}
        self._done = False
        self._snapshot = None
        info = {"v_d": float(v_d), "n_agents": int(n), "seeds": list(seeds)}
        if self.render_mode == "human":
            self.render()
        return self._observation(), info

    def _run(self, scenario: Scenario, seed: int, record: bool = False):
        return simulate(scenario, seed=seed, params=SFMParams.paper(v_d=scenario.v_d, **self.sfm_params),
                        time_limit=self.time_limit, evac_fraction=self.evac_fraction, record=record,
                        reading=self.reading, numerics=self.numerics)

    def _reference_key(self, v_d: float, n: int, seed: int) -> tuple:
        # every numerical choice that can change a result (thread counts and parallel forces cannot)
        num = self.numerics.replace(threads=None, parallel=False)
        return (v_d, n, seed, num, self.time_limit, self.evac_fraction, tuple(sorted(self.sfm_params.items())),
                self.reading, self.reference_scene[0], tuple(sorted(self.reference_scene[1].items())))

    def _store_reference(self, v_d: float, n: int, seed: int, summary: dict) -> None:
        _REFERENCE[self._reference_key(v_d, n, seed)] = summary
        if len(_REFERENCE) > _REFERENCE_MAX:
            _REFERENCE.popitem(last=False)

    def _reference_run(self, v_d: float, n: int, seed: int) -> dict:
        key = self._reference_key(v_d, n, seed)
        hit = _REFERENCE.get(key)
        if hit is None:
            res = self._run(self._reference(v_d, n), seed)
            hit = _clean(res.summary())
            self._store_reference(v_d, n, seed, hit)
        else:
            _REFERENCE.move_to_end(key)
        return dict(hit, p_block=dict(hit["p_block"]))

    def _flow(self, s: dict) -> float:
        """Flow of a run, or ``evacuated / time_limit`` when it did not finish (:func:`effective_flow`)."""
        return effective_flow(s["flow"], bool(s["finished"]), s["evacuated"], self.time_limit)

    @staticmethod
    def _means(runs: list[dict], flows: list[float]) -> dict:
        dens = [r["mean_inner_density"] for r in runs if r["mean_inner_density"] is not None]
        kinds = sorted({k for r in runs for k in r["p_block"]})
        return {
            "flow": float(np.mean(flows)),
            "mean_overlap": float(np.mean([r["mean_overlap"] or 0.0 for r in runs])),
            "mean_inner_density": float(np.mean(dens)) if dens else None,
            "p_block": {k: float(np.mean([r["p_block"].get(k, 0.0) for r in runs])) for k in kinds},
            "finished": all(r["finished"] for r in runs),
            "n_finished": sum(bool(r["finished"]) for r in runs),
        }

    def step(self, action):
        plan = self.plan_step(action)
        return self.finish_step(plan, self.run_plans([plan], threads=self.threads)[0])

    # The step in three parts, so that a vector env can run the simulations of many envs as one
    # batch (:class:`evacgym.envs.vector.VestibuleDesignVectorEnv`).
    def plan_step(self, action) -> dict:
        """The simulations a step needs: the design's ``k`` runs and the uncached references."""
        if self._episode is None:
            raise RuntimeError("call reset() before step()")
        if self._done:
            raise RuntimeError("the episode is over (one design per episode): call reset()")
        design = self.design_values(action)
        e = self._episode
        scenario = self._scenario(design, e["v_d"], e["n_agents"])
        jobs = [(scenario, seed) for seed in e["seeds"]]
        missing = []
        if self.reference == "paired":
            missing = [s for s in dict.fromkeys(e["seeds"]) if self._reference_key(e["v_d"], e["n_agents"], s)
                       not in _REFERENCE]
            jobs += [(self._reference(e["v_d"], e["n_agents"]), s) for s in missing]
        return {"action": action, "design": design, "scenario": scenario, "jobs": jobs, "missing": missing}

    def run_plans(self, plans: Sequence[dict], threads: int | None = None) -> list[list]:
        """Run the jobs of several plans (of this env's settings) as one batch; results per plan."""
        jobs = [j for p in plans for j in p["jobs"]]
        num = self.numerics if threads is None else self.numerics.replace(threads=threads)
        common = dict(time_limit=self.time_limit, evac_fraction=self.evac_fraction,
                      record=self.render_mode is not None, reading=self.reading, numerics=num)
        params = [SFMParams.paper(v_d=sc.v_d, **self.sfm_params) for sc, _ in jobs]
        if self.parallel:  # each run on all threads, one after another
            flat = [simulate(sc, seed=sd, params=pa, **common) for (sc, sd), pa in zip(jobs, params)]
        else:
            flat = simulate_many([sc for sc, _ in jobs], [sd for _, sd in jobs], params=params, **common)
        out, k = [], 0
        for p in plans:
            out.append(flat[k:k + len(p["jobs"])])
            k += len(p["jobs"])
        return out

    def finish_step(self, plan: dict, results: list):
        """Reward, observation and info from a plan's results."""
        e = self._episode
        scenario, action = plan["scenario"], plan["action"]
        k = len(e["seeds"])
        for seed, res in zip(plan["missing"], results[k:]):
            self._store_reference(e["v_d"], e["n_agents"], seed, _clean(res.summary()))
        runs, flows = [], []
        for i, res in enumerate(results[:k]):
            if i == 0 and self.render_mode is not None:
                self._snapshot = (scenario.build_layout(), res)
            s = _clean(res.summary())
            runs.append(s)
            flows.append(self._flow(s))
        m = self._means(runs, flows)
        info: dict[str, Any] = {**self._design_info(plan), **{k: e[k] for k in ("v_d", "n_agents")},
                                "seeds": list(e["seeds"]), **m, "runs": runs}
        if self.action_type == "discrete":
            info["action_index"] = int(action)
        if self.reference == "paired":
            ref_runs = [self._reference_run(e["v_d"], e["n_agents"], s) for s in e["seeds"]]
            ref_flows = [self._flow(s) for s in ref_runs]
            ref = self._means(ref_runs, ref_flows)
            if ref["flow"] <= 0:
                raise ValueError(f"the no-vestibule reference evacuated nobody within time_limit={self.time_limit:g} s; "
                                 "raise time_limit")
            flow_term, overlap_term = design_reward(m["flow"], m["mean_overlap"], ref["flow"], ref["mean_overlap"],
                                                    flow_weight=self.flow_weight,
                                                    overlap_weight=self.overlap_weight)
            info["reference"] = {**ref, "runs": ref_runs}
        else:
            flow_term, overlap_term = design_reward(m["flow"], m["mean_overlap"], None, None,
                                                    flow_weight=self.flow_weight,
                                                    overlap_weight=self.overlap_weight)
        info["reward_terms"] = {"flow": flow_term, "overlap": overlap_term}
        reward = float(flow_term + overlap_term)
        self._done = True
        if self.render_mode == "human":
            self.render()
        return self._observation(), reward, True, False, info

    # ---------------------------------------------------------------------- rendering
    def _frame(self) -> np.ndarray:
        from .render import SceneRenderer, agent_overlaps

        if self._renderer is None:
            self._renderer = SceneRenderer(self._extent())
        e = self._episode
        if self._snapshot is None:
            # Before the step: the crowd of the first initial condition in the reference scene.
            start = self._reference if self.reference_scene is not None else \
                (lambda v_d, n: self._scenario(self.family.defaults(), v_d, n))
            layout = start(e["v_d"], e["n_agents"]).build_layout()
            sim = Simulation(layout, SFMParams.paper(v_d=e["v_d"], **self.sfm_params), seed=e["seeds"][0],
                             n_agents=e["n_agents"], reading=self.reading)
            x, y = sim.initial_positions[:, 0], sim.initial_positions[:, 1]
            title = f"v_d = {e['v_d']:.2f} m/s  N = {e['n_agents']}  (choose {', '.join(self.bounds)})"
            walls, doors = layout.wall_array(), []
        else:
            layout, res = self._snapshot
            tr = res.trajectory
            times = np.unique(tr.time)
            if len(times):
                t = times[times <= self.render_time + 1e-9]
                t = t[-1] if len(t) else times[0]
                sel = tr.time == t
                x, y = tr.x[sel], tr.y[sel]
            else:
                t, x, y = 0.0, np.zeros(0), np.zeros(0)
            walls = layout.wall_array()
            doors = [dd.segment.as_array() for dd in layout.doors]
            flow = "-" if res.flow is None else f"{res.flow:.2f}"
            shown = "  ".join(f"{k} = {v:.2f}" for k, v in layout.design.items())
            title = f"{shown}  t = {t:.1f} s  J = {flow} p/s"
        ov = agent_overlaps(x, y, walls, SFMParams.paper().radius)
        region = self.family.density_region
        regions = [] if region not in layout.regions else [
            (lambda r: (r.xmin, r.xmax, r.ymin, r.ymax))(layout.regions[region])]
        return self._renderer.frame(walls, x, y, ov, doors=doors, regions=regions, title=title)

    def _extent(self) -> tuple[float, float, float, float]:
        """The rendered window [m]: the layouts of the default design and of the box's upper corner."""
        corner = {n: hi for n, (_, hi) in self.bounds.items()}
        boxes = []
        for design in (self.family.defaults(), corner):
            try:
                boxes.append(self._scenario(design, self.v_d, self.n_agents).build_layout().bounds())
            except ValueError:  # a corner the family's builder refuses
                continue
        b = np.array(boxes)
        return (float(b[:, 0].min()) - 0.5, float(b[:, 1].max()) + 1.5, float(b[:, 2].min()) - 0.5,
                float(b[:, 3].max()) + 0.5)

    def _render_ready(self) -> bool:
        return self._episode is not None


class VestibuleDesignEnv(DesignEnv):
    """
    ## Description

    A crowd of ``n_agents`` pedestrians with desired speed ``v_d`` evacuates a 20 m × 20 m room
    through a closed vestibule (Sticco, Frank & Dorso). The agent picks the vestibule geometry:
    its width ``d`` and its total door width ``w``, both in agent diameters (0.46 m), non-integer
    values allowed. The step runs ``k`` evacuations (one per initial condition) with that design and
    rewards a high flow and a low crowd pressure (overlap), relative to the same crowd leaving the
    room without a vestibule. One step per episode: a contextual bandit. The layout kind
    (``"one-door"``: one door of width ``w`` in front of the exit; ``"two-door"``: two doors of
    ``w/2`` beside a middle panel) is an argument.

    The paper's optimum at ``v_d = 6`` m/s, N = 200 is ``d = 4, w = 6`` (one door) and
    ``d = 4, w = 8`` (two doors), about 70 % more flow than without a vestibule.

    ## Action Space

    ``action_type="continuous"`` (default): ``Box(-1, 1, (2,), float32)`` mapped affinely onto the
    bounds, ``d = d_lo + (a₀ + 1)/2 · (d_hi − d_lo)`` and ``w = w_lo + (a₁ + 1)/2 · (w_hi − w_lo)``
    (defaults ``d ∈ [2, 5]``, ``w ∈ [2, 14]``, the paper's ranges). Values outside the box are
    clipped, as in Gymnasium's continuous control environments; NaN or a wrong shape raises
    ``ValueError``. Helpers: :meth:`design_from_action`, :meth:`action_from_design`.

    ``action_type="discrete"``: ``Discrete(len(d_grid) · len(w_grid))`` over the paper's grid
    (``PAPER_D_GRID × PAPER_W_GRID``, 4 × 13 = 52 designs by default), index ``i_d · len(w_grid) + i_w``,
    so RL and grid search compare on the same set. Helpers: :meth:`design_from_index`,
    :meth:`index_from_design`. Actions outside the space raise ``ValueError``.

    ## Observation Space

    ``Box(-1, 1, (2,), float32)``: the context, normalised affinely onto ``[-1, 1]``:

    | Num | Observation | Min | Max |
    |-----|-------------|-----|-----|
    | 0 | desired speed ``v_d`` over ``v_d_bounds`` (default 1..6 m/s) | -1 | 1 |
    | 1 | number of agents ``N`` over ``n_agents_bounds`` (default 10..600) | -1 | 1 |

    ## Rewards

    With ``J̄`` the mean flow over the step's ``k`` runs [agents/s] and ``Ō`` their mean overlap [m]
    (mean over agents in the room and sample times, as in the paper), and ``J̄₀``, ``Ō₀`` the same for
    the *no-vestibule* room with the same crowd and the same initial conditions
    (``reference="paired"``, the default; cached per process, so repeated seeds cost nothing):

    ``r = flow_weight · (J̄ / J̄₀ − 1) − overlap_weight · (Ō / max(Ō₀, 1 mm) − 1)``

    (:func:`evacgym.envs.rewards.design_reward`, the one definition the design searchers of
    :mod:`evacgym.agents` use too), so ``r = 0`` is "as good as no vestibule"; the paper reports about 70 % more flow at its
    optimum, a flow term of about ``+0.7``. With ``reference=None`` the reward is raw: ``flow_weight · J̄ − overlap_weight · Ō / D``
    (agents/s and agent diameters).

    An evacuation that hits ``time_limit`` before ``evac_fraction`` of the agents left has no flow;
    it counts with ``J = evacuated / time_limit``, which is below the flow of any run that finishes
    in time, so unfinished runs are always ranked last, with a finite reward. ``info["finished"]``
    tells. If the reference itself evacuates nobody in time the step raises ``ValueError`` (raise
    ``time_limit``).

    ``info`` carries every raw measurement: per run (``info["runs"]``) and for the reference
    (``info["reference"]["runs"]``) the engine's summary (flow, evacuated, evacuation time, mean
    inner-vestibule density, mean overlap, blocking-cluster probabilities, steps), plus the means
    and the two reward terms. Wall-clock timings are left out so that ``info`` is reproducible.

    ## Starting State

    The context is ``(v_d, n_agents)``, fixed by default; with ``context={"v_d": ("uniform", 3, 6)}``
    (or ``("choice", [3, 4.5, 6])``, and likewise ``"n_agents"``) it is drawn per episode from
    ``self.np_random``. The ``k`` initial conditions (random positions and velocities) are seeds
    drawn from ``self.np_random``: from ``range(seed_pool)`` without replacement (default 30, the
    paper's number of initial conditions), or from all 31-bit integers with ``seed_pool=None``.
    ``reset(options={"v_d": ..., "n_agents": ..., "seeds": [...]})`` forces any of them.

    ## Episode End

    1. Termination: after the one step (``terminated=True``). Stepping again without ``reset`` raises.
    2. Truncation: never (each evacuation has its own simulated ``time_limit``, see Rewards).

    ## Arguments

    ```python
    >>> import gymnasium as gym
    >>> import evacgym
    >>> env = gym.make("evacgym/VestibuleDesign-v1", n_agents=20, dt=5e-4, time_limit=30.0)
    >>> env
    <OrderEnforcing<PassiveEnvChecker<VestibuleDesignEnv<evacgym/VestibuleDesign-v1>>>>
    >>> env.unwrapped.reading
    'exit-slip'

    ```

    | Parameter | Type | Default | Description |
    |-----------|------|---------|-------------|
    | ``layout`` | str | ``"one-door"`` | ``"one-door"`` or ``"two-door"`` |
    | ``action_type`` | str | ``"continuous"`` | ``"continuous"`` or ``"discrete"`` |
    | ``d_bounds``, ``w_bounds`` | (float, float) | (2, 5), (2, 14) | continuous design bounds [agent diameters] |
    | ``d_grid``, ``w_grid`` | sequence | paper grid | discrete designs |
    | ``crowd`` | CrowdContext or dict | None | ``CrowdContext(v_d, n_agents, sfm_params, context, v_d_bounds, n_agents_bounds)`` (``evacgym.envs``; a ``Crowd`` too): the crowd and its per-episode draws (options below) |
    | ``k`` | int | 1 | evacuations (initial conditions) per step |
    | ``seed_pool`` | int or None | 30 | initial conditions are drawn from ``range(seed_pool)`` |
    | ``reward`` | DesignReward or dict | None | ``DesignReward(reference, flow_weight, overlap_weight)`` (options below) |
    | ``episode`` | Episode or dict | None | ``Episode(time_limit, evac_fraction)``: when each evacuation ends (options below) |
    | ``reading`` | str | ``"exit-slip"`` (v1), None (v0) | a reading of the paper's unstated choices (``evacgym.sfm.readings``: ``"spec"``, ``"paper-literal"``, ``"exit-slip"`` or a reading JSON path); None: the engine's options; the registered id sets it (v1: ``PAPER_READING``) |
    | ``numerics`` | Numerics or dict | None | the engine's numerical choices (``evacgym.sfm.Numerics`` or a dict of its fields: ``integrator``, ``dt``, ``skin``, ``far_every``, ...); the options ``dt``, ``parallel`` and ``threads`` below are its fields too, and one that contradicts it is an error |
    | ``render_mode`` | str | None | ``"rgb_array"`` or ``"human"`` |
    | ``render_time`` | float | 7.0 | simulated time of the rendered snapshot [s] (the paper's Fig. 9) |

    ``**options``: the flat keywords below, each folded into its group above (an unknown keyword
    raises ``TypeError``; one that contradicts the group object given raises ``ValueError``):

    | Option | Group | Type | Default | Description |
    |--------|-------|------|---------|-------------|
    | ``v_d`` | crowd | float | 6 | desired speed [m/s] (fixed context) |
    | ``n_agents`` | crowd | int | 200 | agents (fixed context) |
    | ``context`` | crowd | dict | None | per-episode draws of ``"v_d"`` / ``"n_agents"`` |
    | ``v_d_bounds``, ``n_agents_bounds`` | crowd | pair | (1, 6), (10, 600) | normalisation of the observation |
    | ``sfm_params`` | crowd | dict | None | overrides of ``SFMParams.paper()`` |
    | ``reference`` | reward | str or None | ``"paired"`` | normalise by the no-vestibule runs of the same seeds |
    | ``flow_weight`` | reward | float | 1.0 | weight of the flow term |
    | ``overlap_weight`` | reward | float | 0.5 | weight of the overlap penalty |
    | ``time_limit`` | episode | float | 120 | simulated time limit of each evacuation [s] |
    | ``evac_fraction`` | episode | float | 0.9 | fraction of the agents that must leave |
    | ``dt`` | numerics | float | engine default | integration step [s] |
    | ``parallel`` | numerics | bool | False | numba-threaded forces |
    | ``threads`` | numerics | int | None | threads running the step's evacuations as one batch (default: numba's, all cores) |

    ## Vectorized environment

    ``gymnasium.make_vec("evacgym:evacgym/VestibuleDesign-v1", num_envs=4, vectorization_mode="async")``
    evaluates designs in parallel processes (each keeps its own reference cache).

    ## Version History

    * v1: the paper's reading by default (``reading="exit-slip"``, :data:`evacgym.sfm.readings.PAPER_READING`:
      removal at the exit line and one wall friction per wall group, the reading that meets the most of
      the paper's statements, docs/fidelity.md §7); everything else as v0. ``reading="spec"`` (or
      ``VestibuleDesign-v0``) gives v0's engine options.
    * v0: initial version.
    """

    _window_title = "evacgym VestibuleDesign"

    def __init__(
        self,
        layout: str = ONE_DOOR.name,
        *,
        action_type: str = "continuous",
        d_bounds: Sequence[float] | None = None,
        w_bounds: Sequence[float] | None = None,
        d_grid: Sequence[float] = PAPER_D_GRID,
        w_grid: Sequence[float] = PAPER_W_GRID,
        **common: Any,
    ) -> None:
        self.layout_kind = _checks.choice("layout", layout, (ONE_DOOR.name, TWO_DOOR.name))
        family = get_family(layout)
        d_par, w_par = family.param("d"), family.param("w")
        d_max, w_max = d_par.limits[1], w_par.limits[1]
        self.d_bounds = _checks.bounds("d_bounds", (d_par.low, d_par.high) if d_bounds is None else d_bounds, 0.0, d_max)
        self.w_bounds = _checks.bounds("w_bounds", (w_par.low, w_par.high) if w_bounds is None else w_bounds, 0.0, w_max)
        if self.d_bounds[0] <= 0 or self.w_bounds[0] <= 0:
            raise ValueError(f"d_bounds and w_bounds must be > 0 agent diameters, got {d_bounds!r}, {w_bounds!r}")
        self.d_grid = tuple(_checks.number("d_grid value", v, 0.0, d_max, low_open=True, high_open=True) for v in d_grid)
        self.w_grid = tuple(_checks.number("w_grid value", v, 0.0, w_max, low_open=True, high_open=True) for v in w_grid)
        if not self.d_grid or not self.w_grid:
            raise ValueError("d_grid and w_grid must not be empty")
        super().__init__(family, action_type=action_type,
                         bounds={"d": self.d_bounds, "w": self.w_bounds},
                         lattice={"d": self.d_grid, "w": self.w_grid}, **common)

    # ------------------------------------------------------------------ action helpers
    def design_from_action(self, action) -> tuple[float, float]:
        """``(d, w)`` in agent diameters for an action of this env's action space."""
        if self.action_type == "continuous":
            return action_to_design(action, self.d_bounds, self.w_bounds)
        return self.design_from_index(action)

    def design_values(self, action) -> dict[str, float]:
        d, w = self.design_from_action(action)
        return {"d": d, "w": w}

    def action_from_design(self, d: float, w: float) -> np.ndarray:
        """The continuous action for ``(d, w)`` (inverse of :meth:`design_from_action`)."""
        return design_to_action(d, w, self.d_bounds, self.w_bounds)

    def design_from_index(self, index) -> tuple[float, float]:
        """``(d, w)`` of grid index ``index`` (``i_d · len(w_grid) + i_w``)."""
        i = index
        if isinstance(i, np.ndarray) and i.shape == () and np.issubdtype(i.dtype, np.integer):
            i = int(i)
        n = len(self.d_grid) * len(self.w_grid)
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < n:
            raise ValueError(f"action must be an integer grid index in [0, {n - 1}], got {index!r}")
        i_d, i_w = divmod(int(i), len(self.w_grid))
        return self.d_grid[i_d], self.w_grid[i_w]

    def index_from_design(self, d: float, w: float) -> int:
        """Grid index of the design ``(d, w)`` (must be on the grid)."""
        try:
            return self.d_grid.index(float(d)) * len(self.w_grid) + self.w_grid.index(float(w))
        except ValueError:
            raise ValueError(f"(d, w) = ({d!r}, {w!r}) is not on the grid d in {self.d_grid}, w in {self.w_grid}") from None

    def _design_info(self, plan: dict) -> dict:
        return {"d": plan["design"]["d"], "w": plan["design"]["w"], "layout": self.layout_kind}

    def _extent(self) -> tuple[float, float, float, float]:
        d_hi = max(self.d_bounds[1], max(self.d_grid))
        return (-0.5, 20.0 + d_hi * DIAMETER + 1.5, -0.5, 20.5)
