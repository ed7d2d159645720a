"""``evacgym bench``: time to solution, then engine throughput (ns per agent-step) per phase.

The headline (``--no-time-to-solution`` skips it) is the wall time of one whole evacuation: the
paper's N = 200 scene (1-door vestibule d = 4, w = 6, v_d = 6), run to 90 % with the paper's
measurements (inner density, overlap, blocking clusters), at the engine default
(``evacgym.sfm.DEFAULT_INTEGRATOR`` / ``DEFAULT_DT``) and at the paper's setting (velocity Verlet,
``dt = 1e-4``), in the same process, with their ratio.

Sizes ``N`` run in the paper's 1-door vestibule (d = 4, w = 6) scaled to the paper's density
(0.5 agents/m², :mod:`evacgym.sfm.scaled_layouts`); ``N = 200`` is the paper's scene itself. Each
size is first brought to a crowded state (``--warmup`` simulated seconds with the fast split
integrator), then ``--steps`` steps are timed ``--repeat`` times with the benchmarked setting
(minimum reported: the machine is shared). Phases (neighbour list, agent–agent forces, walls +
routing + desire, integration and bookkeeping) are timed separately on the same state inside
numba. ``--skips`` times the "skip what a scene does not need" items on full N = 200
evacuations; ``--peers`` times JuPedSim's SocialForceModel and PySocialForce when installed;
``--pair-options`` times the pair-speed settings of issue 23 back to back (:data:`PAIR_OPTIONS`).

The module is split as every study is: :class:`Config` (the options, checked; defaults = the CLI's;
the timing helpers read their settings from it by attribute, as from the parsed arguments),
:func:`run_study` (the timings; nothing written but the checkpoints handed to its callback)
returning a :class:`Result`, :func:`write` (the JSON) and the CLI glue :func:`add_arguments` /
:func:`run` (``run`` is :mod:`evacgym.cli`'s entry point, so the study function is ``run_study``).
"""

from __future__ import annotations

import argparse
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..._checks import integer, real
from ...sfm.numerics import ENGINE_0_2_NUMERICS
from .argtypes import bounded_float, bounded_int, bounded_ints


def _families() -> tuple[str, str]:
    """The registry names of the bare room and the 1-door vestibule (the engine loads on import)."""
    from ...sfm.paper_families import BARE_ROOM, ONE_DOOR

    return BARE_ROOM.name, ONE_DOOR.name


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--sizes", type=bounded_ints(2, 200000), default=[200, 1000, 5000, 20000],
                   help="numbers of agents, each in [2, 200000]")
    p.add_argument("--threads", type=bounded_ints(1, 1024), default=None, help="thread counts (default: 1 and all)")
    p.add_argument("--integrator", default="velocity_verlet", help="integrator benchmarked (default: the paper's)")
    p.add_argument("--dt", type=bounded_float(0.0, 0.05, lo_open=True), default=1e-4,
                   help="time step [s], in (0, 0.05] (default 1e-4)")
    p.add_argument("--cutoff", type=bounded_float(0.0, 20.0), default=None,
                   help="social cutoff [m] (default: SFMParams)")
    p.add_argument("--skin", type=bounded_float(0.0, 2.0), default=None, help="Verlet skin [m] (default: the engine's)")
    p.add_argument("--vd", type=bounded_float(0.0, 20.0, lo_open=True), default=6.0, help="desired speed [m/s]")
    p.add_argument("--kappa-t", type=bounded_float(0.0, 1e9), default=None,
                   help="agent friction [kg/(m s)] (default: the paper's)")
    p.add_argument("--steps", type=bounded_int(1, 10**9), default=None,
                   help="timed steps per repeat (default: ~2e6/N, at most 0.5 s of simulated time)")
    p.add_argument("--repeat", type=bounded_int(1, 1000), default=3, help="timed repeats, the minimum is reported")
    p.add_argument("--warmup", type=bounded_float(0.0, 1e3), default=4.0, help="simulated seconds before timing")
    p.add_argument("--skips", action="store_true", help="time the skip items on N = 200 evacuations")
    p.add_argument("--skip-dt", type=bounded_float(0.0, 0.05, lo_open=True), default=None,
                   help="step of the skip runs [s] (default --dt)")
    p.add_argument("--no-time-to-solution", dest="time_to_solution", action="store_false",
                   help="skip the headline (one whole evacuation at the default and at the paper's setting)")
    p.add_argument("--tts-n", type=bounded_int(2, 100000), default=200,
                   help="agents of the time-to-solution run (default 200, the paper's)")
    p.add_argument("--tts-seed", type=bounded_int(0, 2**31 - 1), default=0,
                   help="first seed of the time-to-solution runs")
    p.add_argument("--tts-seeds", type=bounded_int(1, 1000), default=1,
                   help="seeds of the time-to-solution runs (default 1); each setting's time is its mean over them")
    p.add_argument("--peers", action="store_true", help="also time JuPedSim and PySocialForce if installed")
    p.add_argument("--pair-options", action="store_true",
                   help="time the pair-speed options (issue 23: social_exp, far_list, social cutoff) back to back at "
                        "--sizes and on N = 200 evacuations")
    p.add_argument("--out", default="results/bench.json")


