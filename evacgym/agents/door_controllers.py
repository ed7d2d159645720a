"""Door controllers for ``evacgym/DoorControl-v2`` (any ``DoorControlEnv``) and their evaluation on fresh seeds.

A controller maps the env's observation to an action every ``control_interval`` (0.5 s):

* :class:`AlwaysOpen` — every vestibule door fully open (the static layout of width ``w``).
* :class:`StaticOpening` — every door held at one opening ``f`` (or one per door) from the start; with
  ``f = w*/w`` this is the *best static design* ``w*`` built in the same scene (at constant
  openings ``f`` DoorControl is exactly the static layout of width ``f·w``).
  :func:`best_static` builds it from a design optimum.
* :class:`DensityThreshold` — the paper's finding as a feedback rule: the flow is highest when the
  inner-vestibule density is near ``ρ* ≈ 2.5`` agents/m² (lower: the exit is under-used; higher:
  clogging at the exit). With the band ``[ρ* − band, ρ* + band]``:

  - ``ρ > ρ* + band``: *narrow*: target opening ``← max(f_min, target − step)``;
  - ``ρ < ρ* − band``: *open*: target opening ``← min(f_max, target + step)``;
  - inside the band: keep the target (hysteresis: the band is the dead zone, so the doors do not
    chatter around ``ρ*``; a change needs the density to cross the whole band).

  ``ρ`` is the env's observation 2 times :data:`~evacgym.envs.door_control.DENSITY_SCALE`
  (clipped at 8 agents/m², far above the band). ``step = 1`` makes it bang-bang
  (``f_max`` / ``f_min``). The target starts at ``initial`` (default ``f_max``). For discrete
  actions a door is opened when its target is ``≥ 0.5``.
* :class:`PerDoorDensityThreshold` — the same rule at each door of a scene with several doors
  feeding one space (``building``), on the density just past each door.
* :class:`OpeningSchedule` — open loop: each door held at one opening until its delay, then open (a
  staggered release of the rooms).
* :class:`PolicyController` — a trained SB3 policy (``evacgym train door-control``), deterministic.

:func:`evaluate_controller` plays a controller on given simulation seeds (optionally on local
processes or Dask) and returns per-episode flow ``J = n/t_e`` (90 % out), time to 90 % ``t_e``,
mean overlap (mean over the 0.5 s samples of the mean over the agents still inside) and the
return; :func:`summarize` gives means with 95 % intervals.
"""

from __future__ import annotations

import collections
import json
import math
import os

from typing import Any, Iterator, Mapping, Sequence

import numpy as np

from ..envs.door_control import DENSITY_SCALE, DoorControlEnv
from ..sfm import SimulationError
from ..runs.stats import mean_ci

__all__ = [
    "DoorController", "AlwaysOpen", "StaticOpening", "DensityThreshold", "PerDoorDensityThreshold",
    "OpeningSchedule", "PolicyController", "static_grid", "best_static",
    "make_controller", "run_episode", "evaluate_controller", "evaluate_episodes", "summarize", "paired_difference", "CONTROLLERS", "DOOR_EVAL_SEED_BASE",
]

#: Simulation seeds of door-control evaluations start here (training draws below it).
from .._seeds import DOOR_EVAL_SEED_BASE  # noqa: E402  (one place for seeds)


def _n_doors(env) -> int:
    return int(env.unwrapped.n_doors)


class DoorController:
    """Base: ``reset(env, obs, info)`` at the start of an episode, then ``act(obs)`` every step."""

    name = "base"

    def reset(self, env, obs=None, info=None) -> None:
        self.env = env.unwrapped
        self.n_doors = _n_doors(env)

    def reset_options(self) -> dict:
        """Extra ``reset`` options (e.g. the initial openings); called after :meth:`reset`."""
        return {}

    def act(self, obs):  # pragma: no cover - abstract
        raise NotImplementedError

    def _action(self, openings: Sequence[float]):
        return self.env.action_from_openings(list(openings))

    def config(self) -> dict:
        return {"name": self.name}


class AlwaysOpen(DoorController):
    """Every door fully open."""

    name = "always-open"

    def act(self, obs):
        return self._action([1.0] * self.n_doors)


