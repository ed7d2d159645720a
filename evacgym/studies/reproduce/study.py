"""``evacgym reproduce``: run the sweeps the paper needs, then write its figures and REPORT.md.

``evacgym reproduce --quick --out DIR`` (coarse grid, few seeds) or ``--full`` (the paper's 30 seeds
per point on the full grid). Runs go into ``DIR/runs.sqlite``; re-running the same command resumes
(finished runs are skipped). Then ``DIR/*.png`` (the figures listed at the end of SPEC §6, with 95 %
confidence intervals) and ``DIR/REPORT.md`` (one row per line of the SPEC §6 table: the paper's
value, ours with its uncertainty, agrees yes/no; plus the grid-search optimum of each layout).

Every grid value can be overridden (``--d``, ``--w``, ``--seeds``, ``--n``, ``--dt``, ...), e.g. to
shrink a test run. The time step defaults to the engine's default (``evacgym.sfm.simulate``).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import shlex
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

from ..._cliargs import step_arg
from ..._fileio import atomic_write_json, atomic_write_text

__all__ = ["Plan", "PRESETS", "plan_tasks", "analyse", "write_report", "make_figures", "reproduce",
           "add_arguments", "run"]

#: Paper values (SPEC §6) used by the report.
PAPER = {"J_none": 6.5, "one-door": (4.0, 6.0, 11.0), "two-door": (4.0, 8.0, 11.0), "rho_opt": 2.5, "m": 2.1}
#: Relative tolerance for numbers read off the paper's plots.
TOL = 0.10


@dataclass
class Plan:
    """What ``reproduce`` runs. Lengths in agent diameters, v_d in m/s, times in s."""

    name: str
    d: list[float]
    w_one: list[float]
    w_two: list[float]
    v_d: list[float]
    seeds: int
    n: int = 200
    none_w: list[float] = field(default_factory=lambda: [2.0, 3.0, 4.0, 5.0, 6.0])
    none_vd: list[float] = field(default_factory=lambda: [6.0])
    n_large: int = 600
    d_large: list[float] = field(default_factory=lambda: [4.0])
    w_large: list[float] = field(default_factory=lambda: [6.0, 8.0])
    seeds_large: int = 2
    dt: float | None = None
    time_limit: float = 300.0
    time_limit_large: float = 600.0
    seed_base: int = 0
    main_vd: float = 6.0
    reading: str | None = None  #: a reading of :mod:`evacgym.sfm.readings` (None: the engine's default)

    def to_dict(self) -> dict:
        return asdict(self)


PRESETS: dict[str, Plan] = {
    "quick": Plan(name="quick", d=[2.0, 4.0], w_one=[4.0, 6.0, 7.0, 8.0, 11.0], w_two=[4.0, 6.0, 8.0, 10.0],
                  v_d=[3.0, 6.0], seeds=3, none_w=[2.0, 3.0, 4.0, 5.0, 6.0], none_vd=[6.0], d_large=[4.0],
                  w_large=[6.0, 8.0], seeds_large=2),
    "full": Plan(name="full", d=[2.0, 3.0, 4.0, 5.0], w_one=[float(w) for w in range(2, 13)],
                 w_two=[float(w) for w in range(2, 15)], v_d=[3.0, 6.0], seeds=30,
                 none_w=[float(w) for w in range(2, 13)], none_vd=[2.0, 3.0, 4.0, 6.0], d_large=[3.0, 4.0, 5.0],
                 w_large=[4.0, 6.0, 8.0, 10.0, 12.0], seeds_large=30),
}


def _validation_line(rows: Sequence[Mapping[str, Any]]) -> str:
    """The report's accuracy-guard line: how many runs the validated settings and the step check cover."""
    bad = [r for r in rows if r.get("validated") is False]
    unknown = sum(1 for r in rows if r.get("validated") is None)
    if not bad:
        return (f"- Accuracy guard: all {len(rows) - unknown} runs validated"
                + (f" ({unknown} rows from an engine without the guard)" if unknown else ""))
    reasons = sorted({str(r.get("validation")) for r in bad})
    return f"- Accuracy guard: **{len(bad)} of {len(rows)} runs NOT validated** ({'; '.join(reasons)[:300]})"


def _reading_lines(plan: Plan) -> list[str]:
    """The report's line naming the reading the runs used."""
    from ...sfm.readings import get_reading

    r = get_reading(plan.reading or "spec")
    return [f"- Reading `{r.name}`: {r.justification}"]