def _layout(n: int):
    from ...sfm import make_layout
    from ...sfm.scaled_layouts import scaled_one_door

    return make_layout(_families()[1], 4, 6) if n == 200 else scaled_one_door(n)


def _params(args, **over):
    from ...sfm import SFMParams

    kw = {}
    if args.cutoff is not None:
        kw["social_cutoff"] = args.cutoff
    if args.kappa_t is not None:
        kw["kappa_t"] = args.kappa_t
    kw.update(over)
    return SFMParams.paper(v_d=args.vd, **kw)


def warm_state(layout, params, n: int, warmup: float, seed: int = 0):
    """State after ``warmup`` s with the split integrator at dt = 2e-3 (a crowded start)."""
    import warnings

    from ...sfm import Simulation
    from ...sfm.validation import AccuracyWarning

    with warnings.catch_warnings():  # a warm-up only: its accuracy does not matter
        warnings.simplefilter("ignore", AccuracyWarning)
        sim = Simulation(layout, params, seed=seed, n_agents=n, dt=2e-3, integrator="split")
    if warmup > 0:
        sim.step(int(round(warmup / 2e-3)))
    a = sim.active()
    keep = a["stage"] < sim.n_stages
    return (np.column_stack([a["x"][keep], a["y"][keep]]), np.column_stack([a["vx"][keep], a["vy"][keep]]),
            a["stage"][keep])


def make_sim(layout, params, state, **kw):
    from ...sfm import Simulation

    pos, vel, stage = state
    return Simulation(layout, params, positions=pos, velocities=vel, stages=stage, **kw)


def time_steps(sim, steps: int, repeat: int) -> tuple[float, dict]:
    """Minimum ns per agent-step over ``repeat`` windows of ``steps`` steps (state advances)."""
    best = math.inf
    info = {}
    sim.step(min(steps, 20))  # compile / touch
    for _ in range(repeat):
        a0, r0, s0 = sim.agent_steps, sim.stats()["rebuilds"], sim.steps
        t = time.perf_counter()
        sim.step(steps)
        dt = time.perf_counter() - t
        work = sim.agent_steps - a0
        if work > 0 and 1e9 * dt / work < best:
            best = 1e9 * dt / work
            info = {"rebuild_every_steps": (sim.steps - s0) / max(1, sim.stats()["rebuilds"] - r0),
                    "n_active": sim.n_active}
    return best, info


def bench_size(args, n: int, threads: int, state=None) -> dict:
    from ...sfm.perf import phase_times

    layout = _layout(n)
    params = _params(args)
    if state is None:
        state = warm_state(layout, params, n, args.warmup)
    kw = dict(dt=args.dt, integrator=args.integrator, parallel=threads > 1, threads=threads if threads > 1 else None)
    if args.skin is not None:
        kw["skin"] = args.skin
    sim = make_sim(layout, params, state, **kw)
    # ~2e6 agent-steps per window, but at most 0.5 s of simulated time (the crowd must stay)
    steps = args.steps or max(20, min(int(2e6 / max(len(state[0]), 1)), int(0.5 / args.dt)))
    ns, info = time_steps(sim, steps, args.repeat)
    ph = phase_times(sim, budget_s=0.15)
    na = max(sim.n_active, 1)
    every = max(info.get("rebuild_every_steps", 1.0), 1.0)
    phases = {"neighbour_list": 1e9 * ph["rebuild"] / na / every, "agent_forces": 1e9 * ph["pairs"] / na,
              "walls_routing_desire": 1e9 * ph["agents"] / na, "dissipative_step": 1e9 * ph["dissipate"] / na}
    if "far" in ph:  # multiple time stepping (the split default since engine 0.3.0): the far pass per step
        phases["far_social"] = 1e9 * ph["far"] / na
    phases["integration_other"] = max(0.0, ns - sum(phases.values()))
    st = sim.stats()
    return {"n": n, "n_active": sim.n_active, "threads": threads, "ns_per_agent_step": ns, "phases_ns": phases,
            "rebuild_every_steps": every, "pairs_per_agent": st["pairs"] / na,
            "contacts_per_agent": st["contacts"] / na if sim.integrator == "split" else None,
            "memory_bytes_per_agent": sim.memory_bytes / n, "integrator": sim.integrator, "dt": sim.dt,
            "far_every": sim.far_every,
            "cutoff": sim.params.social_cutoff, "skin": sim.skin, "reorder": sim.reorder, "steps": steps}


# ------------------------------------------------------------------------------ time to solution
#: The settings of the time-to-solution headline: name -> Numerics fields. ``engine_0_2`` is engine
#: 0.2.x's default (before the split integrator's far social forces every 4 steps).
TTS_SETTINGS: dict[str, dict] = {
    "default": {},
    "engine_0_2": ENGINE_0_2_NUMERICS,
    "paper": {"integrator": "velocity_verlet", "dt": 1e-4},
}