def _unit(name: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not 0.0 <= float(v) <= 1.0:
        raise ValueError(f"{name} must be a number in [0, 1], got {v!r}")
    return float(v)


class StaticOpening(DoorController):
    """Every door held at ``opening`` (from the start of the episode): one number for every door, or
    one per door (a list, in the env's door order; its length must be the env's number of doors)."""

    name = "static"

    def __init__(self, opening: float | Sequence[float] = 1.0, name: str | None = None) -> None:
        if isinstance(opening, (list, tuple, np.ndarray)):
            if len(opening) == 0:
                raise ValueError("opening must be a number in [0, 1] or a non-empty list of them, got []")
            self.opening: float | list[float] = [_unit(f"opening[{i}]", v) for i, v in enumerate(opening)]
        else:
            self.opening = _unit("opening", opening)
        if name:
            self.name = name

    def reset(self, env, obs=None, info=None) -> None:
        super().reset(env, obs, info)
        if isinstance(self.opening, list) and len(self.opening) != self.n_doors:
            raise ValueError(f"opening has {len(self.opening)} values, the env has {self.n_doors} doors")

    def openings(self) -> list[float]:
        """The opening of each door of the env it was reset on."""
        return list(self.opening) if isinstance(self.opening, list) else [self.opening] * self.n_doors

    def reset_options(self) -> dict:
        return {"openings": self.openings()}

    def act(self, obs):
        return self._action(self.openings())

    def config(self) -> dict:
        return {"name": self.name, "opening": self.opening}


def static_grid(levels: Sequence[float], n_doors: int) -> list[list[float]]:
    """Every static design of ``n_doors`` doors with each opening in ``levels`` (``len(levels) ** n_doors``
    designs, in lexicographic order of the sorted levels)."""
    import itertools

    lv = sorted({_unit("levels", v) for v in levels})
    if not lv:
        raise ValueError("levels must hold at least one opening in [0, 1]")
    if isinstance(n_doors, bool) or not isinstance(n_doors, int) or not 1 <= n_doors <= 8:
        raise ValueError(f"n_doors must be an integer in [1, 8], got {n_doors!r}")
    return [list(c) for c in itertools.product(lv, repeat=n_doors)]


def best_static(w_star: float, w_env: float, name: str = "best-static") -> StaticOpening:
    """The static design of door width ``w_star`` in a door-control scene of width ``w_env``."""
    if not 0 < w_star <= w_env + 1e-9:
        raise ValueError(f"w_star must be in (0, w_env = {w_env:g}] agent diameters, got {w_star!r}")
    return StaticOpening(min(1.0, w_star / w_env), name=name)


class DensityThreshold(DoorController):
    """Keep the inner-vestibule density near ``target`` with a dead band (see the module doc).

    Args:
        target: ``ρ*`` [agents/m²] (2.5, the paper's flow-maximising density).
        band: half-width of the dead band [agents/m²] (0.5: narrow above 3.0, open below 2.0).
        step: change of the target opening per decision (0.25; 1 = bang-bang).
        f_min, f_max: range of the target opening (0.2, 1.0).
        initial: target opening at the start (default ``f_max``).
    """

    name = "density-threshold"

    def __init__(self, target: float = 2.5, band: float = 0.5, step: float = 0.25, f_min: float = 0.2,
                 f_max: float = 1.0, initial: float | None = None) -> None:
        def num(name, v, lo, hi, lo_open=False):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (lo < v if lo_open else lo <= v) or v > hi:
                raise ValueError(f"{name} must be a number in {'(' if lo_open else '['}{lo:g}, {hi:g}], got {v!r}")
            return float(v)

        self.target = num("target", target, 0.0, 8.0, True)
        self.band = num("band", band, 0.0, 8.0)
        self.step = num("step", step, 0.0, 1.0, True)
        self.f_min = num("f_min", f_min, 0.0, 1.0)
        self.f_max = num("f_max", f_max, 0.0, 1.0)
        if self.f_min > self.f_max:
            raise ValueError(f"f_min must be <= f_max, got {f_min!r} > {f_max!r}")
        self.initial = self.f_max if initial is None else num("initial", initial, self.f_min, self.f_max)
        self.opening = self.initial
        self.decisions: list[str] = []

    @property
    def low(self) -> float:
        return self.target - self.band

    @property
    def high(self) -> float:
        return self.target + self.band

    def reset(self, env, obs=None, info=None) -> None:
        super().reset(env, obs, info)
        self.opening = self.initial
        self.decisions = []

    def reset_options(self) -> dict:
        return {"openings": [self.initial] * self.n_doors}

    def density(self, obs) -> float:
        return float(np.asarray(obs, dtype=np.float64)[2]) * DENSITY_SCALE

    def decide(self, rho: float) -> float:
        """Update and return the target opening for the inner-vestibule density ``rho``."""
        if rho > self.high:
            self.opening = max(self.f_min, self.opening - self.step)
            self.decisions.append("narrow")
        elif rho < self.low:
            self.opening = min(self.f_max, self.opening + self.step)
            self.decisions.append("open")
        else:
            self.decisions.append("hold")
        return self.opening

    def act(self, obs):
        return self._action([self.decide(self.density(obs))] * self.n_doors)

    def config(self) -> dict:
        return {"name": self.name, "target": self.target, "band": self.band, "step": self.step,
                "f_min": self.f_min, "f_max": self.f_max, "initial": self.initial}


class PerDoorDensityThreshold(DensityThreshold):
    """:class:`DensityThreshold` run separately at each door, for scenes with several doors feeding one
    space (``building``: three room doors onto one corridor).

    Door ``k``'s signal is the density [agents/m²] in the ``front_depth`` m *past* it (downstream, the
    side its normal points to: the corridor just outside a room door), the analogue of the paper's
    inner-vestibule density in front of the exit; door ``k`` narrows when the space it feeds is
    jammed there and opens when it is empty, with the band and step of :class:`DensityThreshold`.
    ``initial``: one number for every door or one per door. The signal is read from the simulation
    (``env.simulation.density``), not from the observation, which has the upstream densities only."""

    name = "density-threshold"

    def __init__(self, target: float = 2.5, band: float = 0.5, step: float = 0.25, f_min: float = 0.2,
                 f_max: float = 1.0, initial: float | Sequence[float] | None = None) -> None:
        per = list(initial) if isinstance(initial, (list, tuple, np.ndarray)) else None
        super().__init__(target, band, step, f_min, f_max, None if per is not None else initial)
        if per is not None:
            if not per:
                raise ValueError("initial must be a number or a non-empty list of openings, got []")
            self.initial_each = [min(max(_unit(f"initial[{i}]", v), self.f_min), self.f_max)
                                 for i, v in enumerate(per)]
        else:
            self.initial_each = None
        self.openings: list[float] = []
        self.regions: list = []

    def reset(self, env, obs=None, info=None) -> None:
        from ..sfm.geometry import Region

        super().reset(env, obs, info)
        if self.initial_each is not None and len(self.initial_each) != self.n_doors:
            raise ValueError(f"initial has {len(self.initial_each)} values, the env has {self.n_doors} doors")
        self.openings = list(self.initial_each) if self.initial_each is not None else [self.initial] * self.n_doors
        depth = float(self.env.front_depth)
        self.regions = []
        for s, (nx, ny) in zip(self.env.doors.segments, self.env.doors.normals):
            xs = (s.x0, s.x1, s.x0 + depth * nx, s.x1 + depth * nx)
            ys = (s.y0, s.y1, s.y0 + depth * ny, s.y1 + depth * ny)
            self.regions.append(Region(min(xs), max(xs), min(ys), max(ys)))

    def reset_options(self) -> dict:
        return {"openings": list(self.openings)}

    def densities(self) -> list[float]:
        """The density past each door now [agents/m²]."""
        sim = self.env.simulation
        return [float(sim.density(r)) for r in self.regions]

    def act(self, obs):
        new = []
        for k, rho in enumerate(self.densities()):
            self.opening = self.openings[k]
            new.append(self.decide(rho))
        self.openings = new
        return self._action(new)

    def config(self) -> dict:
        return {**super().config(), "per_door": True, "initial": self.initial_each or self.initial}


class OpeningSchedule(DoorController):
    """Open loop, no feedback: door ``i`` is held at ``initial[i]`` until ``delays[i]`` seconds of
    simulated time, then at ``final`` (fully open by default). A delay of 0 with ``initial = final``
    is :class:`StaticOpening`. The targets change on the decision grid: door ``i`` switches at the
    first decision at or after ``delays[i]`` (every ``control_interval``, 0.5 s); the leaves then
    slide at the env's panel speed.

    It is the family of staggered releases: rooms emptying into one corridor one after another,
    which is what door *timing* could gain over a static opening there.
    """

    name = "schedule"

    def __init__(self, delays: Sequence[float], initial: float | Sequence[float] = 0.0, final: float = 1.0,
                 name: str | None = None) -> None:
        if isinstance(delays, (str, bytes)) or not hasattr(delays, "__len__") or len(delays) == 0:
            raise ValueError(f"delays must be a non-empty list of seconds >= 0, got {delays!r}")
        self.delays = []
        for i, d in enumerate(delays):
            if isinstance(d, bool) or not isinstance(d, (int, float, np.integer, np.floating)) \
                    or not 0.0 <= float(d) < float("inf"):
                raise ValueError(f"delays[{i}] must be a number of seconds >= 0, got {d!r}")
            self.delays.append(float(d))
        if isinstance(initial, (list, tuple, np.ndarray)):
            if len(initial) != len(self.delays):
                raise ValueError(f"initial has {len(initial)} openings, delays has {len(self.delays)}")
            self.initial = [_unit(f"initial[{i}]", v) for i, v in enumerate(initial)]
        else:
            self.initial = [_unit("initial", initial)] * len(self.delays)
        self.final = _unit("final", final)
        self._k = 0
        if name:
            self.name = name

    def reset(self, env, obs=None, info=None) -> None:
        super().reset(env, obs, info)
        if len(self.delays) != self.n_doors:
            raise ValueError(f"delays has {len(self.delays)} values, the env has {self.n_doors} doors")
        self._k = 0

    def openings_at(self, t: float) -> list[float]:
        """Each door's target opening at simulated time ``t`` [s] (a delay within 1e-9 s counts as reached)."""
        return [self.final if t >= d - 1e-9 else a for d, a in zip(self.delays, self.initial)]

    def release_times(self, interval: float) -> list[float]:
        """When each door is released, on the decision grid of ``interval`` seconds [s]."""
        return [math.ceil(d / interval - 1e-9) * interval for d in self.delays]

    def reset_options(self) -> dict:
        return {"openings": self.openings_at(0.0)}

    def act(self, obs):
        # the targets of [t, t + interval) at decision k; k * interval, not a running sum (no drift)
        a = self._action(self.openings_at(self._k * float(self.env.control_interval)))
        self._k += 1
        return a

    def config(self) -> dict:
        return {"name": self.name, "delays": self.delays, "initial": self.initial, "final": self.final}


class PolicyController(DoorController):
    """A trained Stable-Baselines3 policy (a ``model.zip`` path or a model), deterministic actions."""

    name = "ppo"

    def __init__(self, model: Any, algo: str = "PPO", name: str | None = None) -> None:
        if isinstance(model, (str, bytes)) or hasattr(model, "__fspath__"):
            import stable_baselines3 as sb3

            if algo not in ("PPO", "A2C"):
                raise ValueError(f"algo must be 'PPO' or 'A2C', got {algo!r}")
            self.path = str(model)
            model = getattr(sb3, algo).load(self.path, device="cpu")
        else:
            self.path = None
        self.model = model
        if name:
            self.name = name

    def act(self, obs):
        a, _ = self.model.predict(np.asarray(obs, dtype=np.float32), deterministic=True)
        if self.env.action_type == "discrete":
            return int(np.asarray(a).reshape(()))
        return np.asarray(a, dtype=np.float32)

    def config(self) -> dict:
        return {"name": self.name, "model": self.path}


#: controller kind -> class (``make_controller(kind, **kwargs)``)
CONTROLLERS = {"always-open": AlwaysOpen, "static": StaticOpening, "best-static": StaticOpening,
               "density-threshold": DensityThreshold, "density-threshold-per-door": PerDoorDensityThreshold,
               "schedule": OpeningSchedule, "ppo": PolicyController}


def make_controller(kind: str, **kwargs: Any) -> DoorController:
    if kind not in CONTROLLERS:
        raise ValueError(f"controller must be one of {tuple(CONTROLLERS)}, got {kind!r}")
    if kind == "best-static":
        kwargs.setdefault("name", "best-static")
    return CONTROLLERS[kind](**kwargs)


def run_episode(env_kwargs: Mapping[str, Any], controller: DoorController | tuple[str, dict], sim_seed: int) -> dict:
    """Play one episode of ``DoorControlEnv(**env_kwargs)`` on ``sim_seed``; returns its measurements."""
    if isinstance(controller, tuple):
        controller = make_controller(controller[0], **controller[1])
    env = DoorControlEnv(**dict(env_kwargs))
    try:
        controller.reset(env)
        opts = {"sim_seed": int(sim_seed), **controller.reset_options()}
        obs, info = env.reset(options=opts)
        controller.reset(env, obs, info)
        ret, overlaps, densities, openings = 0.0, [info["mean_overlap"]], [info["inner_density"]], []
        error = None
        while True:
            try:
                obs, r, te, tr, info = env.step(controller.act(obs))
            except SimulationError as exc:
                error, te, tr = str(exc), False, True
                break
            ret += r
            overlaps.append(info["mean_overlap"])
            densities.append(info["inner_density"])
            openings.append(float(np.mean(info["openings"])))
            if te or tr:
                break
        n_target = int(env.n_target)
    finally:
        env.close()
    # An unfinished episode's J is below n_target / time (its 90 % mark lies past the time limit):
    # flow_censored is J where it finished and that bound where it did not (None after an error).
    censored = info.get("flow") if te else (None if error else n_target / float(info["time"]))
    return {"seed": int(sim_seed), "controller": controller.name, "finished": bool(te), "flow": info.get("flow") if te else None,
            "flow_censored": censored, "n_target": n_target,
            "t_e": info.get("t_e") if te else None, "evacuated": int(info["evacuated"]), "time": float(info["time"]),
            "mean_overlap": float(np.mean(overlaps)), "mean_inner_density": float(np.mean(densities)),
            "mean_opening": float(np.mean(openings)) if openings else None, "return": float(ret),
            "panel_stalls": int(info["panel_stalls"]), "error": error}


def _episode_job(job: tuple) -> dict:
    env_kwargs, spec, seed = job
    return run_episode(env_kwargs, spec, seed)


def evaluate_episodes(jobs: Sequence[tuple[Mapping[str, Any], tuple[str, dict], int]], *, workers: int | None = 0,
                      scheduler: str | None = None, client: Any = None, pool: Any = None, store: Any = None,
                      on_episode: Any = None) -> list[dict]:
    """Run ``(env_kwargs, (kind, kwargs), sim_seed)`` episodes: in this process (``workers=0``), on a
    given ``concurrent.futures`` ``pool``, on ``workers`` fresh local processes (spawn), or on Dask (a
    ``client``, or ``scheduler``: ``"local"`` or an address). Results are in job order and do not
    depend on where they ran.

    ``store``: an :class:`~evacgym.runs.episodes.EpisodeStore` or its path. Episodes already there
    are read back, not played; each new one is written as soon as it finishes, so a killed evaluation
    resumes where it stopped. ``on_episode``: called once per job as its episode is ready, those read
    back from the store first (a progress bar)."""
    jobs = [(dict(e), (sp[0], dict(sp[1])), int(s)) for e, sp, s in jobs]
    if store is None:
        out: list[Any] = [None] * len(jobs)
        for i, ep in _played(jobs, workers=workers, scheduler=scheduler, client=client, pool=pool):
            out[i] = ep
            if on_episode is not None:
                on_episode(ep)
        return out
    from ..runs.episodes import EpisodeStore, episode_key

    own = not isinstance(store, EpisodeStore)
    st = EpisodeStore(store) if own else store
    try:
        keys = [episode_key(*j) for j in jobs]
        found = st.get_many(keys)
        todo = list(dict.fromkeys(k for k in keys if k not in found))  # each missing episode once
        count = collections.Counter(keys)
        if on_episode is not None:
            for k in keys:
                if k in found:
                    on_episode(found[k])
        job_of = {k: j for k, j in zip(keys, jobs)}
        for i, ep in _played([job_of[k] for k in todo], workers=workers, scheduler=scheduler, client=client,
                             pool=pool):
            st.put(todo[i], job_of[todo[i]], ep)
            # as the store gives it back, so that a resumed evaluation returns the same dicts (key order too)
            found[todo[i]] = json.loads(json.dumps(ep, sort_keys=True))
            if on_episode is not None:
                for _ in range(count[todo[i]]):
                    on_episode(found[todo[i]])
        return [found[k] for k in keys]
    finally:
        if own:
            st.close()


def _played(jobs: Sequence[tuple], *, workers: int | None, scheduler: str | None, client: Any,
            pool: Any) -> Iterator[tuple[int, dict]]:
    """``(index, episode)`` of each job as it finishes, wherever it runs (see :func:`evaluate_episodes`)."""
    if not jobs:
        return
    if client is not None:
        yield from _played_dask(client, jobs)
        return
    if scheduler:
        from dask.distributed import Client, LocalCluster

        if scheduler == "local":
            cluster = LocalCluster(n_workers=workers or 2, threads_per_worker=1, processes=True, dashboard_address=None)
            client = Client(cluster)
        else:
            cluster, client = None, Client(scheduler, timeout="30s")
        try:
            yield from _played_dask(client, jobs)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
        return
    if pool is not None:
        yield from _played_pool(pool, jobs)
        return
    if not workers or len(jobs) == 1:
        for i, j in enumerate(jobs):
            yield i, _episode_job(j)
        return
    import concurrent.futures as cf
    import multiprocessing as mp

    from .._procs import die_with_parent

    with cf.ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=mp.get_context("spawn"),
                                initializer=die_with_parent, initargs=(os.getpid(),)) as ex:
        yield from _played_pool(ex, jobs)


