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
evacuations; ``--peers`` times JuPedSim's SocialForceModel and PySocialForce when installed.
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

from .argtypes import bounded_float, bounded_int, bounded_ints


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
    p.add_argument("--tts-seed", type=bounded_int(0, 2**31 - 1), default=0, help="seed of the time-to-solution run")
    p.add_argument("--peers", action="store_true", help="also time JuPedSim and PySocialForce if installed")
    p.add_argument("--out", default="results/bench.json")


def _layout(n: int):
    from ...sfm import make_layout
    from ...sfm.scaled_layouts import scaled_one_door

    return make_layout("one-door", 4, 6) if n == 200 else scaled_one_door(n)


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
    phases["integration_other"] = max(0.0, ns - sum(phases.values()))
    st = sim.stats()
    return {"n": n, "n_active": sim.n_active, "threads": threads, "ns_per_agent_step": ns, "phases_ns": phases,
            "rebuild_every_steps": every, "pairs_per_agent": st["pairs"] / na,
            "contacts_per_agent": st["contacts"] / na if sim.integrator == "split" else None,
            "memory_bytes_per_agent": sim.memory_bytes / n, "integrator": sim.integrator, "dt": sim.dt,
            "cutoff": sim.params.social_cutoff, "skin": sim.skin, "reorder": sim.reorder, "steps": steps}


# ------------------------------------------------------------------------------ time to solution
def time_to_solution(n: int = 200, seed: int = 0, vd: float = 6.0) -> dict:
    """Wall time [s] of one evacuation of the paper's 1-door scene (d = 4, w = 6) to 90 % with the
    paper's measurements, at the engine default and at the paper's setting (VV, dt = 1e-4), in
    this process (both kernels loaded first by a 0.5 s run, so neither pays the JIT load)."""
    import warnings

    from ...sfm import DEFAULT_DT, DEFAULT_INTEGRATOR, MEASUREMENTS, PAPER_DT, Scenario, simulate
    from ...sfm.validation import AccuracyWarning

    settings = {"default": (DEFAULT_INTEGRATOR, DEFAULT_DT), "paper": ("velocity_verlet", PAPER_DT)}
    scene = Scenario(layout="one-door", d=4.0, w=6.0, v_d=vd, n_agents=n)
    out: dict = {"scene": "one-door d=4 w=6", "n": n, "v_d": vd, "seed": seed, "measure": list(MEASUREMENTS),
                 "load_avg": os.getloadavg()}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", AccuracyWarning)
        for integ, dt in settings.values():  # load the compiled kernels
            simulate(scene, seed=seed, dt=dt, integrator=integ, time_limit=0.5)
        for name, (integ, dt) in settings.items():
            t = time.perf_counter()
            r = simulate(scene, seed=seed, dt=dt, integrator=integ, measure=MEASUREMENTS)
            wall = time.perf_counter() - t
            out[name] = {"integrator": integ, "dt": dt, "wall_s": wall, "loop_wall_s": r.wall_time_s,
                         "agent_steps": r.agent_steps, "ns_per_agent_step": 1e9 * r.wall_time_s / max(r.agent_steps, 1),
                         "finished": r.finished, "flow": r.flow, "validated": r.validated, "max_step_m": r.max_step_m}
    out["speedup"] = out["paper"]["wall_s"] / out["default"]["wall_s"] if out["default"]["wall_s"] else math.nan
    out["load_avg_end"] = os.getloadavg()
    return out


# ------------------------------------------------------------------------------ skip items
def _evac(args, dt, **kw):
    from ...sfm import Scenario, simulate

    integrator = kw.pop("integrator", args.integrator)
    measure = kw.pop("measure", ())
    params = kw.pop("params", _params(args))
    layout = kw.pop("layout", "one-door")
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
    layout = make_layout("one-door", 4, 6)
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
    for lay in ("none", "one-door"):
        L = make_layout(lay)
        st = warm_state(L, _params(args), 200, args.warmup)
        s = make_sim(L, _params(args), st, dt=args.dt, integrator=args.integrator)
        per[lay] = 1e9 * phase_times(s, 0.1)["agents"] / max(s.n_active, 1)
    rows.append({"item": "no vestibule: no vestibule walls", "what": "walls+routing+desire phase [ns/agent-step]",
                 "with": {"ns_per_agent_step": per["none"]}, "without": {"ns_per_agent_step": per["one-door"]},
                 "speedup": per["one-door"] / per["none"] if per["none"] else math.nan})
    return rows


# ------------------------------------------------------------------------------ peers
def _peer_state(n: int, seed: int = 0):
    from ...sfm import make_layout
    from ...sfm.initial import random_positions

    lay = make_layout("none")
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

    lay = make_layout("none")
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