def time_to_solution(n: int = 200, seed: int = 0, vd: float = 6.0, seeds: int = 1) -> dict:
    """Wall time [s] of one evacuation of the paper's 1-door scene (d = 4, w = 6) to 90 % with the
    paper's measurements, at each of :data:`TTS_SETTINGS` (the engine default, engine 0.2's default,
    the paper's setting: VV, dt = 1e-4), on ``seeds`` seeds from ``seed``, the settings interleaved
    seed by seed in this process (each kernel loaded first by a 0.5 s run, so none pays the JIT load).
    A setting's ``wall_s`` is its mean over the seeds (the runs differ: a different trajectory, not
    only a faster one); ``speedup`` = paper / default, ``speedup_vs_engine_0_2`` = engine_0_2 / default."""
    import warnings

    from ...sfm import MEASUREMENTS, Numerics, Scenario, simulate
    from ...sfm.validation import AccuracyWarning

    one = _families()[1]
    scene = Scenario(layout=one, d=4.0, w=6.0, v_d=vd, n_agents=n)
    seed_list = list(range(seed, seed + seeds))
    out: dict = {"scene": f"{one} d=4 w=6", "n": n, "v_d": vd, "seed": seed, "seeds": seed_list,
                 "measure": list(MEASUREMENTS), "load_avg": os.getloadavg()}
    runs: dict[str, list] = {name: [] for name in TTS_SETTINGS}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", AccuracyWarning)
        for kw in TTS_SETTINGS.values():  # load the compiled kernels
            simulate(scene, seed=seed, numerics=Numerics(**kw), time_limit=0.5)
        for s in seed_list:
            for name, kw in TTS_SETTINGS.items():
                t = time.perf_counter()
                r = simulate(scene, seed=s, numerics=Numerics(**kw), measure=MEASUREMENTS)
                runs[name].append((time.perf_counter() - t, r))
    for name, kw in TTS_SETTINGS.items():
        num = Numerics(**kw)
        walls = [w for w, _ in runs[name]]
        res = [r for _, r in runs[name]]
        steps = sum(r.agent_steps for r in res)
        out[name] = {"integrator": num.integrator, "dt": num.dt, "far_every": num.mts,
                     "wall_s": float(np.mean(walls)), "wall_s_per_seed": walls,
                     "loop_wall_s": float(np.mean([r.wall_time_s for r in res])),
                     "agent_steps": int(round(steps / len(res))),
                     "ns_per_agent_step": 1e9 * sum(r.wall_time_s for r in res) / max(steps, 1),
                     "finished": all(r.finished for r in res),
                     "flow": float(np.mean([r.flow for r in res])) if all(r.flow is not None for r in res) else None,
                     "flow_per_seed": [r.flow for r in res], "validated": all(r.validated for r in res),
                     "max_step_m": max(r.max_step_m for r in res)}
    d = out["default"]["wall_s"]
    out["speedup"] = out["paper"]["wall_s"] / d if d else math.nan
    out["speedup_vs_engine_0_2"] = out["engine_0_2"]["wall_s"] / d if d else math.nan
    out["load_avg_end"] = os.getloadavg()
    return out


# ------------------------------------------------------------------------------ skip items
def _evac(args, dt, **kw):
    from ...sfm import Scenario, simulate

    integrator = kw.pop("integrator", args.integrator)
    measure = kw.pop("measure", ())
    params = kw.pop("params", _params(args))
    layout = kw.pop("layout", _families()[1])
    best = math.inf
    res = None
    for _ in range(max(1, args.repeat)):
        r = simulate(Scenario(layout=layout, n_agents=200, v_d=args.vd), seed=0, params=params, dt=dt,
                     integrator=integrator, measure=measure, **kw)
        if r.wall_time_s < best:
            best, res = r.wall_time_s, r
    return {"wall_s": best, "agent_steps": res.agent_steps, "ns_per_agent_step": 1e9 * best / max(res.agent_steps, 1),
            "flow": res.flow, "finished": res.finished}