def _played_pool(pool: Any, jobs: Sequence[tuple]) -> Iterator[tuple[int, dict]]:
    import concurrent.futures as cf

    futs = {pool.submit(_episode_job, j): i for i, j in enumerate(jobs)}
    try:
        for f in cf.as_completed(futs):
            yield futs[f], f.result()
    finally:
        for f in futs:
            f.cancel()


def _played_dask(client: Any, jobs: Sequence[tuple]) -> Iterator[tuple[int, dict]]:
    from dask.distributed import as_completed

    futs = client.map(_episode_job, jobs, pure=False)
    index = {f.key: i for i, f in enumerate(futs)}
    try:
        for f, ep in as_completed(futs, with_results=True):
            yield index[f.key], ep
    finally:
        client.cancel(futs)


def evaluate_controller(env_kwargs: Mapping[str, Any], spec: tuple[str, dict], seeds: Sequence[int],
                        **where: Any) -> list[dict]:
    """Episodes of controller ``spec = (kind, kwargs)`` on ``seeds`` (``where``: see :func:`evaluate_episodes`)."""
    return evaluate_episodes([(env_kwargs, spec, s) for s in seeds], **where)


def summarize(episodes: Sequence[Mapping[str, Any]]) -> dict:
    """Means and 95 % t intervals of J, t_e (finished episodes), mean overlap and return."""
    fin = [e for e in episodes if e["finished"]]
    out: dict[str, Any] = {"n": len(episodes), "n_unfinished": len(episodes) - len(fin),
                           "n_errors": sum(1 for e in episodes if e.get("error"))}
    for key, src in (("J", "flow"), ("t_e", "t_e")):
        s = mean_ci(e[src] for e in fin)
        out[key], out[f"{key}_ci"] = s["mean"], s["ci"]
    for key, src in (("overlap", "mean_overlap"), ("return", "return"), ("rho", "mean_inner_density"),
                     ("opening", "mean_opening")):
        s = mean_ci(e[src] for e in episodes)
        out[key], out[f"{key}_ci"] = s["mean"], s["ci"]
    return out


def paired_difference(a: Sequence[Mapping[str, Any]], b: Sequence[Mapping[str, Any]], key: str = "flow") -> dict:
    """Mean and 95 % t interval of ``a − b`` over the seeds where both have ``key`` (paired by seed):
    ``flow``, ``t_e``: where both finished; ``flow_censored``: every seed (no error)."""
    bs = {e["seed"]: e for e in b}
    diffs = [e[key] - bs[e["seed"]][key] for e in a
             if e["seed"] in bs and e.get(key) is not None and bs[e["seed"]].get(key) is not None]
    s = mean_ci(diffs)
    return {"mean": s["mean"], "ci": s["ci"], "n": s["n"]}