def plan_tasks(plan: Plan) -> list:
    """The sweep tasks of ``plan`` (duplicates removed)."""
    from ...runs.sweep import Grid, SweepSpec

    seeds = list(range(plan.seed_base, plan.seed_base + plan.seeds))
    seeds_l = list(range(plan.seed_base, plan.seed_base + plan.seeds_large))
    dt = [plan.dt] if plan.dt else None
    opts = {"reading": plan.reading} if plan.reading else {}
    common = dict(n_agents=[plan.n], seeds=seeds, dt=dt, time_limit=plan.time_limit, options=opts)
    large = dict(n_agents=[plan.n_large], seeds=seeds_l, dt=dt, time_limit=plan.time_limit_large,
                 v_d=[plan.main_vd], options=opts)
    grids = [
        Grid(layouts=["one-door"], d=plan.d, w=plan.w_one, v_d=plan.v_d, **common),
        Grid(layouts=["two-door"], d=plan.d, w=plan.w_two, v_d=plan.v_d, **common),
        Grid(layouts=["none"], none_w=[4.0], v_d=sorted(set(plan.v_d) | set(plan.none_vd)), **common),
        Grid(layouts=["none"], none_w=plan.none_w, v_d=plan.none_vd, **common),
    ]
    if plan.seeds_large > 0 and plan.n_large > 0:
        grids += [
            Grid(layouts=["one-door", "two-door"], d=plan.d_large, w=plan.w_large, **large),
            Grid(layouts=["none"], none_w=[4.0], **large),
        ]
    return SweepSpec(grids).tasks()


# --------------------------------------------------------------------------------- analysis
def _fmt(v: float | None, ci: float | None = None, p: int = 2) -> str:
    if v is None:
        return "n/a"
    return f"{v:.{p}f}" + (f" ± {ci:.{p}f}" if ci else "")


def _near(points, value_key: str, target: float, **kw):
    from .figures import select

    ps = [p for p in select(points, **kw) if p.get(value_key) is not None]
    return min(ps, key=lambda p: abs(p[value_key] - target)) if ps else None


