"""``evacgym batch-bench``: many evacuations as one batch against one after another.

Three benchmarks (``--what``), each in one run with its variants back to back:

* **evacuations**: on the same scenes and seeds, ``--runs`` evacuations of the paper's scene (default
64 × N = 200, 1-door d = 4, w = 6, v_d = 6, to 90 %, the paper's measurements) run (1) one after
another with :func:`~evacgym.sfm.simulate` on one thread, (2) as one batch
(:func:`~evacgym.sfm.batch.simulate_many`) on one thread, and (3) as one batch on ``--threads``
threads. It checks that the three give the same flows bit for bit.
* **door**: ``DoorControl-v1`` with ``--envs`` envs, ``SyncVectorEnv`` against the native vector env
  on 1 and ``--threads`` threads (env-steps per second, same seeded actions; the native env runs
  whole env steps, leaf moves and observation included, on its threads).
* **design**: ``VestibuleDesign-v0`` at its defaults, one env (runs one after another) against the
  native vector env (``--envs`` envs, ``--threads`` threads), on the same designs and seeds.

Wall times, rates and speed-ups are printed with the machine's load average (it may be shared)
and written to ``--out``.

The module is split as every study is: :class:`Config` (the options, checked; defaults = the CLI's),
:func:`run_study` (the benchmarks, nothing written) returning a :class:`Result`, :func:`write` (the
JSON) and the CLI glue :func:`add_arguments` / :func:`run` (``run`` is :mod:`evacgym.cli`'s entry
point, so the study function is ``run_study``).
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from ..._checks import choice, integer, real
from ..._cliargs import int_arg, real_arg
from ..._fileio import atomic_write_json, check_writable
from ...sfm.paper_families import ONE_DOOR

#: What ``--what`` may ask for.
WHAT = ("all", "runs", "door", "design")


#: An argparse ``type``: an integer >= 1 (:func:`evacgym._cliargs.int_arg`).
_positive_int = int_arg(1)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--runs", type=_positive_int, default=64, help="evacuations (default 64)")
    p.add_argument("--n", type=_positive_int, default=200, help="agents per evacuation (default 200)")
    p.add_argument("--layout", default=Config.layout,
                   help="scene of the evacuations: a registered family by name (its schema defaults) or a scene "
                        "spec FAMILY[:VALUE...][:NAME=VALUE...], e.g. obstacle:radius=0.3 (default one-door; "
                        "--d/--w apply to the parameters d, w a family has and the spec does not give)")
    p.add_argument("--d", type=real_arg(0, 100, low_open=True), default=4.0, help="vestibule width [agent diameters]")
    p.add_argument("--w", type=real_arg(0, 100, low_open=True), default=6.0,
                   help="vestibule door width [agent diameters]")
    p.add_argument("--vd", type=real_arg(0, 20, low_open=True, unit="m/s"), default=6.0, help="desired speed [m/s]")
    p.add_argument("--threads", type=_positive_int, default=2, help="threads of the parallel batch (default 2)")
    p.add_argument("--envs", type=_positive_int, default=8, help="envs of the vector-env benchmarks (default 8)")
    p.add_argument("--env-steps", type=_positive_int, default=20,
                   help="vector steps timed per DoorControl benchmark (default 20)")
    p.add_argument("--design-steps", type=_positive_int, default=16,
                   help="env-steps timed per VestibuleDesign benchmark (default 16, rounded up to whole vector steps)")
    p.add_argument("--repeat", type=_positive_int, default=1,
                   help="rounds of the DoorControl benchmark, back to back; each variant's fastest counts (default 1)")
    p.add_argument("--what", choices=WHAT, default="all",
                   help="which benchmarks: evacuations, DoorControl vector envs, VestibuleDesign (default all)")
    p.add_argument("--out", default="results/batch_bench.json", help="JSON output (written atomically)")


def bench(runs: int, n: int, layout: str, d: float | None, w: float | None, vd: float, threads: int,
          design: dict[str, float] | None = None) -> dict:
    """Wall times of the three ways (see the module docstring) and their ratios; ``design``: the
    family's parameters other than ``d``, ``w`` (its defaults for those not given)."""
    from ...sfm import Scenario, simulate
    from ...sfm.batch import simulate_many

    design = dict(design or {})
    scene = Scenario(layout=layout, d=d, w=w, v_d=vd, n_agents=n, design=design)
    seeds = list(range(runs))
    # compile / load every kernel first
    simulate_many([Scenario(layout=layout, d=d, w=w, v_d=vd, n_agents=20, design=design)] * 2, [0, 1], threads=2,
                  time_limit=1.0)
    load = os.getloadavg()[0]
    t = time.perf_counter()
    seq = [simulate(scene, seed=s) for s in seeds]
    t_seq = time.perf_counter() - t
    t = time.perf_counter()
    one = simulate_many([scene] * runs, seeds, threads=1)
    t_one = time.perf_counter() - t
    t = time.perf_counter()
    par = simulate_many([scene] * runs, seeds, threads=threads)
    t_par = time.perf_counter() - t
    same = all(a.flow == b.flow == c.flow and a.steps == b.steps == c.steps for a, b, c in zip(seq, one, par))
    return {"runs": runs, "n_agents": n, "layout": layout, "d": d, "w": w, **({"design": design} if design else {}),
            "v_d": vd, "threads": threads,
            "load_average_before": load, "load_average_after": os.getloadavg()[0], "cpus": os.cpu_count(),
            "sequential_1_thread_s": t_seq, "batch_1_thread_s": t_one, f"batch_{threads}_threads_s": t_par,
            "speedup_batch_1_thread": t_seq / t_one, f"speedup_batch_{threads}_threads": t_seq / t_par,
            "runs_per_s_sequential": runs / t_seq, f"runs_per_s_batch_{threads}_threads": runs / t_par,
            "identical_results": same, "mean_flow": sum(r.flow or 0.0 for r in seq) / runs}