def bench_skips(args) -> list[dict]:
    from ...sfm import Simulation, SFMParams, make_layout

    dt = args.skip_dt or args.dt
    rows = []

    def add(name, base, alt, what):
        rows.append({"item": name, "with": base, "without": alt, "what": what,
                     "speedup": alt["wall_s"] / base["wall_s"] if base["wall_s"] else math.nan})

    base = _evac(args, dt)
    add("evacuated agents compacted out", base, _evac(args, dt, removal_distance=999.0),
        "removal after 2R+cutoff vs never removed (time to 90 %)")
    add("measurements only when asked", base,
        _evac(args, dt, measure=("density", "overlap", "blocking"), record=True), "metrics off vs all + record")
    add("early stop at 90 %", base, _evac(args, dt, evac_fraction=1.0), "stop at 90 % vs 100 %")
    cut_far = _params(args, social_cutoff=1.0)
    cut_near = _params(args, social_cutoff=0.5)
    add("social cutoff 0.5 m (vs 1 m)", _evac(args, dt, params=cut_near), _evac(args, dt, params=cut_far),
        "surface-gap cutoff 0.5 m vs 1 m")
    # neighbour list vs rebuilding every step; walls by cell vs all walls: on a crowded state
    none, one = _families()
    layout = make_layout(one, 4, 6)
    state = warm_state(layout, _params(args), 200, args.warmup)
    steps = args.steps or max(20, int(0.5 / args.dt))
    for label, kw_a, kw_b, hook, what in (
        ("neighbour list rebuilt only when moved > skin/2", {}, {"skin": 0.0}, None, "skin 0.2 m vs rebuild every step"),
        ("walls looked up by cell", {}, {"wall_lookup": "all"}, None, "wall grid vs every wall for every agent"),
    ):
        sa = make_sim(layout, _params(args), state, dt=args.dt, integrator=args.integrator, **kw_a)
        sb = make_sim(layout, _params(args), state, dt=args.dt, integrator=args.integrator, **kw_b)
        if hook:
            hook(sb)
        na, _ = time_steps(sa, steps, args.repeat)
        nb_, _ = time_steps(sb, steps, args.repeat)
        add(label, {"wall_s": na * 1e-9, "ns_per_agent_step": na}, {"wall_s": nb_ * 1e-9, "ns_per_agent_step": nb_}, what)
    # a scene without vestibule walls pays nothing for them: wall phase per layout
    from ...sfm.perf import phase_times

    per = {}
    for lay in (none, one):
        L = make_layout(lay)
        st = warm_state(L, _params(args), 200, args.warmup)
        s = make_sim(L, _params(args), st, dt=args.dt, integrator=args.integrator)
        per[lay] = 1e9 * phase_times(s, 0.1)["agents"] / max(s.n_active, 1)
    rows.append({"item": "no vestibule: no vestibule walls", "what": "walls+routing+desire phase [ns/agent-step]",
                 "with": {"ns_per_agent_step": per[none]}, "without": {"ns_per_agent_step": per[one]},
                 "speedup": per[one] / per[none] if per[none] else math.nan})
    return rows


# ------------------------------------------------------------------------------ pair options
#: The pair-speed settings ``--pair-options`` times (issue 23): label, ``Numerics`` fields, social
#: cutoff [m] (``None``: the paper's 1 m; a parameter of the force law, not a numerical choice).
PAIR_OPTIONS: tuple[tuple[str, dict, float | None], ...] = (
    ("engine 0.2 default", ENGINE_0_2_NUMERICS, None),  # the baseline of every ratio (first), as in the stored runs
    ("social_exp=inline", {**ENGINE_0_2_NUMERICS, "social_exp": "inline"}, None),
    ("social_exp=table", {**ENGINE_0_2_NUMERICS, "social_exp": "table"}, None),
    ("far_every=4", {**ENGINE_0_2_NUMERICS, "far_every": 4}, None),
    ("far_every=4 far_list", {**ENGINE_0_2_NUMERICS, "far_every": 4, "far_list": True}, None),
    ("far_every=4 far_list inline (default)", {}, None),  # the default since engine 0.3.0
    ("cutoff 0.6 m", ENGINE_0_2_NUMERICS, 0.6),
    ("cutoff 0.6 m inline", {**ENGINE_0_2_NUMERICS, "social_exp": "inline"}, 0.6),
    ("cutoff 0.6 m far_every=4 far_list inline", {}, 0.6),
)


def _option_params(args, cutoff: float | None):
    return _params(args, **({"social_cutoff": cutoff} if cutoff is not None else {}))