def analyse(plan: Plan, points: list[dict], rows: list[dict]) -> dict:
    """Everything the report needs: SPEC §6 rows (quantity, paper, ours, agrees), grid-search optima
    and the no-vestibule log–log fit."""
    from ...runs.grid_search import best_point
    from .figures import loglog_fit, select

    vd, n = plan.main_vd, plan.n
    out: dict[str, Any] = {"rows": [], "optima": []}

    def base(v=vd, nn=n):
        return next(iter(select(points, layout="none", w=4.0, v_d=v, n_agents=nn)), None)

    def row(q, paper, ours, ok):
        out["rows"].append({"quantity": q, "paper": paper, "ours": ours,
                            "agrees": "n/a" if ok is None else ("yes" if ok else "no")})

    def close(x, ci, target):
        return x is not None and abs(x - target) <= (ci or 0.0) + TOL * abs(target)

    b = base()
    jn, jn_ci = (b["J"], b["J_ci"]) if b else (None, None)
    row(f"flow, no vestibule, v_d = {vd:g}", "J ≈ 6.5 p/s", _fmt(jn, jn_ci) + " p/s" if b else "n/a",
        close(jn, jn_ci, PAPER["J_none"]) if b else None)

    # Optima (grid search) for every layout, v_d and N in the plan.
    for layout in ("one-door", "two-door"):
        for v in plan.v_d:
            for nn in sorted({plan.n, plan.n_large} if plan.seeds_large else {plan.n}):
                ps = select(points, layout=layout, v_d=v, n_agents=nn)
                if not ps:
                    continue
                best, cont = best_point(ps)
                bb = base(v, nn)
                out["optima"].append({"layout": layout, "v_d": v, "n": nn, "best": best, "contenders": cont,
                                      "base": bb, "seeds": sorted({p["n_runs"] for p in ps})})
    for layout in ("one-door", "two-door"):
        pd_, pw, pj = PAPER[layout]
        opt = next((o for o in out["optima"] if o["layout"] == layout and o["v_d"] == vd and o["n"] == n), None)
        best = opt["best"] if opt else None
        label = "1-door" if layout == "one-door" else "2-doors"
        paper = f"d = {pd_:g}, w = {pw:g}, J ≈ {pj:g} p/s" + (" (>4 p/s, ~70 % over none)" if layout == "one-door" else "")
        if best is None:
            row(f"best {label} vestibule, v_d = {vd:g}", paper, "n/a (no eligible point)", None)
            continue
        gain = f"; {best['J'] - jn:+.2f} p/s ({100 * (best['J'] / jn - 1):+.0f} %) over none" if jn else ""
        in_cont = any(_eq2(c, (pd_, pw)) for c in opt["contenders"])
        txt = (f"d = {best['d']:g}, w = {best['w']:g}, J = {_fmt(best['J'], best['J_ci'])} p/s{gain}; "
               f"paper's (d, w) {'within' if in_cont else 'outside'} our optimum's CI "
               f"({len(opt['contenders'])} point(s) tie)")
        row(f"best {label} vestibule, v_d = {vd:g}", paper, txt, in_cont and close(best["J"], best["J_ci"], pj))

    # 1-door small and large w.
    ps = select(points, layout="one-door", v_d=vd, n_agents=n)
    small = [p for p in ps if p["w"] <= 4 and p.get("J") is not None]
    big = [p for p in ps if p["w"] > 10 and p.get("J") is not None]
    if b and (small or big):
        def ok(p):
            return p["J"] <= jn + max(TOL * jn, (p["J_ci"] or 0) + (jn_ci or 0))

        parts = []
        for name, grp in (("w ≤ 4", small), ("w > 10", big)):
            if grp:
                top = max(grp, key=lambda p: p["J"])
                parts.append(f"{name}: max J = {_fmt(top['J'], top['J_ci'])} (d = {top['d']:g}, w = {top['w']:g})")
            else:
                parts.append(f"{name}: not in grid")
        row("1-door, small w ≤ 4 and large w > 10", "J ≈ or below the no-vestibule value",
            "; ".join(parts) + f"; none {_fmt(jn, jn_ci)}", all(ok(p) for p in small + big))
    else:
        row("1-door, small w ≤ 4 and large w > 10", "J ≈ or below the no-vestibule value", "n/a", None)

    # 2-doors d = 2.
    ps2 = [p for p in select(points, layout="two-door", d=2.0, v_d=vd, n_agents=n) if p.get("J") is not None]
    if ps2 and b:
        top = max(ps2, key=lambda p: p["J"])
        rho_max = max((p["rho"] for p in ps2 if p.get("rho") is not None), default=None)
        row("2-doors, d = 2", "worse than no vestibule for all w; ρ < 1",
            f"max J = {_fmt(top['J'], top['J_ci'])} at w = {top['w']:g} (none {_fmt(jn, jn_ci)}); "
            f"max ρ = {_fmt(rho_max)} p/m²",
            all(p["J"] < jn for p in ps2) and rho_max is not None and rho_max < 1)
    else:
        row("2-doors, d = 2", "worse than no vestibule for all w; ρ < 1", "n/a", None)

    # Density at the optimum and the fundamental diagram.
    opt1 = next((o for o in out["optima"] if o["layout"] == "one-door" and o["v_d"] == vd and o["n"] == n), None)
    opt2 = next((o for o in out["optima"] if o["layout"] == "two-door" and o["v_d"] == vd and o["n"] == n), None)
    if opt1 and opt1["best"] and opt1["best"].get("rho") is not None:
        o = opt1["best"]
        d_fd = o["d"]
        runs = [r for r in rows if r["layout"] == "one-door" and _eq1(r["d"], d_fd) and _eq1(r["v_d"], vd)
                and r["n_agents"] == n and r.get("flow") is not None and r.get("mean_inner_density") is not None]
        bins = {"low (ρ < 1.5)": [r["flow"] for r in runs if r["mean_inner_density"] < 1.5],
                "mid (1.5–3.5)": [r["flow"] for r in runs if 1.5 <= r["mean_inner_density"] <= 3.5],
                "high (ρ > 3.5)": [r["flow"] for r in runs if r["mean_inner_density"] > 3.5]}
        means = {k: (sum(v) / len(v), len(v)) for k, v in bins.items() if v}
        fd = ", ".join(f"{k}: J = {m:.2f} ({c} runs)" for k, (m, c) in means.items())
        t2 = f"; 2-doors optimum ρ = {_fmt(opt2['best']['rho'], opt2['best']['rho_ci'])}" if opt2 and opt2["best"] else ""
        mid = means.get("mid (1.5–3.5)")
        shape = None
        if mid and len(means) == 3:
            shape = mid[0] > means["low (ρ < 1.5)"][0] and mid[0] > means["high (ρ > 3.5)"][0]
        ok = abs(o["rho"] - PAPER["rho_opt"]) <= (o["rho_ci"] or 0) + 0.2 * PAPER["rho_opt"]
        row("inner-vestibule density at the optimum", "ρ ≈ 2.5 p/m²; low (≈1) and high (≈4) both give less flow",
            f"1-door optimum ρ = {_fmt(o['rho'], o['rho_ci'])} p/m²{t2}; runs of 1-door d = {d_fd:g} by ρ: "
            f"{fd or 'none'}" + ("" if shape is not None else " (not all three ρ ranges reached)"),
            ok and (shape is not False))
    else:
        row("inner-vestibule density at the optimum", "ρ ≈ 2.5 p/m²; low (≈1) and high (≈4) both give less flow",
            "n/a", None)

    # 1-door blocking at d = 4.
    pb = sorted((p for p in select(points, layout="one-door", d=4.0, v_d=vd, n_agents=n)
                 if p.get("p_exit") is not None), key=lambda p: p["w"])
    le6 = [p for p in pb if p["w"] <= 6]
    gt6 = [p for p in pb if p["w"] > 6]
    if le6 and gt6:
        pv_min = min(p["p_vestibule"] for p in le6)
        pe_max = max(p["p_exit"] for p in le6)
        jump = gt6[0]["p_exit"] - le6[-1]["p_exit"]
        row("1-door blocking, d = 4", "vestibule-door BC high for w ≤ 6; exit-door BC < 0.2 there and jumps at w = 7",
            f"w ≤ 6: P_vestibule ≥ {pv_min:.2f}, P_exit ≤ {pe_max:.2f}; P_exit {le6[-1]['p_exit']:.2f} (w = "
            f"{le6[-1]['w']:g}) → {gt6[0]['p_exit']:.2f} (w = {gt6[0]['w']:g})",
            pv_min >= 0.5 and pe_max < 0.2 and jump >= 0.2)
    else:
        row("1-door blocking, d = 4", "vestibule-door BC high for w ≤ 6; exit-door BC < 0.2 there and jumps at w = 7",
            "n/a (needs d = 4 and w on both sides of 6)", None)

    # Overlap.
    o1 = [p for p in select(points, layout="one-door", v_d=vd, n_agents=n) if p.get("overlap") is not None]
    o2 = [p for p in select(points, layout="two-door", v_d=vd, n_agents=n) if p.get("overlap") is not None]
    if b and b.get("overlap") is not None and o1 and o2:
        below = sum(p["overlap"] < b["overlap"] for p in o1 + o2)
        common = [(p, q) for p in o2 for q in o1 if _eq1(p["d"], q["d"]) and _eq1(p["w"], q["w"])]
        two_lt = sum(p["overlap"] < q["overlap"] for p, q in common)

        def slope(ps):
            fit = _linfit([p["w"] for p in ps], [p["overlap"] for p in ps])
            if fit is None:
                return None
            span = max(p["w"] for p in ps) - min(p["w"] for p in ps)
            mean = sum(p["overlap"] for p in ps) / len(ps)
            return fit * span / mean if mean else None  # relative change over the w range

        s1, s2 = slope(o1), slope(o2)
        ok = (below == len(o1 + o2) and common and two_lt == len(common) and s2 is not None and s2 < 0
              and s1 is not None and abs(s1) < 0.25)
        row("overlap", "every vestibule below no vestibule; 2-doors below 1-door; 2-doors falls with w, 1-door flat",
            f"{below}/{len(o1 + o2)} vestibule points below none ({b['overlap']:.4f} m); 2-doors below 1-door at "
            f"{two_lt}/{len(common)} common (d, w); relative change over the w range: 2-doors "
            f"{_pct(s2)}, 1-door {_pct(s1)}", bool(ok))
    else:
        row("overlap", "every vestibule below no vestibule; 2-doors below 1-door; 2-doors falls with w, 1-door flat",
            "n/a", None)

    # J ∝ w^m without vestibule.
    q = sorted((p for p in select(points, layout="none", v_d=vd, n_agents=n) if p["w"] < 7 and p.get("J")),
               key=lambda p: p["w"])
    fit = loglog_fit([p["w"] for p in q], [p["J"] for p in q])
    out["fit"] = fit
    if fit:
        m, _, se = fit
        row(f"no vestibule, flow vs door width, v_d = {vd:g}, w < 7", "J ∝ w^m, m ≈ 2.1",
            f"m = {_fmt(m, se)} (fit of {len(q)} widths " + ", ".join(format(p["w"], "g") for p in q) + ")",
            abs(m - PAPER["m"]) <= max(2 * (se or 0), TOL * PAPER["m"]))
    else:
        row(f"no vestibule, flow vs door width, v_d = {vd:g}, w < 7", "J ∝ w^m, m ≈ 2.1", "n/a (need ≥ 2 widths)",
            None)

    # N = 600.
    nl = plan.n_large
    o1l = next((o for o in out["optima"] if o["layout"] == "one-door" and o["v_d"] == vd and o["n"] == nl), None)
    o2l = next((o for o in out["optima"] if o["layout"] == "two-door" and o["v_d"] == vd and o["n"] == nl), None)
    bl = base(vd, nl)
    if plan.seeds_large and o1l and o2l and o1l["best"] and o2l["best"] and bl and bl.get("J"):
        j1, j2 = o1l["best"], o2l["best"]
        row(f"N = {nl}", "vestibules still raise J; 2-doors above 1-door",
            f"best 1-door {_fmt(j1['J'], j1['J_ci'])} (d = {j1['d']:g}, w = {j1['w']:g}), best 2-doors "
            f"{_fmt(j2['J'], j2['J_ci'])} (d = {j2['d']:g}, w = {j2['w']:g}), none {_fmt(bl['J'], bl['J_ci'])}",
            j1["J"] > bl["J"] and j2["J"] > bl["J"] and j2["J"] > j1["J"])
    else:
        row(f"N = {nl}", "vestibules still raise J; 2-doors above 1-door", "n/a", None)
    return out


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:+.0f} %"


