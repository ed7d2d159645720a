"""``evacgym accuracy``: work–precision study of integrators × time steps × social-force cutoffs.

Errors are measured against the paper's setup (velocity Verlet, ``dt = 1e-4``, cutoff 1 m):

(a) trajectory: from one identical dense state (the reference run at ``--t-start``), every setting
    integrates ``--horizon`` seconds; the RMS position difference against velocity Verlet at
    ``--traj-ref-dt`` (1e-5) over the agents present in both is reported. The dynamics are chaotic,
    so this is only meaningful next to the paper setting's own error.
(b) ensemble: ``--seeds`` paired initial conditions (same seed = same start) run to 90 %; for the
    flow ``J``, the mean inner-vestibule density and the mean overlap we report the setting's
    mean, the paired difference to the reference with its 95 % confidence interval, and whether
    the setting's mean lies inside the reference mean's 95 % confidence interval.
(c) failures: runs that raised :class:`~evacgym.sfm.SimulationError` (blow-up, wall crossing)
    or hit the time limit.

Output: a table, JSON (``--out``) and a work–precision plot (``--plot``; wall time vs error).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

METRICS = ("flow", "mean_inner_density", "mean_overlap")
REFERENCE = {"integrator": "velocity_verlet", "dt": 1e-4, "cutoff": 1.0}


def _floats(text: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from exc
    if not vals:
        raise argparse.ArgumentTypeError("empty list")
    return vals


def _names(text: str) -> list[str]:
    return [v.strip() for v in text.split(",") if v.strip()]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--layout", default="one-door", choices=("none", "one-door", "two-door"))
    p.add_argument("--d", type=float, default=None)
    p.add_argument("--w", type=float, default=None)
    p.add_argument("--vd", type=float, default=6.0, help="desired speed [m/s] (default 6)")
    p.add_argument("--n", type=int, default=200, help="agents (default 200)")
    p.add_argument("--seeds", type=int, default=30, help="paired seeds of the ensemble (default 30)")
    p.add_argument("--integrators", type=_names, default=["velocity_verlet", "split"])
    p.add_argument("--dts", type=_floats, default=[2e-4, 5e-4, 1e-3],
                   help="velocity-Verlet steps of the ensemble study [s] (the reference 1e-4 always runs)")
    p.add_argument("--split-dts", type=_floats, default=[1e-3, 2e-3, 2.5e-3, 5e-3],
                   help="steps of the other integrators in the ensemble study [s]")
    p.add_argument("--traj-dts", type=_floats, default=[1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3],
                   help="steps of the trajectory study [s]")
    p.add_argument("--cutoffs", type=_floats, default=[1.0, 0.5], help="social cutoffs (surface gap) [m]")
    p.add_argument("--traj-ref-dt", type=float, default=1e-5, help="trajectory reference step (default 1e-5)")
    p.add_argument("--t-start", type=float, default=5.0, help="time of the trajectory start state [s]")
    p.add_argument("--horizon", type=float, default=1.0, help="trajectory horizon [s] (default 1)")
    p.add_argument("--traj-seeds", type=int, default=3, help="start states of the trajectory study")
    p.add_argument("--time-limit", type=float, default=200.0)
    p.add_argument("--workers", type=int, default=1, help="processes (default 1: the machine is shared)")
    p.add_argument("--skip-ensemble", action="store_true", help="only the trajectory study")
    p.add_argument("--resume", action="store_true",
                   help="reuse the runs (trajectory and ensemble) already in --out; compute only the missing ones")
    p.add_argument("--out", default="results/accuracy.json", help="JSON output path")
    p.add_argument("--plot", default="results/accuracy.png", help="PNG output path ('' for none)")


# ----------------------------------------------------------------------------- workers
def _params(vd: float, cutoff: float):
    from ..sfm import SFMParams

    return SFMParams.paper(v_d=vd, social_cutoff=cutoff)


def _layout(args_d: dict):
    from ..sfm import make_layout

    return make_layout(args_d["layout"], args_d["d"], args_d["w"])


def _ensemble_run(task: tuple) -> dict:
    cfg, setting, seed = task
    from ..sfm import SimulationError, simulate

    p = _params(cfg["vd"], setting["cutoff"])
    t0 = time.perf_counter()
    try:
        r = simulate(_layout(cfg), seed=seed, params=p, n_agents=cfg["n"], dt=setting["dt"],
                     integrator=setting["integrator"], time_limit=cfg["time_limit"],
                     measure=("density", "overlap"))
    except SimulationError as exc:
        return {"seed": seed, "failed": exc.kind, "message": str(exc), "wall_s": time.perf_counter() - t0}
    out = {"seed": seed, "failed": None if r.finished else "time_limit", "wall_s": r.wall_time_s,
           "agent_steps": r.agent_steps}
    for m in METRICS:
        out[m] = getattr(r, m)
    return out


_STARTS: dict = {}


def _start_state(cfg: dict, seed: int):
    """The reference run's state at ``t_start`` (positions, velocities, stage, ids)."""
    from ..sfm import Simulation

    key = (json.dumps(cfg, sort_keys=True), seed)
    if key not in _STARTS:  # cached per process: every setting starts from the same state
        sim = Simulation(_layout(cfg), _params(cfg["vd"], REFERENCE["cutoff"]), seed=seed, n_agents=cfg["n"],
                         dt=REFERENCE["dt"])
        sim.step(int(round(cfg["t_start"] / REFERENCE["dt"])))
        _STARTS[key] = sim
    return _STARTS[key]