def run(args: argparse.Namespace) -> int:
    import numba

    from ..._fileio import check_writable
    from ..._cliargs import check_step
    from ...sfm.integrate import integrator_code

    check_writable(args.out, "--out")  # before hours of timing, not after
    integrator_code(args.integrator)
    if args.skips:  # the skip items run measured evacuations: their step must divide the sample interval
        check_step(args.skip_dt or args.dt, "--skip-dt" if args.skip_dt else "--dt (with --skips)")
    maxt = numba.config.NUMBA_NUM_THREADS
    threads = args.threads or sorted({1, maxt})
    for t in threads:
        if not 1 <= t <= maxt:
            raise ValueError(f"--threads entries must be in [1, {maxt}], got {t}")
    out: dict = {"machine": os.uname().nodename, "cpus": os.cpu_count(), "load_avg_start": os.getloadavg()}
    if args.time_to_solution:
        tts = time_to_solution(args.tts_n, args.tts_seed, args.vd)
        out["time_to_solution"] = tts
        d, p = tts["default"], tts["paper"]
        print(f"time to solution: one N = {tts['n']} evacuation ({tts['scene']}, v_d = {args.vd:g}, to 90 %, with "
              f"the paper's measurements), load average {tts['load_avg'][0]:.2f}:")
        for name, r in (("default", d), ("paper", p)):
            print(f"  {name:<8}{r['integrator']} dt = {r['dt']:g}: {r['wall_s']:.3f} s ({r['agent_steps'] / 1e6:.2f} M "
                  f"agent-steps, {r['ns_per_agent_step']:.0f} ns each, J = {r['flow'] or float('nan'):.2f} p/s, "
                  f"validated {r['validated']})")
        print(f"  ratio paper / default: {tts['speedup']:.2f}x\n", flush=True)
        _atomic_json(args.out, out)
    out.update({"setting": {"integrator": args.integrator, "dt": args.dt, "cutoff": _params(args).social_cutoff,
                       "skin": args.skin, "vd": args.vd}, "sizes": []})
    print(f"evacgym bench: {args.integrator}, dt = {args.dt:g} s, cutoff {_params(args).social_cutoff:g} m, "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs (minimum of {args.repeat} repeats)")
    print(f"{'N':>6}{'thr':>4}{'active':>7}{'ns/ag-st':>10}{'nlist':>7}{'pairs':>7}{'walls':>7}{'diss':>6}"
          f"{'integ':>7}{'pairs/ag':>9}{'B/agent':>9}{'x1thr':>7}")
    for n in args.sizes:
        layout = _layout(n)
        state = warm_state(layout, _params(args), n, args.warmup)
        one = None
        for t in threads:
            r = bench_size(args, n, t, state)
            if t == 1:
                one = r["ns_per_agent_step"]
            r["speedup_vs_1_thread"] = one / r["ns_per_agent_step"] if one else None
            out["sizes"].append(r)
            ph = r["phases_ns"]
            print(f"{n:>6}{t:>4}{r['n_active']:>7}{r['ns_per_agent_step']:>10.1f}{ph['neighbour_list']:>7.1f}"
                  f"{ph['agent_forces']:>7.1f}{ph['walls_routing_desire']:>7.1f}{ph['dissipative_step']:>6.1f}"
                  f"{ph['integration_other']:>7.1f}{r['pairs_per_agent']:>9.1f}{r['memory_bytes_per_agent']:>9.0f}"
                  f"{(r['speedup_vs_1_thread'] or 0):>7.2f}", flush=True)
            _atomic_json(args.out, out)
    for r in out["sizes"]:
        if r["threads"] == 1 and r["n"] in REFERENCE_POINTS["lammps"]:
            r["vs_lammps"] = REFERENCE_POINTS["lammps"][r["n"]] / r["ns_per_agent_step"]
    if args.skips:
        print("\nskip items (N = 200, one-door d=4 w=6, seed 0):")
        rows = bench_skips(args)
        out["skips"] = rows
        for r in rows:
            print(f"  {r['item']:<48} {r['speedup']:>6.2f}x   ({r['what']}; "
                  f"{r['with'].get('wall_s', r['with'].get('ns_per_agent_step')):.4g} vs "
                  f"{r['without'].get('wall_s', r['without'].get('ns_per_agent_step')):.4g})")
        _atomic_json(args.out, out)
    if args.peers:
        print("\npeers (bare 20 m room, N = 200, v_d = %g):" % args.vd)
        peers = [bench_jupedsim(200, 500, 1e-3, args.vd), bench_pysocialforce(200, 5)]
        ours0 = bench_ours_open(args, 0.0)
        ours = bench_ours_open(args, 3.05e5)
        out["peers"] = {"ours_kappa0_ns": ours0, "ours_paper_ns": ours, "engines": peers}
        print(f"  evacgym ({args.integrator}, dt {args.dt:g}): {ours0:.0f} ns/agent-step at kappa_t = 0, "
              f"{ours:.0f} at the paper's kappa_t")
        for p in peers:
            if p.get("status") == "ok":
                ref = ours0 if p["engine"] == "jupedsim" else ours
                p["ratio_to_ours"] = p["ns_per_agent_step"] / ref
                print(f"  {p['engine']}: {p['ns_per_agent_step']:.0f} ns/agent-step  ({p['ratio_to_ours']:.1f}x ours)")
            else:
                print(f"  {p['engine']}: {p['status']}")
        _atomic_json(args.out, out)
    print(f"wrote {args.out}")
    return 0