def bench_pair_options(args) -> dict:
    """Each :data:`PAIR_OPTIONS` setting, back to back in this process: ns per agent-step on the
    crowded state of each ``args.sizes`` (a fresh simulation from the same state per round, the
    settings interleaved round by round; minimum over the rounds, in this thread's CPU time and in
    wall time) and the wall / CPU time of one evacuation of the paper's 1-door scene (d = 4, w = 6,
    ``tts_n`` agents, seed ``tts_seed``, to 90 %, with the paper's measurements), with the load
    average before and after. Ratios are default / setting (> 1: faster)."""
    import warnings

    from ...sfm import MEASUREMENTS, Scenario, simulate
    from ...sfm.validation import AccuracyWarning

    out: dict = {"load_avg_start": os.getloadavg(), "integrator": args.integrator, "dt": args.dt, "sizes": [],
                 "options": [{"label": lab, "numerics": kw, "social_cutoff": cut} for lab, kw, cut in PAIR_OPTIONS]}
    rounds = max(3, 2 * args.repeat)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", AccuracyWarning)
        for n in args.sizes:
            layout = _layout(n)
            state = warm_state(layout, _params(args), n, args.warmup)
            steps = args.steps or max(10, min(400, int(4e5 / max(len(state[0]), 1))))

            def fresh(kw, cut):
                sim = make_sim(layout, _option_params(args, cut), state, dt=args.dt, integrator=args.integrator, **kw)
                sim.step(min(steps, 20))
                return sim

            cpu = {lab: math.inf for lab, _, _ in PAIR_OPTIONS}
            wall = dict(cpu)
            for _ in range(rounds):
                for lab, kw, cut in PAIR_OPTIONS:
                    sim = fresh(kw, cut)
                    a0 = sim.agent_steps
                    c, t = time.thread_time(), time.perf_counter()
                    sim.step(steps)
                    c, t = time.thread_time() - c, time.perf_counter() - t
                    work = max(sim.agent_steps - a0, 1)
                    cpu[lab] = min(cpu[lab], 1e9 * c / work)
                    wall[lab] = min(wall[lab], 1e9 * t / work)
            base = cpu[PAIR_OPTIONS[0][0]]
            out["sizes"].append({"n": n, "steps": steps, "rounds": rounds, "rows": [
                {"label": lab, "cpu_ns_per_agent_step": cpu[lab], "wall_ns_per_agent_step": wall[lab],
                 "ratio": base / cpu[lab]} for lab, _, _ in PAIR_OPTIONS]})
        one = _families()[1]
        scene = Scenario(layout=one, d=4.0, w=6.0, v_d=args.vd, n_agents=args.tts_n)
        evac = {}
        for lab, kw, cut in PAIR_OPTIONS:  # load the compiled kernels of each setting
            simulate(scene, seed=args.tts_seed, params=_option_params(args, cut), dt=args.dt,
                     integrator=args.integrator, time_limit=0.3, **kw)
        for _ in range(max(1, args.repeat)):
            for lab, kw, cut in PAIR_OPTIONS:
                c, t = time.thread_time(), time.perf_counter()
                r = simulate(scene, seed=args.tts_seed, params=_option_params(args, cut), dt=args.dt,
                             integrator=args.integrator, measure=MEASUREMENTS, **kw)
                c, t = time.thread_time() - c, time.perf_counter() - t
                e = evac.setdefault(lab, {"cpu_s": math.inf, "wall_s": math.inf})
                e.update(cpu_s=min(e["cpu_s"], c), wall_s=min(e["wall_s"], t), agent_steps=r.agent_steps,
                         flow=r.flow, finished=r.finished, validated=r.validated)
        base = evac[PAIR_OPTIONS[0][0]]["cpu_s"]
        out["evacuation"] = [{"label": lab, **evac[lab], "ratio": base / evac[lab]["cpu_s"]}
                             for lab, _, _ in PAIR_OPTIONS]
    out["load_avg_end"] = os.getloadavg()
    return out


# ------------------------------------------------------------------------------ peers
def _peer_state(n: int, seed: int = 0):
    from ...sfm import make_layout
    from ...sfm.initial import random_positions

    lay = make_layout(_families()[0])
    rng = np.random.default_rng(seed)
    return lay, random_positions(rng, n, lay.spawn, 0.23)


def bench_jupedsim(n: int, steps: int, dt: float, vd: float) -> dict:
    try:
        import jupedsim as jps
        import shapely
    except Exception as exc:  # not installed
        return {"engine": "jupedsim", "status": f"not installed ({type(exc).__name__})"}
    lay, pos = _peer_state(n)
    room = shapely.Polygon([(0, 0), (20, 0), (20, 9.08), (21, 9.08), (21, 10.92), (20, 10.92), (20, 20), (0, 20)])
    try:
        model = jps.SocialForceModel(body_force=3600.0, friction=0.0)
        sim = jps.Simulation(model=model, geometry=room, dt=dt)
        exit_id = sim.add_exit_stage(shapely.Polygon([(20.5, 9.08), (21, 9.08), (21, 10.92), (20.5, 10.92)]))
        journey = sim.add_journey(jps.JourneyDescription([exit_id]))
        for p in pos:
            sim.add_agent(jps.SocialForceModelAgentParameters(
                journey_id=journey, stage_id=exit_id, position=(float(p[0]), float(p[1])), orientation=(1.0, 0.0),
                desired_speed=vd, reaction_time=0.5, agent_scale=2000.0, obstacle_scale=2000.0, force_distance=0.08,
                radius=0.23, mass=80.0))
        sim.iterate(10)
        best = math.inf
        for _ in range(3):
            k0 = sim.agent_count()
            t = time.perf_counter()
            sim.iterate(steps)
            el = time.perf_counter() - t
            best = min(best, 1e9 * el / (steps * max(1, (k0 + sim.agent_count()) / 2)))
        return {"engine": "jupedsim", "version": jps.__version__, "status": "ok", "ns_per_agent_step": best,
                "kappa_t": 0.0, "dt": dt, "n": n}
    except Exception as exc:
        return {"engine": "jupedsim", "status": f"failed: {type(exc).__name__}: {exc}"[:300]}