def _trajectory_run(task: tuple) -> dict:
    cfg, setting, seed = task
    from ..sfm import Simulation, SimulationError

    start = _start_state(cfg, seed)
    a = start.active()
    keep = a["stage"] < start.n_stages  # agents still inside
    pos = np.column_stack([a["x"][keep], a["y"][keep]])
    vel = np.column_stack([a["vx"][keep], a["vy"][keep]])
    ids = a["id"][keep]
    # the vestibule agents stay in their stage
    sim = Simulation(_layout(cfg), _params(cfg["vd"], setting["cutoff"]), positions=pos, velocities=vel,
                     stages=a["stage"][keep], dt=setting["dt"], integrator=setting["integrator"])
    steps = int(round(cfg["horizon"] / setting["dt"]))
    t0 = time.perf_counter()
    try:
        sim.step(steps)
    except SimulationError as exc:
        return {"seed": seed, "failed": exc.kind, "wall_s": time.perf_counter() - t0}
    wall = time.perf_counter() - t0
    b = sim.active()
    return {"seed": seed, "failed": None, "wall_s": wall, "ids": ids[b["id"]].tolist(),
            "x": b["x"].tolist(), "y": b["y"].tolist(), "n_start": int(keep.sum())}


def _map(fn, tasks, workers):
    if workers <= 1:
        return [fn(t) for t in tasks]
    import multiprocessing as mp

    with ProcessPoolExecutor(workers, mp_context=mp.get_context("fork")) as ex:
        return list(ex.map(fn, tasks))