def _timed_steps(venv, steps: int, seed: int = 0) -> float:
    """Seconds of ``steps`` vector steps with seeded random actions (after a reset and one step)."""
    import numpy as np

    rng = np.random.default_rng(seed)
    space = venv.action_space
    venv.reset(seed=seed)
    venv.step(rng.uniform(-1, 1, space.shape).astype(space.dtype))  # compile / warm
    t = time.perf_counter()
    for _ in range(steps):
        venv.step(rng.uniform(-1, 1, space.shape).astype(space.dtype))
    return time.perf_counter() - t


def bench_door(envs: int, steps: int, n: int, threads: int, repeat: int = 1) -> dict:
    """DoorControl-v1 with ``envs`` envs: SyncVectorEnv vs the native vector env on 1 and ``threads``
    threads, env-steps per second, same actions. ``repeat`` rounds of the three, back to back; each
    variant's time is its fastest round (``*_rounds_s`` keeps them all: a shared machine's other
    work only ever slows a round down)."""
    import gymnasium as gym

    import evacgym  # noqa: F401

    kw = dict(n_agents=n)
    out: dict = {"envs": envs, "vector_steps": steps, "n_agents": n, "repeat": repeat,
                 "load_average_before": os.getloadavg()[0]}
    rounds: dict[str, list[float]] = {"sync_s": [], "native_1_thread_s": [], f"native_{threads}_thread_s": []}
    sync = gym.make_vec("evacgym/DoorControl-v1", num_envs=envs, vectorization_mode="sync", **kw)
    natives = {th: gym.make_vec("evacgym/DoorControl-v1", num_envs=envs, vectorization_mode="vector_entry_point",
                                threads=th, **kw) for th in dict.fromkeys((1, threads))}
    for _ in range(repeat):
        rounds["sync_s"].append(_timed_steps(sync, steps))
        for th, nat in natives.items():
            rounds[f"native_{th}_thread_s"].append(_timed_steps(nat, steps))
    sync.close()
    for nat in natives.values():
        nat.close()
    for key, times in rounds.items():
        out[key] = min(times)
        out[key.replace("_s", "_rounds_s")] = times
    for key in list(rounds):
        out[key.replace("_s", "_env_steps_per_s")] = envs * steps / out[key]
    out["native_1_thread_vs_sync"] = out["sync_s"] / out["native_1_thread_s"]
    out[f"native_{threads}_threads_vs_sync"] = out["sync_s"] / out[f"native_{threads}_thread_s"]
    out[f"native_{threads}_vs_1_thread"] = out["native_1_thread_s"] / out[f"native_{threads}_thread_s"]
    out["load_average_after"] = os.getloadavg()[0]
    return out


