"""``evacgym batch-bench``: many evacuations as one batch against one after another.

In one run, on the same scenes and seeds: ``--runs`` evacuations of the paper's scene (default
64 × N = 200, 1-door d = 4, w = 6, v_d = 6, to 90 %, the paper's measurements) run (1) one after
another with :func:`~evacgym.sfm.simulate` on one thread, (2) as one batch
(:func:`~evacgym.sfm.batch.simulate_many`) on one thread, and (3) as one batch on ``--threads``
threads. It checks that the three give the same flows bit for bit and reports wall times, runs
per second and the speed-ups, with the machine's load average (the machine may be shared).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from exc
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--runs", type=_positive_int, default=64, help="evacuations (default 64)")
    p.add_argument("--n", type=_positive_int, default=200, help="agents per evacuation (default 200)")
    p.add_argument("--layout", choices=("none", "one-door", "two-door"), default="one-door")
    p.add_argument("--d", type=float, default=4.0, help="vestibule width [agent diameters]")
    p.add_argument("--w", type=float, default=6.0, help="vestibule door width [agent diameters]")
    p.add_argument("--vd", type=float, default=6.0, help="desired speed [m/s]")
    p.add_argument("--threads", type=_positive_int, default=2, help="threads of the parallel batch (default 2)")
    p.add_argument("--out", default="results/batch_bench.json", help="JSON output (written atomically)")


def _write_json(path: str, data: dict) -> None:
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".batch_bench.", suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=2)
    os.chmod(tmp, 0o666 & ~_umask())
    os.replace(tmp, path)


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def bench(runs: int, n: int, layout: str, d: float | None, w: float | None, vd: float, threads: int) -> dict:
    """Wall times of the three ways (see the module docstring) and their ratios."""
    from ..sfm import Scenario, simulate
    from ..sfm.batch import simulate_many

    scene = Scenario(layout=layout, d=d, w=w, v_d=vd, n_agents=n)
    seeds = list(range(runs))
    # compile / load every kernel first
    simulate_many([Scenario(layout=layout, d=d, w=w, v_d=vd, n_agents=20)] * 2, [0, 1], threads=2, time_limit=1.0)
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
    return {"runs": runs, "n_agents": n, "layout": layout, "d": d, "w": w, "v_d": vd, "threads": threads,
            "load_average_before": load, "load_average_after": os.getloadavg()[0], "cpus": os.cpu_count(),
            "sequential_1_thread_s": t_seq, "batch_1_thread_s": t_one, f"batch_{threads}_threads_s": t_par,
            "speedup_batch_1_thread": t_seq / t_one, f"speedup_batch_{threads}_threads": t_seq / t_par,
            "runs_per_s_sequential": runs / t_seq, f"runs_per_s_batch_{threads}_threads": runs / t_par,
            "identical_results": same, "mean_flow": sum(r.flow or 0.0 for r in seq) / runs}


def run(args) -> int:
    d = None if args.layout == "none" else args.d
    r = bench(args.runs, args.n, args.layout, d, args.w, args.vd, args.threads)
    t = args.threads
    print(f"evacgym batch-bench: {r['runs']} evacuations, N = {r['n_agents']}, {r['layout']}"
          f"{'' if d is None else f' d={d:g} w={args.w:g}'}, v_d = {r['v_d']:g}; load average "
          f"{r['load_average_before']:.2f} -> {r['load_average_after']:.2f} on {r['cpus']} CPUs")
    rows = [("one after another, 1 thread", r["sequential_1_thread_s"], 1.0),
            ("one batch, 1 thread", r["batch_1_thread_s"], r["speedup_batch_1_thread"]),
            (f"one batch, {t} threads", r[f"batch_{t}_threads_s"], r[f"speedup_batch_{t}_threads"])]
    for label, wall, ratio in rows:
        print(f"  {label:<30}{wall:8.2f} s  {r['runs'] / wall:6.2f} runs/s  x{ratio:.2f}")
    print(f"  identical results: {r['identical_results']}   mean J = {r['mean_flow']:.3f} p/s")
    _write_json(args.out, r)
    print(f"wrote {args.out}")
    return 0 if r["identical_results"] else 1