# ----------------------------------------------------------------------------- statistics
def _ci(values: np.ndarray) -> tuple[float, float]:
    """Mean and 95 % confidence half-width (Student t)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return math.nan, math.nan
    if len(v) == 1:
        return float(v[0]), math.inf
    from math import sqrt

    t = _t975(len(v) - 1)
    return float(v.mean()), float(t * v.std(ddof=1) / sqrt(len(v)))


def _t975(dof: int) -> float:
    table = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262,
             10: 2.228, 12: 2.179, 15: 2.131, 20: 2.086, 25: 2.060, 29: 2.045, 30: 2.042, 40: 2.021,
             60: 2.000, 120: 1.980}
    keys = sorted(table)
    for k in keys:
        if dof <= k:
            return table[k]
    return 1.96


def _key(s: dict) -> str:
    return f"{s['integrator']}|dt={s['dt']:g}|cut={s['cutoff']:g}"


def summarise_ensemble(settings: list[dict], runs: dict[str, list[dict]], ref_key: str) -> list[dict]:
    ref = {r["seed"]: r for r in runs[ref_key]}
    rows = []
    for s in settings:
        key = _key(s)
        rs = runs[key]
        ok = [r for r in rs if r["failed"] is None]
        row = {**s, "key": key, "runs": len(rs), "failures": len(rs) - len(ok),
               "failure_kinds": sorted({r["failed"] for r in rs if r["failed"]}),
               "wall_s_mean": float(np.mean([r["wall_s"] for r in rs])) if rs else math.nan,
               "wall_s_per_run_ok": float(np.mean([r["wall_s"] for r in ok])) if ok else math.nan,
               "agent_steps_per_run": float(np.mean([r["agent_steps"] for r in ok])) if ok else math.nan}
        within_all = bool(ok) and row["failures"] == 0
        for m in METRICS:
            vals = np.array([r[m] for r in ok if r[m] is not None], dtype=float)
            mean, half = _ci(vals)
            ref_vals = np.array([ref[r["seed"]][m] for r in ok if r["seed"] in ref and ref[r["seed"]]["failed"] is None
                                 and ref[r["seed"]][m] is not None and r[m] is not None], dtype=float)
            mine = np.array([r[m] for r in ok if r["seed"] in ref and ref[r["seed"]]["failed"] is None
                             and ref[r["seed"]][m] is not None and r[m] is not None], dtype=float)
            dmean, dhalf = _ci(mine - ref_vals) if len(mine) else (math.nan, math.nan)
            rmean, rhalf = _ci(np.array([r[m] for r in runs[ref_key] if r["failed"] is None and r[m] is not None]))
            inside = bool(np.isfinite(mean) and abs(mean - rmean) <= rhalf)
            within_all = within_all and inside
            row[m] = {"mean": mean, "ci95": half, "paired_diff": dmean, "paired_diff_ci95": dhalf,
                      "rel_diff": dmean / rmean if rmean else math.nan, "inside_ref_ci": inside,
                      "ref_mean": rmean, "ref_ci95": rhalf}
        row["accurate"] = within_all
        rows.append(row)
    return rows


def summarise_trajectories(settings: list[dict], runs: dict[str, list[dict]], ref_key: str) -> list[dict]:
    ref = {r["seed"]: r for r in runs[ref_key]}
    rows = []
    for s in settings:
        key = _key(s)
        errs, walls, fails = [], [], 0
        for r in runs[key]:
            walls.append(r["wall_s"])
            if r["failed"]:
                fails += 1
                continue
            q = ref.get(r["seed"])
            if q is None or q["failed"]:
                continue
            a = {i: (x, y) for i, x, y in zip(r["ids"], r["x"], r["y"])}
            b = {i: (x, y) for i, x, y in zip(q["ids"], q["x"], q["y"])}
            common = sorted(set(a) & set(b))
            if common:
                d = np.array([np.hypot(a[i][0] - b[i][0], a[i][1] - b[i][1]) for i in common])
                errs.append(float(np.sqrt(np.mean(d * d))))
        rows.append({**s, "key": key, "rms_position_error_m": float(np.mean(errs)) if errs else math.nan,
                     "failures": fails, "wall_s": float(np.mean(walls)) if walls else math.nan})
    return rows


# ----------------------------------------------------------------------------- output
def _atomic_json(path: str, data: dict) -> None:
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w") as f:
        json.dump(data, f, indent=1, default=lambda o: None if isinstance(o, float) and not math.isfinite(o) else o)
    os.replace(tmp, path)


def _plot(path: str, traj: list[dict], ens: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    panels = [("trajectory RMS error [m]", traj, lambda r: r["rms_position_error_m"], "wall_s")]
    for m in METRICS:
        panels.append((f"|Δ {m}| / ref", ens, lambda r, m=m: abs(r[m]["rel_diff"]) if isinstance(r.get(m), dict) else math.nan,
                       "wall_s_per_run_ok"))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.6))
    for ax, (title, rows, fy, wk) in zip(np.atleast_1d(axes), panels):
        groups: dict[tuple, list] = {}
        for r in rows:
            groups.setdefault((r["integrator"], r["cutoff"]), []).append(r)
        for (integ, cut), rs in sorted(groups.items()):
            rs = sorted(rs, key=lambda r: r["dt"])
            xs = [r[wk] for r in rs]
            ys = [fy(r) for r in rs]
            ax.loglog(xs, ys, "o-", label=f"{integ}, cut {cut:g}")
            for r, xv, yv in zip(rs, xs, ys):
                if np.isfinite(xv) and np.isfinite(yv) and yv > 0:
                    ax.annotate(f"{r['dt']:g}", (xv, yv), fontsize=6)
        ax.set_xlabel("wall time per run [s]")
        ax.set_title(title, fontsize=9)
    np.atleast_1d(axes)[0].legend(fontsize=7)
    fig.tight_layout()
    tmp = f"{path}.tmp{os.getpid()}.png"
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def _fmt(v, spec=".3g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, spec)


def run(args: argparse.Namespace) -> int:
    from ..sfm.integrate import integrator_code

    for name in args.integrators:
        integrator_code(name)
    for name, v, lo, hi in (("--seeds", args.seeds, 1, 10000), ("--n", args.n, 2, 100000),
                            ("--workers", args.workers, 1, 64), ("--traj-seeds", args.traj_seeds, 1, 1000)):
        if not lo <= v <= hi:
            raise ValueError(f"{name} must be in [{lo}, {hi}], got {v}")
    for dt in args.dts + args.split_dts + args.traj_dts + [args.traj_ref_dt]:
        if not 0 < dt <= 0.05:
            raise ValueError(f"time steps must be in (0, 0.05] s, got {dt}")
    for dt in args.dts + args.split_dts:
        k = round(0.5 / dt)
        if k < 1 or abs(k * dt - 0.5) > 1e-9:
            raise ValueError(f"ensemble time steps must divide the 0.5 s sample interval, got {dt}")
    previous = {}
    if args.resume and os.path.exists(args.out):
        with open(args.out) as f:
            previous = json.load(f)
    for c in args.cutoffs:
        if not 0 <= c <= 20:
            raise ValueError(f"cutoffs must be in [0, 20] m, got {c}")
    cfg = {"layout": args.layout, "d": args.d, "w": args.w, "vd": args.vd, "n": args.n,
           "time_limit": args.time_limit, "t_start": args.t_start, "horizon": args.horizon}
    out = {"config": cfg, "reference": REFERENCE, "machine": os.uname().nodename, "cpus": os.cpu_count()}

    # (a) trajectories
    tref = {"integrator": "velocity_verlet", "dt": args.traj_ref_dt, "cutoff": REFERENCE["cutoff"]}
    tsettings = [tref] + [{"integrator": i, "dt": dt, "cutoff": c} for i in args.integrators
                          for c in args.cutoffs for dt in args.traj_dts
                          if not (i == "velocity_verlet" and dt == args.traj_ref_dt and c == REFERENCE["cutoff"])]
    t0 = time.perf_counter()
    if previous.get("trajectory"):
        traj = previous["trajectory"]
        print("(a) trajectory study reused from", args.out)
    else:
        tasks = [(cfg, s, seed) for s in tsettings for seed in range(args.traj_seeds)]
        res = _map(_trajectory_run, tasks, args.workers)
        truns: dict[str, list] = {}
        for (c_, s, _), r in zip(tasks, res):
            truns.setdefault(_key(s), []).append(r)
        traj = summarise_trajectories(tsettings[1:], truns, _key(tref))
    out["trajectory"] = traj
    print(f"(a) trajectory error after {args.horizon:g} s from {args.traj_seeds} dense states at t = "
          f"{args.t_start:g} s vs velocity Verlet dt = {args.traj_ref_dt:g} ({time.perf_counter() - t0:.0f} s)")
    print(f"{'integrator':<16}{'cutoff':>7}{'dt':>9}{'RMS err [m]':>13}{'fail':>6}{'wall [s]':>10}")
    for r in traj:
        print(f"{r['integrator']:<16}{r['cutoff']:>7g}{r['dt']:>9g}{_fmt(r['rms_position_error_m']):>13}"
              f"{r['failures']:>6}{_fmt(r['wall_s']):>10}", flush=True)
    _atomic_json(args.out, out)

    # (b, c) ensembles
    if not args.skip_ensemble:
        settings = [dict(REFERENCE)] + [
            {"integrator": i, "dt": dt, "cutoff": c} for i in args.integrators for c in args.cutoffs
            for dt in (args.dts if i == "velocity_verlet" else args.split_dts)
            if _key({"integrator": i, "dt": dt, "cutoff": c}) != _key(REFERENCE)]
        t0 = time.perf_counter()
        runs: dict[str, list] = dict(previous.get("ensemble_runs", {}))
        for k, st in enumerate(settings):  # one setting at a time: partial results are kept
            if _key(st) in runs and len(runs[_key(st)]) == args.seeds:
                continue
            runs[_key(st)] = _map(_ensemble_run, [(cfg, st, seed) for seed in range(args.seeds)], args.workers)
            ens = summarise_ensemble(settings[: k + 1], runs, _key(REFERENCE))
            out["ensemble"] = ens
            out["ensemble_runs"] = runs
            _atomic_json(args.out, out)
            print(f"  done {_key(st)} ({time.perf_counter() - t0:.0f} s)", flush=True)
        ens = summarise_ensemble([st for st in settings if _key(st) in runs], runs, _key(REFERENCE))
        out["ensemble"] = ens
        ref_wall = ens[0]["wall_s_per_run_ok"]
        print(f"\n(b, c) ensemble over {args.seeds} paired seeds, {args.layout}, v_d = {args.vd:g}, N = {args.n} "
              f"({time.perf_counter() - t0:.0f} s); paired difference to the reference ± 95 % CI")
        print(f"{'integrator':<16}{'cut':>5}{'dt':>8}{'fail':>5}{'wall/run':>9}{'speed-up':>9}  "
              f"{'J':>7} {'ΔJ':>15}  {'rho':>6} {'Δrho':>15}  {'ovl':>7} {'Δovl':>17}  ok")
        for r in ens:
            cells = []
            for m in METRICS:
                d = r[m]
                cells.append(f"{_fmt(d['mean'], '.3g'):>7} {_fmt(d['paired_diff'], '+.3f'):>7}±{_fmt(d['paired_diff_ci95'], '.3f'):<7}")
            sp = ref_wall / r["wall_s_per_run_ok"] if r["wall_s_per_run_ok"] else math.nan
            print(f"{r['integrator']:<16}{r['cutoff']:>5g}{r['dt']:>8g}{r['failures']:>5}"
                  f"{_fmt(r['wall_s_per_run_ok']):>9}{_fmt(sp):>9}  " + "  ".join(cells) + f"  {'yes' if r['accurate'] else 'no'}")
        good = [r for r in ens if r["accurate"]]
        if good:
            best = min(good, key=lambda r: r["wall_s_per_run_ok"])
            out["fastest_accurate"] = {k: best[k] for k in ("integrator", "dt", "cutoff", "wall_s_per_run_ok")}
            print(f"fastest setting inside the reference CI on every metric with no failure: {best['key']} "
                  f"({_fmt(best['wall_s_per_run_ok'])} s per run, {_fmt(ref_wall / best['wall_s_per_run_ok'])}× faster)")
    _atomic_json(args.out, out)
    print(f"wrote {args.out}")
    if args.plot:
        _plot(args.plot, traj, out.get("ensemble", []))
        print(f"wrote {args.plot}")
    return 0