def bench_pysocialforce(n: int, steps: int) -> dict:
    import logging

    level = logging.getLogger().level
    logging.disable(logging.INFO)  # its import logs matplotlib's set-up at DEBUG
    try:
        import pysocialforce as psf
    except Exception as exc:
        return {"engine": "pysocialforce", "status": f"not installed ({type(exc).__name__})"}
    finally:  # pysocialforce turns the root logger to DEBUG on import (numba then logs every compile)
        logging.disable(logging.NOTSET)
        logging.getLogger().setLevel(level)
        for h in list(logging.getLogger().handlers):
            h.setLevel(max(h.level, logging.WARNING))
    lay, pos = _peer_state(n)
    try:
        state = np.zeros((n, 6))
        state[:, :2] = pos
        state[:, 4] = 25.0
        state[:, 5] = 10.0
        obstacles = [(0, 0, 0, 20), (0, 20, 0, 0), (0, 20, 20, 20), (20, 20, 0, 9.08), (20, 20, 10.92, 20)]
        sim = psf.Simulator(state, groups=None, obstacles=obstacles)
        sim.step(1)
        best = math.inf
        for _ in range(2):
            t = time.perf_counter()
            sim.step(steps)
            best = min(best, 1e9 * (time.perf_counter() - t) / (steps * n))
        return {"engine": "pysocialforce", "status": "ok", "ns_per_agent_step": best, "n": n,
                "note": "its own (extended) social force model, default parameters"}
    except Exception as exc:
        return {"engine": "pysocialforce", "status": f"failed: {type(exc).__name__}: {exc}"[:300]}


def bench_ours_open(args, kappa_t: float, n: int = 200) -> float:
    """Ours in the peers' scene (bare room, all agents, no vestibule)."""
    from ...sfm import make_layout

    lay = make_layout(_families()[0])
    p = _params(args, kappa_t=kappa_t, kappa_w=kappa_t)
    sim = make_sim(lay, p, warm_state(lay, p, n, 0.0), dt=args.dt, integrator=args.integrator)
    ns, _ = time_steps(sim, 2000, args.repeat)
    return ns


# ------------------------------------------------------------------------------ driver
def _atomic_json(path: str, data) -> None:
    from ..._fileio import atomic_write_json

    atomic_write_json(path, data)


REFERENCE_POINTS = {"lammps": {200: 110.0, 20000: 155.0}, "jupedsim_evacuation": 5500.0,
                    "pysocialforce": 127000.0}


@dataclass(frozen=True)
class Config:
    """One ``evacgym bench`` invocation (defaults = the CLI's): agent counts ``sizes``, ``threads``
    (``None``: 1 and all), the benchmarked ``integrator`` and step ``dt`` [s], social ``cutoff`` [m],
    Verlet ``skin`` [m], ``vd`` [m/s], agent friction ``kappa_t`` [kg/(m s)] (``None``: the
    paper's / the engine's), timed ``steps`` per repeat (``None``: ~2e6/N), ``repeat`` windows,
    ``warmup`` [s] of simulated time, the skip items (``skips``, at ``skip_dt`` [s]), the headline
    (``time_to_solution`` with ``tts_n`` agents, ``tts_seeds`` seeds from ``tts_seed``), ``peers``, the pair-speed
    options (``pair_options``, :func:`bench_pair_options`) and the JSON ``out``."""

    sizes: tuple[int, ...] = (200, 1000, 5000, 20000)
    threads: tuple[int, ...] | None = None
    integrator: str = "velocity_verlet"
    dt: float = 1e-4
    cutoff: float | None = None
    skin: float | None = None
    vd: float = 6.0
    kappa_t: float | None = None
    steps: int | None = None
    repeat: int = 3
    warmup: float = 4.0
    skips: bool = False
    skip_dt: float | None = None
    time_to_solution: bool = True
    tts_n: int = 200
    tts_seed: int = 0
    tts_seeds: int = 1
    peers: bool = False
    pair_options: bool = False
    out: Path = Path("results/bench.json")

    def __post_init__(self) -> None:
        import numba

        from ..._cliargs import check_step
        from ...sfm.integrate import INTEGRATORS, integrator_code

        object.__setattr__(self, "sizes", tuple(self.sizes))
        if not self.sizes:
            raise ValueError("--sizes: no size given")
        for n in self.sizes:
            integer("--sizes", n, 2, 200000)
        try:
            integrator_code(self.integrator)
        except ValueError:
            raise ValueError(f"--integrator must be one of {INTEGRATORS}, got {self.integrator!r}") from None
        real("--dt", self.dt, 0.0, 0.05, low_open=True, unit="s")
        if self.cutoff is not None:
            real("--cutoff", self.cutoff, 0.0, 20.0, unit="m")
        if self.skin is not None:
            real("--skin", self.skin, 0.0, 2.0, unit="m")
        real("--vd", self.vd, 0.0, 20.0, low_open=True, unit="m/s")
        if self.kappa_t is not None:
            real("--kappa-t", self.kappa_t, 0.0, 1e9)
        if self.steps is not None:
            integer("--steps", self.steps, 1, 10**9)
        integer("--repeat", self.repeat, 1, 1000)
        real("--warmup", self.warmup, 0.0, 1e3, unit="s")
        if self.skip_dt is not None:
            real("--skip-dt", self.skip_dt, 0.0, 0.05, low_open=True, unit="s")
        if self.skips:  # the skip items run measured evacuations: their step must divide the sample interval
            check_step(self.skip_dt or self.dt, "--skip-dt" if self.skip_dt else "--dt (with --skips)")
        integer("--tts-n", self.tts_n, 2, 100000)
        integer("--tts-seed", self.tts_seed, 0, 2**31 - 1)
        integer("--tts-seeds", self.tts_seeds, 1, 1000)
        maxt = numba.config.NUMBA_NUM_THREADS
        if self.threads is not None:
            object.__setattr__(self, "threads", tuple(self.threads))
            if not self.threads:
                raise ValueError("--threads: no thread count given")
        for t in self.thread_counts:
            if not 1 <= t <= maxt:
                raise ValueError(f"--threads entries must be in [1, {maxt}], got {t}")
        if str(self.out) == "":
            raise ValueError("--out must name a file, got ''")
        object.__setattr__(self, "out", Path(self.out))

    @property
    def thread_counts(self) -> list[int]:
        """The thread counts timed: ``threads``, or 1 and all numba threads."""
        import numba

        return list(self.threads) if self.threads else sorted({1, numba.config.NUMBA_NUM_THREADS})

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> "Config":
        """The config of parsed ``evacgym bench`` arguments; one-line ``ValueError`` naming the flag."""
        return cls(sizes=tuple(args.sizes), threads=tuple(args.threads) if args.threads else None,
                   integrator=args.integrator, dt=args.dt, cutoff=args.cutoff, skin=args.skin, vd=args.vd,
                   kappa_t=args.kappa_t, steps=args.steps, repeat=args.repeat, warmup=args.warmup,
                   skips=bool(args.skips), skip_dt=args.skip_dt, time_to_solution=bool(args.time_to_solution),
                   tts_n=args.tts_n, tts_seed=args.tts_seed, tts_seeds=getattr(args, "tts_seeds", 1),
                   peers=bool(args.peers),
                   pair_options=bool(getattr(args, "pair_options", False)), out=Path(args.out))