def bench_design(steps: int, n: int, threads: int, envs: int = 2) -> dict:
    """VestibuleDesign-v0 at its defaults (k = 1, N = 200): env-steps per second of one env whose
    evacuations run one after another (the engine before batching) against the native vector env
    with ``envs`` envs on ``threads`` threads, on the same designs and seeds; the no-vestibule
    references are cached first."""
    import gymnasium as gym

    import evacgym  # noqa: F401
    from ...envs import design as _design

    kw = dict(n_agents=n)
    out = {"design_steps": steps, "n_agents": n, "envs": envs, "load_average_before": os.getloadavg()[0]}
    single = gym.make("evacgym/VestibuleDesign-v0", threads=1, **kw)
    vec = gym.make_vec("evacgym/VestibuleDesign-v0", num_envs=envs, vectorization_mode="vector_entry_point",
                       threads=threads, **kw)
    # cache the references of the seed pool, so both time only design runs
    _design.reference_cache_clear()
    warm = gym.make_vec("evacgym/VestibuleDesign-v0", num_envs=1, vectorization_mode="vector_entry_point",
                        threads=threads, **kw)
    for s in range(warm.unwrapped.envs[0].seed_pool or 30):
        warm.unwrapped.envs[0]._reference_run(6.0, n, s)
    warm.close()
    import numpy as np

    rng = np.random.default_rng(0)
    n_steps = -(-steps // envs) * envs  # whole vector steps
    actions = rng.uniform(-1, 1, (n_steps, 2)).astype(np.float32)  # the same designs and seeds for both
    t = time.perf_counter()
    for i in range(n_steps):
        single.reset(seed=i)
        single.step(actions[i])
    out["one_env_sequential_s"] = time.perf_counter() - t
    t = time.perf_counter()
    done = 0
    for j in range(0, n_steps, envs):
        vec.reset(seed=list(range(j, j + envs)))
        vec.step(actions[j:j + envs])
        done += envs
    out["native_vector_s"] = time.perf_counter() - t
    out["native_env_steps"] = done
    out["one_env_sequential_env_steps_per_s"] = n_steps / out["one_env_sequential_s"]
    out["native_vector_env_steps_per_s"] = done / out["native_vector_s"]
    out["speedup"] = out["native_vector_env_steps_per_s"] / out["one_env_sequential_env_steps_per_s"]
    out["load_average_after"] = os.getloadavg()[0]
    single.close()
    vec.close()
    return out


@dataclass(frozen=True)
class Config:
    """One ``evacgym batch-bench`` invocation (defaults = the CLI's): ``runs`` evacuations of ``n``
    agents in ``layout`` (a family's name or a scene spec, :mod:`evacgym.runs.scenes`; ``d``, ``w``
    in agent diameters for the families with those parameters where the spec does not give them) at
    ``vd`` [m/s]; ``threads`` of the parallel batch; ``envs``, ``env_steps`` and ``design_steps``
    of the vector-env benchmarks; ``repeat`` rounds of the DoorControl one; ``what`` to run; the JSON
    ``out``."""

    runs: int = 64
    n: int = 200
    layout: str = ONE_DOOR.name
    d: float = 4.0
    w: float = 6.0
    vd: float = 6.0
    threads: int = 2
    envs: int = 8
    env_steps: int = 20
    design_steps: int = 16
    repeat: int = 1
    what: str = "all"
    out: Path = Path("results/batch_bench.json")

    def __post_init__(self) -> None:
        from ...sfm import make_layout

        for flag, name in (("--runs", "runs"), ("--n", "n"), ("--threads", "threads"), ("--envs", "envs"),
                           ("--env-steps", "env_steps"), ("--design-steps", "design_steps"),
                           ("--repeat", "repeat")):
            integer(flag, getattr(self, name), 1)
        self.scene  # noqa: B018  (ValueError naming --layout for an unknown family or a bad value)
        real("--d", self.d, 0.0, 100.0, low_open=True)
        real("--w", self.w, 0.0, 100.0, low_open=True)
        real("--vd", self.vd, 0.0, 20.0, low_open=True, unit="m/s")
        choice("--what", self.what, WHAT)
        fam, values = self.scene
        try:
            make_layout(fam, **values)  # d and w against the layout's own limits
        except ValueError as exc:
            raise ValueError(f"--d/--w: {exc}" if not set(values) - {"d", "w"} else f"--layout/--d/--w: {exc}") from None
        if str(self.out) == "":
            raise ValueError("--out must name a file, got ''")
        object.__setattr__(self, "out", Path(self.out))

    @property
    def scene(self) -> tuple[str, dict[str, float]]:
        """``(family, values)`` of the evacuations: the spec's values, then ``--d``/``--w`` for the
        parameters ``d``, ``w`` the family has and the spec leaves out (other parameters: the
        family's defaults). ``ValueError`` naming ``--layout`` for a bad spec."""
        from ...runs.scenes import parse_scene_spec
        from ...sfm.families import get_family

        try:
            fam, given = parse_scene_spec(str(self.layout))
        except ValueError as exc:
            raise ValueError(f"--layout: {exc}") from None
        names = get_family(fam).param_names
        flags = {k: float(v) for k, v in (("d", self.d), ("w", self.w)) if k in names and k not in given}
        return fam, {n: ({**given, **flags})[n] for n in names if n in given or n in flags}

    @property
    def scene_d(self) -> float | None:
        """The vestibule width the scene gets (``None`` for a family without ``d``)."""
        return self.scene[1].get("d")

    @property
    def scene_w(self) -> float | None:
        """The door width the scene gets (``None`` for a family without ``w``)."""
        return self.scene[1].get("w")

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> "Config":
        """The config of parsed ``evacgym batch-bench`` arguments; one-line ``ValueError`` naming the flag."""
        return cls(runs=args.runs, n=args.n, layout=args.layout, d=args.d, w=args.w, vd=args.vd, threads=args.threads,
                   envs=args.envs, env_steps=args.env_steps, design_steps=args.design_steps, repeat=args.repeat,
                   what=args.what,
                   out=Path(args.out))


@dataclass
class Result:
    """The benchmarks' JSON content (``door_control``, ``vestibule_design``, ``evacuations`` as
    asked) and whether the batch reproduced the one-after-another flows bit for bit (``ok``; true
    when the evacuations were not run)."""

    data: dict = field(default_factory=dict)
    ok: bool = True


def run_study(config: Config, executor: Any = None, *, log: Callable[[str], None] | None = print) -> Result:
    """Run the benchmarks ``config.what`` asks, in this process (``executor`` is not used: the point
    is to time this process's batches), and return the :class:`Result`; writes nothing. ``log(line)``
    gets the summaries (default: printed; ``None``: silent)."""
    log = log or (lambda line: None)
    t = config.threads
    result: dict = {}
    if config.what in ("all", "door"):
        r = bench_door(config.envs, config.env_steps, config.n, t, repeat=config.repeat)
        result["door_control"] = r
        log(f"DoorControl-v1, {r['envs']} envs, N = {r['n_agents']}, {r['vector_steps']} vector steps, best of "
            f"{r['repeat']}; load "
            f"{r['load_average_before']:.2f} -> {r['load_average_after']:.2f}")
        log(f"  SyncVectorEnv                 {r['sync_env_steps_per_s']:8.2f} env-steps/s")
        log(f"  native, 1 thread              {r['native_1_thread_env_steps_per_s']:8.2f} env-steps/s  "
            f"x{r['native_1_thread_vs_sync']:.2f} vs sync")
        log(f"  native, {t} threads{' ' * max(0, 13 - len(str(t)))}{r[f'native_{t}_thread_env_steps_per_s']:8.2f} "
            f"env-steps/s  x{r[f'native_{t}_vs_1_thread']:.2f} vs 1 thread, "
            f"x{r[f'native_{t}_threads_vs_sync']:.2f} vs sync")
    if config.what in ("all", "design"):
        r = bench_design(config.design_steps, config.n, t, envs=config.envs)
        result["vestibule_design"] = r
        log(f"VestibuleDesign-v0 defaults, N = {r['n_agents']}; load {r['load_average_before']:.2f} -> "
            f"{r['load_average_after']:.2f}")
        log(f"  one env, runs one after another {r['one_env_sequential_env_steps_per_s']:8.3f} env-steps/s")
        log(f"  native vector env, {r['envs']} envs, {t} threads {r['native_vector_env_steps_per_s']:8.3f} env-steps/s  "
            f"x{r['speedup']:.2f}")
    if config.what not in ("all", "runs"):
        return Result(result)
    from ...runs.scenes import format_scene_spec, split_design

    fam, values = config.scene
    d, w, design = split_design(values)
    r = bench(config.runs, config.n, fam, d, w, config.vd, config.threads, design=dict(design))
    result["evacuations"] = r
    log(f"evacgym batch-bench: {r['runs']} evacuations, N = {r['n_agents']}, {format_scene_spec(fam, values)}"
        f", v_d = {r['v_d']:g}; load average "
        f"{r['load_average_before']:.2f} -> {r['load_average_after']:.2f} on {r['cpus']} CPUs")
    rows = [("one after another, 1 thread", r["sequential_1_thread_s"], 1.0),
            ("one batch, 1 thread", r["batch_1_thread_s"], r["speedup_batch_1_thread"]),
            (f"one batch, {t} threads", r[f"batch_{t}_threads_s"], r[f"speedup_batch_{t}_threads"])]
    for label, wall, ratio in rows:
        log(f"  {label:<30}{wall:8.2f} s  {r['runs'] / wall:6.2f} runs/s  x{ratio:.2f}")
    log(f"  identical results: {r['identical_results']}   mean J = {r['mean_flow']:.3f} p/s")
    return Result(result, ok=bool(r["identical_results"]))


def write(result: Result, out: str | Path) -> Path:
    """Write ``result``'s JSON to ``out`` atomically; returns the path."""
    return atomic_write_json(out, result.data)


def run(args: argparse.Namespace) -> int:
    config = Config.from_args(args)
    check_writable(config.out, "--out")  # before the benchmarks, not after
    result = run_study(config)
    write(result, config.out)
    print(f"wrote {args.out}")
    return 0 if result.ok else 1