def _eq1(a: Any, b: Any) -> bool:
    if a is None or b is None:
        return a is b
    return abs(float(a) - float(b)) <= 1e-9


def _eq2(a: tuple, b: tuple) -> bool:
    return _eq1(a[0], b[0]) and _eq1(a[1], b[1])


def _linfit(xs: Sequence[float], ys: Sequence[float]) -> float | None:
    n = len(xs)
    if n < 2:
        return None
    mx, my = sum(xs) / n, sum(ys) / n
    sxx = sum((x - mx) ** 2 for x in xs)
    return None if sxx <= 0 else sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx


# ------------------------------------------------------------------------------ outputs
def figure_files(plan: Plan) -> list[str]:
    names = [f"flow_vs_w_{lay}_vd{v:g}.png" for lay in ("one-door", "two-door") for v in plan.v_d]
    names += ["fundamental_one-door.png", "fundamental_two-door.png", "blocking_one-door.png",
              "blocking_two-door.png", "overlap_vs_w.png", "flow_vs_door_width_none.png"]
    if plan.seeds_large and plan.n_large:
        names.append(f"flow_vs_w_N{plan.n_large}.png")
    return names


def make_figures(plan: Plan, points: list[dict], rows: list[dict], out: Path) -> list[Path]:
    """Write the figures; returns their paths."""
    from . import figures as F

    vd, n = plan.main_vd, plan.n
    paths = []
    for lay in ("one-door", "two-door"):
        for v in plan.v_d:
            paths.append(F.flow_vs_w(points, lay, v, n, out / f"flow_vs_w_{lay}_vd{v:g}.png"))
    d1 = [4.0] if 4.0 in plan.d else plan.d[:1]
    paths.append(F.fundamental_diagram(points, rows, "one-door", d1, vd, n, out / "fundamental_one-door.png"))
    paths.append(F.fundamental_diagram(points, rows, "two-door", plan.d, vd, n, out / "fundamental_two-door.png"))
    paths.append(F.blocking_vs_w(points, "one-door", d1, vd, n, out / "blocking_one-door.png"))
    d2 = [d for d in (3.0, 5.0) if d in plan.d] or plan.d[:2]
    paths.append(F.blocking_vs_w(points, "two-door", d2, vd, n, out / "blocking_two-door.png"))
    paths.append(F.overlap_vs_w(points, vd, n, out / "overlap_vs_w.png"))
    fit_vd = vd if vd in plan.none_vd else plan.none_vd[-1]
    paths.append(F.flow_vs_door_width(points, n, fit_vd, 7.0, out / "flow_vs_door_width_none.png")[0])
    if plan.seeds_large and plan.n_large:
        paths.append(F.flow_vs_w_large(points, plan.n_large, vd, out / f"flow_vs_w_N{plan.n_large}.png"))
    return paths