@dataclass
class Result:
    """The benchmark's JSON content: machine, load, the headline (``time_to_solution``), the
    setting, one row per (size, threads) in ``sizes``, and ``skips`` / ``peers`` when asked."""

    data: dict = field(default_factory=dict)


def _print(line: str) -> None:
    print(line, flush=True)


def run_study(config: Config, executor: Any = None, *, checkpoint: Callable[[dict], None] | None = None,
              log: Callable[[str], None] | None = _print) -> Result:
    """Time what ``config`` asks in this process (``executor`` is not used: timings need the
    whole machine to one simulation at a time) and return the :class:`Result`. Nothing is written:
    ``checkpoint(data)`` is called after every part (the CLI writes it, so a stopped benchmark keeps
    what it measured); ``log(line)`` gets the tables (default: printed; ``None``: silent)."""
    log = log or (lambda line: None)
    checkpoint = checkpoint or (lambda data: None)
    threads = config.thread_counts
    out: dict = {"machine": os.uname().nodename, "cpus": os.cpu_count(), "load_avg_start": os.getloadavg()}
    if config.time_to_solution:
        tts = time_to_solution(config.tts_n, config.tts_seed, config.vd, config.tts_seeds)
        out["time_to_solution"] = tts
        log(f"time to solution: one N = {tts['n']} evacuation ({tts['scene']}, v_d = {config.vd:g}, to 90 %, with "
            f"the paper's measurements), mean of {len(tts['seeds'])} seed(s), load average {tts['load_avg'][0]:.2f}:")
        for name in TTS_SETTINGS:
            r = tts[name]
            log(f"  {name:<11}{r['integrator']} dt = {r['dt']:g} far_every {r['far_every']}: {r['wall_s']:.3f} s "
                f"({r['agent_steps'] / 1e6:.2f} M agent-steps, {r['ns_per_agent_step']:.0f} ns each, "
                f"J = {r['flow'] or float('nan'):.2f} p/s, validated {r['validated']})")
        log(f"  ratio paper / default: {tts['speedup']:.2f}x; engine 0.2 default / default: "
            f"{tts['speedup_vs_engine_0_2']:.2f}x; load average at the end {tts['load_avg_end'][0]:.2f}\n")
        checkpoint(out)
    from ...sfm.numerics import Numerics

    far_every = Numerics(integrator=config.integrator, dt=config.dt).mts
    out.update({"setting": {"integrator": config.integrator, "dt": config.dt, "far_every": far_every,
                            "cutoff": _params(config).social_cutoff, "skin": config.skin, "vd": config.vd},
                "sizes": []})
    log(f"evacgym bench: {config.integrator}, dt = {config.dt:g} s, far social forces every {far_every} step(s), "
        f"cutoff {_params(config).social_cutoff:g} m, "
        f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs (minimum of {config.repeat} repeats)")
    log(f"{'N':>6}{'thr':>4}{'active':>7}{'ns/ag-st':>10}{'nlist':>7}{'pairs':>7}{'walls':>7}{'diss':>6}"
        f"{'far':>6}{'integ':>7}{'pairs/ag':>9}{'B/agent':>9}{'x1thr':>7}")
    for n in config.sizes:
        layout = _layout(n)
        state = warm_state(layout, _params(config), n, config.warmup)
        one = None
        for t in threads:
            r = bench_size(config, n, t, state)
            if t == 1:
                one = r["ns_per_agent_step"]
            r["speedup_vs_1_thread"] = one / r["ns_per_agent_step"] if one else None
            out["sizes"].append(r)
            ph = r["phases_ns"]
            log(f"{n:>6}{t:>4}{r['n_active']:>7}{r['ns_per_agent_step']:>10.1f}{ph['neighbour_list']:>7.1f}"
                f"{ph['agent_forces']:>7.1f}{ph['walls_routing_desire']:>7.1f}{ph['dissipative_step']:>6.1f}"
                f"{ph.get('far_social', 0.0):>6.1f}{ph['integration_other']:>7.1f}{r['pairs_per_agent']:>9.1f}{r['memory_bytes_per_agent']:>9.0f}"
                f"{(r['speedup_vs_1_thread'] or 0):>7.2f}")
            checkpoint(out)
    for r in out["sizes"]:
        if r["threads"] == 1 and r["n"] in REFERENCE_POINTS["lammps"]:
            r["vs_lammps"] = REFERENCE_POINTS["lammps"][r["n"]] / r["ns_per_agent_step"]
    if config.skips:
        log(f"\nskip items (N = 200, {_families()[1]} d=4 w=6, seed 0):")
        rows = bench_skips(config)
        out["skips"] = rows
        for r in rows:
            log(f"  {r['item']:<48} {r['speedup']:>6.2f}x   ({r['what']}; "
                f"{r['with'].get('wall_s', r['with'].get('ns_per_agent_step')):.4g} vs "
                f"{r['without'].get('wall_s', r['without'].get('ns_per_agent_step')):.4g})")
        checkpoint(out)
    if config.pair_options:
        po = bench_pair_options(config)
        out["pair_options"] = po
        log(f"\npair options ({config.integrator}, dt = {config.dt:g} s, one thread's CPU time, minimum over "
            f"{po['sizes'][0]['rounds'] if po['sizes'] else 0} interleaved rounds; load average "
            f"{po['load_avg_start'][0]:.2f} -> {po['load_avg_end'][0]:.2f}):")
        for sz in po["sizes"]:
            log(f"  N = {sz['n']}, {sz['steps']} steps per window:")
            for r in sz["rows"]:
                log(f"    {r['label']:<44} {r['cpu_ns_per_agent_step']:7.1f} ns/agent-step CPU "
                    f"({r['wall_ns_per_agent_step']:7.1f} wall)  x{r['ratio']:.2f}")
        log(f"  one N = {config.tts_n} evacuation (1-door d=4 w=6, to 90 %, with the paper's measurements):")
        for r in po["evacuation"]:
            log(f"    {r['label']:<44} {r['cpu_s']:6.3f} s CPU ({r['wall_s']:6.3f} wall)  x{r['ratio']:.2f}  "
                f"J = {r['flow'] or float('nan'):.2f} p/s, validated {r['validated']}")
        checkpoint(out)
    if config.peers:
        log("\npeers (bare 20 m room, N = 200, v_d = %g):" % config.vd)
        peers = [bench_jupedsim(200, 500, 1e-3, config.vd), bench_pysocialforce(200, 5)]
        ours0 = bench_ours_open(config, 0.0)
        ours = bench_ours_open(config, 3.05e5)
        out["peers"] = {"ours_kappa0_ns": ours0, "ours_paper_ns": ours, "engines": peers}
        log(f"  evacgym ({config.integrator}, dt {config.dt:g}): {ours0:.0f} ns/agent-step at kappa_t = 0, "
            f"{ours:.0f} at the paper's kappa_t")
        for p in peers:
            if p.get("status") == "ok":
                ref = ours0 if p["engine"] == "jupedsim" else ours
                p["ratio_to_ours"] = p["ns_per_agent_step"] / ref
                log(f"  {p['engine']}: {p['ns_per_agent_step']:.0f} ns/agent-step  ({p['ratio_to_ours']:.1f}x ours)")
            else:
                log(f"  {p['engine']}: {p['status']}")
        checkpoint(out)
    return Result(out)


def write(result: Result, out: str | Path) -> Path:
    """Write ``result``'s JSON to ``out`` atomically; returns the path."""
    _atomic_json(str(out), result.data)
    return Path(out)


def run(args: argparse.Namespace) -> int:
    from ..._fileio import check_writable

    config = Config.from_args(args)
    check_writable(config.out, "--out")  # before hours of timing, not after
    result = run_study(config, checkpoint=lambda data: _atomic_json(str(config.out), data))
    write(result, config.out)
    print(f"wrote {args.out}")
    return 0