def write_report(plan: Plan, result: dict, points: list[dict], rows: list[dict], figures: Sequence[Path],
                 out: Path, *, command: str, wall_time_s: float, sweep_line: str) -> Path:
    """Write ``REPORT.md`` atomically; returns its path."""
    from ...runs.sweep import engine_source_hash, engine_version

    dts = sorted({r["dt"] for r in rows})
    ok = [r for r in rows if r["status"] == "ok"]
    unfinished = sum(1 for r in ok if not r["finished"])
    errors = len(rows) - len(ok)
    compute = sum(r["wall_time_s"] or 0.0 for r in rows)
    lines = [
        f"# Reproduction report: closed vestibules ({plan.name})",
        "",
        f"- Generated {_dt.datetime.now().isoformat(timespec='seconds')} by `{command}`",
        *_reading_lines(plan),
        f"- Engine {engine_version()} (source {engine_source_hash()}), dt = {', '.join(f'{x:g}' for x in dts)} s, "
        f"time limit {plan.time_limit:g} s (N = {plan.n_large}: {plan.time_limit_large:g} s)",
        _validation_line(rows),
        f"- N = {plan.n}: {plan.seeds} seeds per point (seeds {plan.seed_base}–{plan.seed_base + plan.seeds - 1}); "
        f"d ∈ {{{', '.join(f'{x:g}' for x in plan.d)}}}, 1-door w ∈ {{{', '.join(f'{x:g}' for x in plan.w_one)}}}, "
        f"2-doors w ∈ {{{', '.join(f'{x:g}' for x in plan.w_two)}}}, v_d ∈ {{{', '.join(f'{x:g}' for x in plan.v_d)}}}; "
        f"no vestibule exit widths {{{', '.join(f'{x:g}' for x in plan.none_w)}}} at v_d "
        f"{{{', '.join(f'{x:g}' for x in plan.none_vd)}}}",
        f"- N = {plan.n_large}: {plan.seeds_large} seeds per point; d ∈ {{{', '.join(f'{x:g}' for x in plan.d_large)}}}, "
        f"w ∈ {{{', '.join(f'{x:g}' for x in plan.w_large)}}}, v_d = {plan.main_vd:g}"
        if plan.seeds_large else "- N = 600 part skipped",
        f"- {len(rows)} runs ({unfinished} hit the time limit, {errors} simulation errors); compute "
        f"{compute / 60:.1f} min summed over runs; this invocation took {wall_time_s / 60:.1f} min wall time",
        f"- Sweep: {sweep_line}",
        f"- Engine source revisions in these rows: {', '.join(sorted({str(r.get('engine_source')) for r in rows}))} "
        "(one expected; several mean the engine changed between resumed runs without a version bump)",
        "",
        "Uncertainties are 95 % t confidence intervals of the mean over seeds. A number *agrees* when the paper's "
        f"value lies within our interval widened by {100 * TOL:.0f} % of the paper's value (the paper's numbers are "
        "read off its plots); an optimum agrees when that holds for J and the paper's (d, w) is among the points "
        "whose interval overlaps our optimum's. Thresholds for the qualitative rows: \"high\" blocking ≥ 0.5, a "
        "\"jump\" ≥ 0.2, \"flat\" overlap changes < 25 % over the w range, ρ at the optimum within 20 % of 2.5.",
        "",
        "## SPEC §6 targets",
        "",
        "| quantity | paper | ours | agrees |",
        "| --- | --- | --- | --- |",
    ]
    for r in result["rows"]:
        lines.append(f"| {r['quantity']} | {r['paper']} | {r['ours']} | {r['agrees']} |")
    lines += ["", "## Grid-search optimum per layout", "",
              "| layout | v_d [m/s] | N | seeds/point | best (d, w) | J [p/s] | no vestibule J | points within CI | paper |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for o in result["optima"]:
        b, bb = o["best"], o["base"]
        paper = "n/a"
        if o["v_d"] == 6.0 and o["n"] == 200:
            pd_, pw, pj = PAPER[o["layout"]]
            paper = f"d = {pd_:g}, w = {pw:g}, J ≈ {pj:g}"
        best = "none eligible" if b is None else f"({b['d']:g}, {b['w']:g})"
        j = "n/a" if b is None else _fmt(b["J"], b["J_ci"])
        cont = ", ".join(f"({d:g}, {w:g})" for d, w in o["contenders"][:6]) + (" …" if len(o["contenders"]) > 6 else "")
        seeds = "–".join(str(s) for s in sorted({o["seeds"][0], o["seeds"][-1]})) if o["seeds"] else "-"
        lines.append(f"| {o['layout']} | {o['v_d']:g} | {o['n']} | {seeds} | {best} | {j} | "
                     f"{_fmt(bb['J'], bb['J_ci']) if bb else 'n/a'} | {cont or '-'} | {paper} |")
    lines += ["", "## Figures", ""]
    for p in figures:
        lines.append(f"![{p.stem}]({p.name})")
    lines += ["", "## All points (v_d, N, layout, d, w: mean J ± 95 % CI, ρ, overlap, blocking)", "", "```"]
    from ...runs.stats import format_table

    lines.append(format_table(points, limit=10_000))
    lines += ["```", ""]
    path = out / "REPORT.md"
    atomic_write_text(path, "\n".join(lines))
    return path


def estimate_cost(plan: Plan, out: str | Path, fraction: float, *, executor: Any = None, workers: int | None = None,
                  allow_mixed: bool = False, progress: bool = True) -> dict:
    """Run a seeded random ``fraction`` of the plan's runs (per crowd size) into ``out/runs.sqlite``
    and extrapolate the cost of the whole plan from their wall times.

    The sampled runs stay in the store, so a later ``reproduce`` skips them. Writes
    ``out/estimate.json`` and returns its content: per crowd size the runs planned and sampled, the
    mean core-seconds and agent-steps per run; the total core-hours and the wall time on
    ``workers`` processes (default: all cores).
    """
    import random

    from ...runs.executors import LocalExecutor
    from ...runs.store import ResultStore
    from ...runs.sweep import run_sweep

    if not (isinstance(fraction, (int, float)) and 0.0 < fraction <= 1.0):
        raise ValueError(f"estimate fraction must be in (0, 1], got {fraction!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tasks = plan_tasks(plan)
    rng = random.Random(plan.seed_base)
    groups: dict[int, list] = {}
    for t in tasks:
        groups.setdefault(t.n_agents, []).append(t)
    sample = {n: rng.sample(g, max(1, round(fraction * len(g)))) for n, g in sorted(groups.items())}
    with ResultStore(out / "runs.sqlite", allow_mixed=allow_mixed) as store:
        run_sweep([t for g in sample.values() for t in g], store, executor or LocalExecutor(), progress=progress,
                  desc=f"estimate {plan.name}")
        rows = {r["key"]: r for r in store.rows()}
    workers = workers or os.cpu_count() or 1
    res: dict[str, Any] = {"plan": plan.name, "fraction": fraction, "runs": len(tasks), "workers": workers,
                           "by_n": {}}
    core_s = 0.0
    for n, g in sample.items():
        got = [rows[t.key] for t in g if t.key in rows and rows[t.key].get("wall_time_s") is not None]
        if not got:
            continue
        mean_s = sum(r["wall_time_s"] for r in got) / len(got)
        steps = [r["agent_steps"] for r in got if r.get("agent_steps")]
        res["by_n"][str(n)] = {"planned": len(groups[n]), "sampled": len(got), "mean_core_s": mean_s,
                               "mean_agent_steps": sum(steps) / len(steps) if steps else None}
        core_s += mean_s * len(groups[n])
    res["core_hours"] = core_s / 3600.0
    res["wall_minutes"] = core_s / workers / 60.0
    path = out / "estimate.json"
    atomic_write_json(path, res)
    return res


def reproduce(plan: Plan, out: str | Path, *, executor: Any = None, allow_mixed: bool = False,
              progress: bool = True, command: str = "evacgym reproduce", run: bool = True) -> dict:
    """Run (or resume) the plan's sweeps into ``out/runs.sqlite``, then write figures and REPORT.md.

    With ``run=False`` nothing is simulated: the figures and report use the runs already in the store
    (e.g. of an interrupted sweep; points then have fewer seeds).

    Returns ``{"report": path, "figures": [paths], "result": analysis, "sweep": SweepReport}``.
    """
    from ...runs.executors import LocalExecutor
    from ...runs.stats import aggregate
    from ...runs.store import ResultStore
    from ...runs.sweep import SweepReport, run_sweep

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    tasks = plan_tasks(plan)
    with ResultStore(out / "runs.sqlite", allow_mixed=allow_mixed) as store:
        done = store.done_keys()
        todo = sum(1 for t in tasks if t.key not in done)
        print(f"reproduce ({plan.name}): {len(tasks)} runs, {len(tasks) - todo} already in {out / 'runs.sqlite'}, "
              f"{todo} to run", file=sys.stderr)
        if run:
            rep = run_sweep(tasks, store, executor or LocalExecutor(), progress=progress,
                            desc=f"reproduce {plan.name}")
        else:
            store.check_tasks(tasks)
            rep = SweepReport(total=len(tasks), skipped=len(tasks) - todo, failed=todo)
        keys = {t.key for t in tasks}
        rows = [r for r in store.rows() if r["key"] in keys]
    line = rep.line() if run else (f"report only: {len(tasks) - todo} of {len(tasks)} planned runs are in the "
                                   f"store")
    print(line, file=sys.stderr)
    points = aggregate(rows)
    print("reproduce: figures and report", file=sys.stderr)
    figs = make_figures(plan, points, rows, out)
    result = analyse(plan, points, rows)
    report = write_report(plan, result, points, rows, figs, out, command=command,
                          wall_time_s=time.perf_counter() - t0, sweep_line=line)
    return {"report": report, "figures": figs, "result": result, "sweep": rep}


# ----------------------------------------------------------------------------------- CLI
def add_arguments(p: argparse.ArgumentParser) -> None:
    m = p.add_mutually_exclusive_group()
    m.add_argument("--quick", action="store_true", help="coarse grid, 3 seeds per point (default)")
    m.add_argument("--full", action="store_true", help="the paper's grid with 30 seeds per point")
    p.add_argument("--out", required=True, help="output folder (store, figures, REPORT.md)")
    p.add_argument("--workers", type=int, default=None, help="local worker processes (default all cores; 0 = serial)")
    p.add_argument("--scheduler", help="Dask scheduler address (tcp://host:port) or 'local'")
    p.add_argument("--allow-mixed", dest="allow_mixed", action="store_true",
                   help="accept a store holding runs of another engine version or dt")
    p.add_argument("--no-progress", dest="no_progress", action="store_true", help="no progress bar")
    p.add_argument("--report-only", dest="report_only", action="store_true",
                   help="run nothing: write figures and report from the runs already in the store")
    p.add_argument("--estimate", type=float, metavar="FRACTION",
                   help="run only a random FRACTION of the plan (kept in the store) and print the estimated "
                        "cost of the whole plan")
    o = p.add_argument_group("overrides of the preset (e.g. to shrink a test)")
    o.add_argument("--d", help="vestibule widths, e.g. '2,4' or '2:5'")
    o.add_argument("--w", help="vestibule door widths for both layouts")
    o.add_argument("--w-one", dest="w_one", help="1-door widths")
    o.add_argument("--w-two", dest="w_two", help="2-doors total widths")
    o.add_argument("--vd", help="desired speeds for the J(w) figures (the report uses 6 when present)")
    o.add_argument("--seeds", type=int, help="seeds per point (N = --n)")
    o.add_argument("--seed-base", dest="seed_base", type=int, help="first seed (default 0)")
    o.add_argument("--n", type=int, help="agents (default 200)")
    o.add_argument("--none-w", dest="none_w", help="exit widths of the no-vestibule J(w) figure")
    o.add_argument("--none-vd", dest="none_vd", help="desired speeds of the no-vestibule J(w) figure")
    o.add_argument("--n-large", dest="n_large", type=int, help="agents of the large-crowd figure (default 600)")
    o.add_argument("--seeds-large", dest="seeds_large", type=int, help="seeds per point at --n-large (0 skips it)")
    o.add_argument("--d-large", dest="d_large", help="vestibule widths at --n-large")
    o.add_argument("--w-large", dest="w_large", help="door widths at --n-large")
    o.add_argument("--dt", type=step_arg(), help="time step [s], dividing the 0.5 s sample interval "
                                                 "(default: the engine's default)")
    o.add_argument("--reading", help="run under a named reading of the paper's unstated choices "
                                     "(evacgym.sfm.readings: spec, paper-literal, exit-slip, or a JSON file)")
    o.add_argument("--time-limit", dest="time_limit", type=float, help="simulated time limit [s] (default 300)")
    o.add_argument("--time-limit-large", dest="time_limit_large", type=float,
                   help="time limit at --n-large [s] (default 600)")


def plan_from_args(args: argparse.Namespace) -> Plan:
    from ...runs.sweep import parse_values

    plan = replace(PRESETS["full" if args.full else "quick"])
    lists = {"d": "d", "w_one": "w_one", "w_two": "w_two", "v_d": "vd", "none_w": "none_w", "none_vd": "none_vd",
             "d_large": "d_large", "w_large": "w_large"}
    ch: dict[str, Any] = {}
    if args.w is not None:
        ch["w_one"] = ch["w_two"] = parse_values("w", args.w)
    for field_, arg in lists.items():
        v = getattr(args, arg)
        if v is not None:
            ch[field_] = parse_values(arg, v)
    if getattr(args, "reading", None) is not None:
        from ...sfm.readings import get_reading

        get_reading(args.reading)  # unknown names fail here, before any run
        ch["reading"] = args.reading
    for field_ in ("seeds", "seed_base", "n", "n_large", "seeds_large", "dt", "time_limit", "time_limit_large"):
        v = getattr(args, field_)
        if v is not None:
            ch[field_] = v
    if ch.get("seeds", 1) < 1:
        raise ValueError(f"seeds must be >= 1, got {ch['seeds']!r}")
    if ch.get("seeds_large", 0) < 0:
        raise ValueError(f"seeds_large must be >= 0, got {ch['seeds_large']!r}")
    if ch.get("seed_base", 0) < 0:
        raise ValueError(f"seed_base must be >= 0, got {ch['seed_base']!r}")
    plan = replace(plan, **ch)
    if plan.main_vd not in plan.v_d:
        plan = replace(plan, main_vd=max(plan.v_d))
    return plan


def _command(args: argparse.Namespace) -> str:
    """The command line that ``args`` came from (for the report)."""
    parts = ["evacgym", "reproduce", "--full" if args.full else "--quick"]
    for k, v in sorted(vars(args).items()):
        if k.startswith("_") or k in ("command", "quick", "full") or v is None or v is False:
            continue
        flag = "--" + k.replace("_", "-")
        parts += [flag] if v is True else [flag, shlex.quote(str(v))]
    return " ".join(parts)


def run(args: argparse.Namespace) -> int:
    from ...runs.executors import make_executor

    from ..._fileio import check_link, check_writable

    plan = plan_from_args(args)
    out = Path(args.out)
    # the outputs before any run: the store (not through a link out of --out) and the report
    check_link(out / "runs.sqlite", "store")
    check_writable(out / ("estimate.json" if args.estimate is not None else "REPORT.md"), "--out")
    executor = make_executor(args.workers, args.scheduler)
    cmd = _command(args)
    if args.estimate is not None:
        est = estimate_cost(plan, args.out, args.estimate, executor=executor, workers=args.workers or None,
                            allow_mixed=args.allow_mixed, progress=not args.no_progress)
        for n, g in est["by_n"].items():
            print(f"  N = {n}: {g['planned']} runs planned, {g['sampled']} sampled, "
                  f"{g['mean_core_s']:.2f} core-s per run")
        print(f"reproduce {plan.name}: {est['runs']} runs ≈ {est['core_hours']:.2f} core-hours, "
              f"≈ {est['wall_minutes']:.1f} min on {est['workers']} workers; "
              f"wrote {Path(args.out) / 'estimate.json'}")
        return 0
    try:
        res = reproduce(plan, args.out, executor=executor, allow_mixed=args.allow_mixed,
                        progress=not args.no_progress, command=cmd, run=not args.report_only)
    except KeyboardInterrupt:
        print(f"interrupted: finished runs are safe in {Path(args.out) / 'runs.sqlite'}; re-run to resume",
              file=sys.stderr)
        return 130
    print(f"wrote {res['report']} and {len(res['figures'])} figures to {args.out}")
    for r in res["result"]["rows"]:
        print(f"  [{r['agrees']:>3}] {r['quantity']}: {r['ours']}")
    if args.report_only:
        missing = res["sweep"].failed
        if missing:
            print(f"  ({missing} runs of the plan are not in the store yet)")
        return 0
    return 0 if res["sweep"].complete else 1
