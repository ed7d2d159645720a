"""The comparison with the paper: aggregated sweep points in, report rows out.

:data:`STATEMENTS` lists every statement the report checks, each with a stable id: first one per
line of the SPEC §6 table (:data:`SPEC_IDS`), then the statements of the paper's Results that
SPEC §6 does not tabulate (the v_d = 3 curves, the 2-doors peaks at d = 4 and 5, the d = 3 plateau,
"one door of w beats two doors of w/2", w rather than d dominating the 1-door flow). A statement
names the grid points it needs (``needs``): a plan without them gets the row "not measured in this
plan" instead of a guess. :func:`analyse` is pure (no files, no prints): it finds the grid-search
optimum of every layout, v_d and crowd size, then checks each statement (``_check_*``, each
returning ``(ours, agrees)``). The markdown around the rows is :mod:`evacgym.studies.reproduce.report`'s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

from .config import Plan

__all__ = ["PAPER", "TOL", "PAPER_VD", "NOT_MEASURED", "STATEMENTS", "SPEC_IDS", "Statement", "analyse",
           "paper_optimum", "paper_peaks"]

#: Paper values (SPEC §6) used by the report: the no-vestibule flow J [p/s] at v_d = 6 m/s, the best
#: flow with each vestibule [p/s] (at the family's ``paper_optimum`` (d, w)), the inner-vestibule
#: density at the optimum [p/m²] and the exponent m of J ∝ w^m.
PAPER = {"J_none": 6.5, "J_one": 11.0, "J_two": 11.0, "rho_opt": 2.5, "m": 2.1}
#: Relative tolerance for numbers read off the paper's plots.
TOL = 0.10
#: The desired speed [m/s] of the paper's quantitative statements (SPEC §6).
PAPER_VD = 6.0
#: The ``agrees`` value of a statement whose grid points the plan does not have.
NOT_MEASURED = "not measured in this plan"
#: The ``ours`` text of a measurable statement whose runs are not in the store (yet).
NO_DATA = "n/a (its runs are not in the store yet)"


def layouts() -> tuple[str, str, str]:
    """The registry names of the bare room, the 1-door and the 2-doors vestibule (imported here,
    not at module level: the engine package compiles on import)."""
    from ...sfm.paper_families import BARE_ROOM, ONE_DOOR, TWO_DOOR

    return BARE_ROOM.name, ONE_DOOR.name, TWO_DOOR.name


def paper_optimum(layout: str) -> tuple[float, float, float]:
    """The paper's optimum ``(d, w, J)`` of a vestibule layout (lengths in agent diameters, J in p/s)."""
    from ...sfm.families import get_family

    _, one, _ = layouts()
    opt = get_family(layout).paper_optimum
    return opt["d"], opt["w"], PAPER["J_one" if layout == one else "J_two"]


def paper_peaks(layout: str, v_d: float) -> list[tuple[float, float, float | None]]:
    """The peaks ``(d, w, J)`` [agent diameters, p/s; J None where the paper gives no number] the
    paper gives on its J-vs-w figure of ``layout`` at ``v_d`` [m/s] (empty where it gives none):
    1-door w = 6 at d = 4, v_d = 6 (J ≈ 11); 2-doors w = 8 at d = 4 (J ≈ 11 at v_d = 6) and around
    w = 8 at d = 5, at v_d = 6 and 3 (paper §3.1–3.2)."""
    _, one, two = layouts()
    at6 = _near(v_d, PAPER_VD)
    if layout == one:
        d, w, j = paper_optimum(one)
        return [(d, w, j)] if at6 else []
    if layout == two and (at6 or _near(v_d, 3.0)):
        d, w, j = paper_optimum(two)
        return [(d, w, j if at6 else None), (5.0, w, None)]
    return []


def _near(a: Any, b: Any) -> bool:
    return a is not None and b is not None and abs(float(a) - float(b)) <= 1e-9


def _fmt(v: float | None, ci: float | None = None, p: int = 2) -> str:
    if v is None:
        return "n/a"
    return f"{v:.{p}f}" + (f" ± {ci:.{p}f}" if ci else "")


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


def _close(x: float | None, ci: float | None, target: float) -> bool:
    return x is not None and abs(x - target) <= (ci or 0.0) + TOL * abs(target)


def _ci(p: Mapping[str, Any], name: str = "J") -> float:
    return float(p.get(f"{name}_ci") or 0.0)


def _above(p: Mapping[str, Any], base: Mapping[str, Any]) -> bool:
    """``p``'s J clearly above ``base``'s: the two 95 % intervals do not overlap."""
    return p["J"] - _ci(p) > base["J"] + _ci(base)


def _ws(ps: Sequence[Mapping[str, Any]]) -> str:
    return ", ".join(format(p["w"], "g") for p in ps)


@dataclass
class _Ctx:
    """What every check reads: the plan, the points and runs, the optima, the no-vestibule baseline."""

    plan: Plan
    points: list[dict]
    rows: list[dict]
    optima: list[dict] = field(default_factory=list)

    #: every SPEC §6 number is at v_d = 6 m/s (a plan without it does not measure them)
    vd: float = PAPER_VD

    @property
    def n(self) -> int:
        return self.plan.n

    def select(self, **kw: Any) -> list:
        from .figures import select

        return select(self.points, **kw)

    def base(self, v: float | None = None, nn: int | None = None) -> Mapping | None:
        """The no-vestibule point (w = 4) at ``v`` (default v_d) and ``nn`` agents (default N)."""
        none, _, _ = layouts()
        v = self.vd if v is None else v
        nn = self.n if nn is None else nn
        b = next(iter(self.select(layout=none, w=4.0, v_d=v, n_agents=nn)), None)
        return b if b is not None and b.get("J") is not None else None

    def base_j(self, v: float | None = None) -> tuple[float | None, float | None]:
        b = self.base(v)
        return (b["J"], b["J_ci"]) if b else (None, None)

    def curve(self, layout: str, d: float, v: float | None = None) -> list[Mapping]:
        """The points of one J-vs-w curve (``layout``, ``d``, ``v`` default v_d, N) with a J, by w."""
        v = self.vd if v is None else v
        return sorted((p for p in self.select(layout=layout, d=d, v_d=v, n_agents=self.n) if p.get("J") is not None),
                      key=lambda p: p["w"])

    def optimum(self, layout: str, n: int | None = None) -> dict | None:
        nn = self.n if n is None else n
        return next((o for o in self.optima if o["layout"] == layout and o["v_d"] == self.vd and o["n"] == nn), None)


def _optima(c: _Ctx) -> list[dict]:
    """Grid-search optimum of every vestibule layout, v_d and crowd size in the plan."""
    from ...runs.grid_search import best_point

    _, one, two = layouts()
    plan, out = c.plan, []
    for layout in (one, two):
        for v in plan.v_d:
            for nn in sorted({plan.n, plan.n_large} if plan.seeds_large else {plan.n}):
                ps = c.select(layout=layout, v_d=v, n_agents=nn)
                if not ps:
                    continue
                best, cont = best_point(ps)
                out.append({"layout": layout, "v_d": v, "n": nn, "best": best, "contenders": cont,
                            "base": c.base(v, nn), "seeds": sorted({p["n_runs"] for p in ps})})
    return out


def curve_peak(ps: Sequence[Mapping[str, Any]]) -> tuple[dict | None, list[float]]:
    """The peak of one J-vs-w curve: its point of highest mean J and the widths w whose 95 %
    interval overlaps the peak's (the grid-search rule, :func:`evacgym.runs.grid_search.best_point`)."""
    from ...runs.grid_search import best_point

    best, cont = best_point(ps)
    return best, sorted(w for _, w in cont)


def _peak_text(best: Mapping | None, ties: Sequence[float]) -> str:
    if best is None:
        return "no eligible point"
    return (f"peak at w = {best['w']:g} (J = {_fmt(best['J'], best['J_ci'])}; w within its CI: "
            f"{', '.join(format(w, 'g') for w in ties)})")


# --- the SPEC §6 rows ---------------------------------------------------------------------------

def _check_flow_none(c: _Ctx) -> tuple[str, bool | None]:
    jn, jn_ci = c.base_j()
    if jn is None:
        return NO_DATA, None
    return _fmt(jn, jn_ci) + " p/s", _close(jn, jn_ci, PAPER["J_none"])


def _check_optimum(c: _Ctx, layout: str) -> tuple[str, bool | None]:
    jn, _ = c.base_j()
    pd_, pw, pj = paper_optimum(layout)
    opt = c.optimum(layout)
    best = opt["best"] if opt else None
    if best is None:
        return ("n/a (no eligible point)" if opt else NO_DATA), None
    gain = f"; {best['J'] - jn:+.2f} p/s ({100 * (best['J'] / jn - 1):+.0f} %) over none" if jn else ""
    in_cont = any(_eq2(x, (pd_, pw)) for x in opt["contenders"])
    txt = (f"d = {best['d']:g}, w = {best['w']:g}, J = {_fmt(best['J'], best['J_ci'])} p/s{gain}; "
           f"paper's (d, w) {'within' if in_cont else 'outside'} our optimum's CI "
           f"({len(opt['contenders'])} point(s) tie)")
    return txt, in_cont and _close(best["J"], best["J_ci"], pj)


def _check_one_door_extremes(c: _Ctx, v: float) -> tuple[str, bool | None]:
    _, one, _ = layouts()
    b = c.base(v)
    ps = [p for p in c.select(layout=one, v_d=v, n_agents=c.n) if p.get("J") is not None]
    small = [p for p in ps if p["w"] <= 4]
    big = [p for p in ps if p["w"] > 10]
    if not (b and small and big):
        return NO_DATA, None
    jn, jn_ci = b["J"], b["J_ci"]

    def ok(p):
        return p["J"] <= jn + max(TOL * jn, (p["J_ci"] or 0) + (jn_ci or 0))

    parts = []
    for name, grp in (("w ≤ 4", small), ("w > 10", big)):
        top = max(grp, key=lambda p: p["J"])
        parts.append(f"{name}: max J = {_fmt(top['J'], top['J_ci'])} (d = {top['d']:g}, w = {top['w']:g})")
    return "; ".join(parts) + f"; none {_fmt(jn, jn_ci)}", all(ok(p) for p in small + big)


def _check_two_door_d2(c: _Ctx) -> tuple[str, bool | None]:
    _, _, two = layouts()
    jn, jn_ci = c.base_j()
    ps2 = c.curve(two, 2.0)
    if not (ps2 and jn is not None):
        return NO_DATA, None
    top = max(ps2, key=lambda p: p["J"])
    rho_max = max((p["rho"] for p in ps2 if p.get("rho") is not None), default=None)
    return (f"max J = {_fmt(top['J'], top['J_ci'])} at w = {top['w']:g} (none {_fmt(jn, jn_ci)}); "
            f"max ρ = {_fmt(rho_max)} p/m²", all(p["J"] < jn for p in ps2) and rho_max is not None and rho_max < 1)


def _check_density(c: _Ctx) -> tuple[str, bool | None]:
    """Density at the 1-door optimum and the fundamental diagram of its d (runs binned by ρ)."""
    _, one, two = layouts()
    opt1, opt2 = c.optimum(one), c.optimum(two)
    if not (opt1 and opt1["best"] and opt1["best"].get("rho") is not None):
        return NO_DATA, None
    o = opt1["best"]
    d_fd = o["d"]
    runs = [r for r in c.rows if r["layout"] == one and _eq1(r["d"], d_fd) and _eq1(r["v_d"], c.vd)
            and r["n_agents"] == c.n and r.get("flow") is not None and r.get("mean_inner_density") is not None]
    bins = {"low (ρ < 1.5)": [r["flow"] for r in runs if r["mean_inner_density"] < 1.5],
            "mid (1.5–3.5)": [r["flow"] for r in runs if 1.5 <= r["mean_inner_density"] <= 3.5],
            "high (ρ > 3.5)": [r["flow"] for r in runs if r["mean_inner_density"] > 3.5]}
    means = {k: (sum(v) / len(v), len(v)) for k, v in bins.items() if v}
    fd = ", ".join(f"{k}: J = {m:.2f} ({n} runs)" for k, (m, n) in means.items())
    t2 = f"; 2-doors optimum ρ = {_fmt(opt2['best']['rho'], opt2['best']['rho_ci'])}" if opt2 and opt2["best"] else ""
    mid = means.get("mid (1.5–3.5)")
    shape = None
    if mid and len(means) == 3:
        shape = mid[0] > means["low (ρ < 1.5)"][0] and mid[0] > means["high (ρ > 3.5)"][0]
    ok = abs(o["rho"] - PAPER["rho_opt"]) <= (o["rho_ci"] or 0) + 0.2 * PAPER["rho_opt"]
    return (f"1-door optimum ρ = {_fmt(o['rho'], o['rho_ci'])} p/m²{t2}; runs of 1-door d = {d_fd:g} by ρ: "
            f"{fd or 'none'}" + ("" if shape is not None else " (not all three ρ ranges reached)"),
            ok and (shape is not False))


def _check_blocking(c: _Ctx) -> tuple[str, bool | None]:
    _, one, _ = layouts()
    pb = sorted((p for p in c.select(layout=one, d=4.0, v_d=c.vd, n_agents=c.n) if p.get("p_exit") is not None),
                key=lambda p: p["w"])
    le6 = [p for p in pb if p["w"] <= 6]
    gt6 = [p for p in pb if p["w"] > 6]
    if not (le6 and gt6):
        return NO_DATA, None
    pv_min = min(p["p_vestibule"] for p in le6)
    pe_max = max(p["p_exit"] for p in le6)
    jump = gt6[0]["p_exit"] - le6[-1]["p_exit"]
    return (f"w ≤ 6: P_vestibule ≥ {pv_min:.2f}, P_exit ≤ {pe_max:.2f}; P_exit {le6[-1]['p_exit']:.2f} (w = "
            f"{le6[-1]['w']:g}) → {gt6[0]['p_exit']:.2f} (w = {gt6[0]['w']:g})",
            pv_min >= 0.5 and pe_max < 0.2 and jump >= 0.2)


def _check_overlap(c: _Ctx) -> tuple[str, bool | None]:
    _, one, two = layouts()
    b = c.base()
    o1 = [p for p in c.select(layout=one, v_d=c.vd, n_agents=c.n) if p.get("overlap") is not None]
    o2 = [p for p in c.select(layout=two, v_d=c.vd, n_agents=c.n) if p.get("overlap") is not None]
    if not (b and b.get("overlap") is not None and o1 and o2):
        return NO_DATA, None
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
    return (f"{below}/{len(o1 + o2)} vestibule points below none ({b['overlap']:.4f} m); 2-doors below 1-door at "
            f"{two_lt}/{len(common)} common (d, w); relative change over the w range: 2-doors "
            f"{_pct(s2)}, 1-door {_pct(s1)}", bool(ok))


def _power_points(c: _Ctx) -> list[Mapping]:
    none, _, _ = layouts()
    return sorted((p for p in c.select(layout=none, v_d=c.vd, n_agents=c.n) if p["w"] < 7 and p.get("J")),
                  key=lambda p: p["w"])


def _power_fit(c: _Ctx) -> tuple | None:
    """J ∝ w^m without vestibule (w < 7) at v_d = 6: the fit ``(m, b, se)``."""
    from .figures import loglog_fit

    q = _power_points(c)
    return loglog_fit([p["w"] for p in q], [p["J"] for p in q])


def _check_power_law(c: _Ctx) -> tuple[str, bool | None]:
    q, fit = _power_points(c), _power_fit(c)
    if not fit:
        return "n/a (need ≥ 2 widths in the store)", None
    m, _, se = fit
    return (f"m = {_fmt(m, se)} (fit of {len(q)} widths {_ws(q)})",
            abs(m - PAPER["m"]) <= max(2 * (se or 0), TOL * PAPER["m"]))


def _check_large(c: _Ctx) -> tuple[str, bool | None]:
    _, one, two = layouts()
    nl = c.plan.n_large
    o1l, o2l = c.optimum(one, nl), c.optimum(two, nl)
    bl = c.base(c.vd, nl)
    if not (o1l and o2l and o1l["best"] and o2l["best"] and bl):
        return NO_DATA, None
    j1, j2 = o1l["best"], o2l["best"]
    return (f"best 1-door {_fmt(j1['J'], j1['J_ci'])} (d = {j1['d']:g}, w = {j1['w']:g}), best 2-doors "
            f"{_fmt(j2['J'], j2['J_ci'])} (d = {j2['d']:g}, w = {j2['w']:g}), none {_fmt(bl['J'], bl['J_ci'])}",
            j1["J"] > bl["J"] and j2["J"] > bl["J"] and j2["J"] > j1["J"])


# --- the paper's other statements on the J-vs-w figures -----------------------------------------

def _check_two_door_vd3(c: _Ctx, d: float) -> tuple[str, bool | None]:
    """2-doors at v_d = 3: below the bare room for w < 6, the peak at w = 8 above it, falling after."""
    _, _, two = layouts()
    b, ps = c.base(3.0), c.curve(two, d, 3.0)
    small = [p for p in ps if p["w"] < 6]
    p8 = next((p for p in ps if _eq1(p["w"], 8.0)), None)
    after = [p for p in ps if p["w"] > 8]
    if not (b and small and p8 and after):
        return NO_DATA, None
    best, ties = curve_peak(ps)
    below = all(p["J"] < b["J"] for p in small)
    peak8 = any(_eq1(w, 8.0) for w in ties)
    falls = after[-1]["J"] < p8["J"]
    top = max(small, key=lambda p: p["J"])
    return (f"w < 6: max J = {_fmt(top['J'], top['J_ci'])} at w = {top['w']:g} (none {_fmt(b['J'], b['J_ci'])}); "
            f"{_peak_text(best, ties)}; J(8) = {_fmt(p8['J'], p8['J_ci'])}, J({after[-1]['w']:g}) = "
            f"{_fmt(after[-1]['J'], after[-1]['J_ci'])}", below and peak8 and p8["J"] > b["J"] and falls)


def _check_two_door_d4_peak(c: _Ctx) -> tuple[str, bool | None]:
    """2-doors, d = 4, v_d = 6: the peak at w = 8, falling slowly after it, well above the bare room for w > 6."""
    _, _, two = layouts()
    b, ps = c.base(), c.curve(two, 4.0)
    p8 = next((p for p in ps if _eq1(p["w"], 8.0)), None)
    after = [p for p in ps if p["w"] > 8]
    gt6 = [p for p in ps if p["w"] > 6]
    if not (b and p8 and after):
        return NO_DATA, None
    best, ties = curve_peak(ps)
    peak8 = any(_eq1(w, 8.0) for w in ties)
    clear = [p for p in gt6 if _above(p, b)]
    return (f"{_peak_text(best, ties)}; J({after[-1]['w']:g}) = {_fmt(after[-1]['J'], after[-1]['J_ci'])}; "
            f"w > 6 clearly above none ({_fmt(b['J'], b['J_ci'])}) at {len(clear)}/{len(gt6)} widths",
            peak8 and after[-1]["J"] < p8["J"] and len(clear) == len(gt6))


def _check_two_door_d5(c: _Ctx) -> tuple[str, bool | None]:
    """2-doors, d = 5, v_d = 6: a peak around w = 8 well above the bare room, converging to it as w grows."""
    _, _, two = layouts()
    b, ps = c.base(), c.curve(two, 5.0)
    if not (b and len(ps) >= 3 and ps[-1]["w"] >= 10):
        return NO_DATA, None
    best, ties = curve_peak(ps)
    around8 = any(abs(w - 8.0) <= 1.0 + 1e-9 for w in ties)
    last = ps[-1]
    gap_last, gap_peak = last["J"] - b["J"], best["J"] - b["J"]
    converges = abs(gap_last) <= _ci(last) + _ci(b) + TOL * b["J"] and abs(gap_last) < abs(gap_peak)
    return (f"{_peak_text(best, ties)}; none {_fmt(b['J'], b['J_ci'])}; J({last['w']:g}) = "
            f"{_fmt(last['J'], last['J_ci'])} ({gap_last:+.2f} p/s from none)",
            around8 and _above(best, b) and converges)


def _check_two_door_d3(c: _Ctx) -> tuple[str, bool | None]:
    """2-doors, d = 3, v_d = 6: J rises with w to a plateau above the bare room."""
    _, _, two = layouts()
    b, ps = c.base(), c.curve(two, 3.0)
    if not (b and len(ps) >= 3):
        return NO_DATA, None
    first, tail = ps[0], ps[-2:]
    rises = tail[-1]["J"] - _ci(tail[-1]) > first["J"] + _ci(first)
    flat = abs(tail[1]["J"] - tail[0]["J"]) <= _ci(tail[0]) + _ci(tail[1]) + TOL * tail[0]["J"]
    above = all(_above(p, b) for p in tail)
    return (f"J({first['w']:g}) = {_fmt(first['J'], first['J_ci'])} → J({tail[0]['w']:g}) = "
            f"{_fmt(tail[0]['J'], tail[0]['J_ci'])}, J({tail[1]['w']:g}) = {_fmt(tail[1]['J'], tail[1]['J_ci'])}; "
            f"none {_fmt(b['J'], b['J_ci'])}", rises and flat and above)


def _check_one_vs_two(c: _Ctx) -> tuple[str, bool | None]:
    """One door of w beats two doors of w/2: the 1-door curve (d = 4) peaks at a smaller w than the
    2-doors one, and at every common (d, w) with w ≤ 6 the 1-door flow is higher."""
    _, one, two = layouts()
    c1, c2 = c.curve(one, 4.0), c.curve(two, 4.0)
    p1 = [p for p in c.select(layout=one, v_d=c.vd, n_agents=c.n) if p.get("J") is not None and p["w"] <= 6]
    pairs = [(p, q) for p in p1 for q in c.select(layout=two, d=p["d"], w=p["w"], v_d=c.vd, n_agents=c.n)
             if q.get("J") is not None]
    if not (c1 and c2 and pairs):
        return NO_DATA, None
    b1, b2 = curve_peak(c1)[0], curve_peak(c2)[0]
    wins = sum(p["J"] > q["J"] for p, q in pairs)
    return (f"d = 4 peaks: 1-door w = {b1['w']:g}, 2-doors w = {b2['w']:g}; 1-door above 2-doors at {wins}/"
            f"{len(pairs)} common (d, w) with w ≤ 6", b1["w"] < b2["w"] and wins == len(pairs))


def _check_w_dominates(c: _Ctx) -> tuple[str, bool | None]:
    """1-door: J depends on w much more than on d: the mean range of J over d (at fixed w) is below
    the mean range over w (at fixed d)."""
    _, one, _ = layouts()
    ps = [p for p in c.select(layout=one, v_d=c.vd, n_agents=c.n) if p.get("J") is not None]
    ds, ws = sorted({p["d"] for p in ps}), sorted({p["w"] for p in ps})

    def spread(groups):
        rs = [max(g) - min(g) for g in groups if len(g) >= 2]
        return sum(rs) / len(rs) if rs else None

    over_d = spread([[p["J"] for p in ps if _eq1(p["w"], w)] for w in ws])
    over_w = spread([[p["J"] for p in ps if _eq1(p["d"], d)] for d in ds])
    if over_d is None or over_w is None:
        return NO_DATA, None
    return (f"mean range of J over d at fixed w: {over_d:.2f} p/s; over w at fixed d: {over_w:.2f} p/s",
            over_d < over_w)


# --- what each statement needs of the plan ------------------------------------------------------

def _has(vals: Sequence[float], x: float) -> bool:
    return any(_eq1(v, x) for v in vals)


def _missing(*conds: tuple[str, bool]) -> list[str]:
    return [what for what, ok in conds if not ok]


def _v6(p: Plan) -> tuple[str, bool]:
    return "v_d = 6", _has(p.v_d, PAPER_VD)


def _dd(p: Plan, d: float) -> tuple[str, bool]:
    return f"d = {d:g}", _has(p.d, d)


def _w1(p: Plan, w: float) -> tuple[str, bool]:
    return f"1-door w = {w:g}", _has(p.w_one, w)


def _w2(p: Plan, w: float) -> tuple[str, bool]:
    return f"2-doors w = {w:g}", _has(p.w_two, w)


def _needs_two_vd3(p: Plan, d: float) -> list[str]:
    return _missing(("v_d = 3", _has(p.v_d, 3.0)), _dd(p, d), ("2-doors w < 6", any(w < 6 for w in p.w_two)),
                    _w2(p, 8.0), ("2-doors w > 8", any(w > 8 for w in p.w_two)))


@dataclass(frozen=True)
class Statement:
    """One statement the report checks.

    ``id`` is stable (tests and readers refer to it); ``source`` where it is stated (SPEC §6 or
    the paper's section and figure); ``quantity`` and ``paper`` the report's text (``{n_large}``
    is filled from the plan); ``needs(plan)`` the grid points the plan lacks for it (empty:
    measurable); ``check(ctx)`` our value and whether it agrees (``None``: not decidable).
    """

    id: str
    source: str
    quantity: str
    paper: str
    needs: Callable[[Plan], list[str]]
    check: Callable[[_Ctx], tuple[str, bool | None]]


def _statements() -> tuple[Statement, ...]:
    return (
        Statement("flow-none", "SPEC §6", "flow, no vestibule, v_d = 6", "J ≈ 6.5 p/s",
                  lambda p: _missing(("bare room at v_d = 6", _has([*p.v_d, *p.none_vd], PAPER_VD))),
                  _check_flow_none),
        Statement("optimum-1door", "SPEC §6", "best 1-door vestibule, v_d = 6",
                  "d = 4, w = 6, J ≈ 11 p/s (>4 p/s, ~70 % over none)",
                  lambda p: _missing(_v6(p), _dd(p, 4.0), _w1(p, 6.0)), lambda c: _check_optimum(c, layouts()[1])),
        Statement("optimum-2doors", "SPEC §6", "best 2-doors vestibule, v_d = 6", "d = 4, w = 8, J ≈ 11 p/s",
                  lambda p: _missing(_v6(p), _dd(p, 4.0), _w2(p, 8.0)), lambda c: _check_optimum(c, layouts()[2])),
        Statement("1door-extremes", "SPEC §6", "1-door, small w ≤ 4 and large w > 10, v_d = 6",
                  "J ≈ or below the no-vestibule value",
                  lambda p: _missing(_v6(p), ("1-door w ≤ 4", any(w <= 4 for w in p.w_one)),
                                     ("1-door w > 10", any(w > 10 for w in p.w_one))),
                  lambda c: _check_one_door_extremes(c, PAPER_VD)),
        Statement("2doors-d2", "SPEC §6", "2-doors, d = 2", "worse than no vestibule for all w; ρ < 1",
                  lambda p: _missing(_v6(p), _dd(p, 2.0)), _check_two_door_d2),
        Statement("density-optimum", "SPEC §6", "inner-vestibule density at the optimum",
                  "ρ ≈ 2.5 p/m²; low (≈1) and high (≈4) both give less flow",
                  lambda p: _missing(_v6(p), _dd(p, 4.0), _w1(p, 6.0)), _check_density),
        Statement("1door-blocking-d4", "SPEC §6", "1-door blocking, d = 4",
                  "vestibule-door BC high for w ≤ 6; exit-door BC < 0.2 there and jumps at w = 7",
                  lambda p: _missing(_v6(p), _dd(p, 4.0), ("1-door w ≤ 6", any(w <= 6 for w in p.w_one)),
                                     ("1-door w > 6", any(w > 6 for w in p.w_one))), _check_blocking),
        Statement("overlap", "SPEC §6", "overlap",
                  "every vestibule below no vestibule; 2-doors below 1-door; 2-doors falls with w, 1-door flat",
                  lambda p: _missing(_v6(p), ("≥ 2 widths of each vestibule",
                                              len(p.w_one) >= 2 and len(p.w_two) >= 2)),
                  _check_overlap),
        Statement("power-law", "SPEC §6", "no vestibule, flow vs door width, v_d = 6, w < 7", "J ∝ w^m, m ≈ 2.1",
                  lambda p: _missing(("bare room at v_d = 6 (--none-vd)", _has(p.none_vd, PAPER_VD)),
                                     ("≥ 2 bare-room exit widths < 7", sum(w < 7 for w in p.none_w) >= 2)),
                  _check_power_law),
        Statement("large-crowd", "SPEC §6", "N = {n_large}", "vestibules still raise J; 2-doors above 1-door",
                  lambda p: _missing(("a large crowd (--seeds-large > 0)", p.seeds_large > 0 and p.n_large > 0),
                                     ("v_d = 6", _eq1(p.main_vd, PAPER_VD))), _check_large),
        Statement("1door-extremes-vd3", "paper §3.1, Fig. 3a", "1-door, small w ≤ 4 and large w > 10, v_d = 3",
                  "J ≈ or below the no-vestibule value (for any 2.5 ≤ v_d ≤ 6)",
                  lambda p: _missing(("v_d = 3", _has(p.v_d, 3.0)), ("1-door w ≤ 4", any(w <= 4 for w in p.w_one)),
                                     ("1-door w > 10", any(w > 10 for w in p.w_one))),
                  lambda c: _check_one_door_extremes(c, 3.0)),
        Statement("1door-w-dominates", "paper §3.1, Fig. 3", "1-door, v_d = 6: w rather than d",
                  "varying d does not change the curves' shape; the flow is dominated by w",
                  lambda p: _missing(_v6(p), ("≥ 2 values of d", len(p.d) >= 2),
                                     ("≥ 2 1-door widths", len(p.w_one) >= 2)), _check_w_dominates),
        Statement("2doors-vd3-d4", "paper §3.2, Fig. 6a", "2-doors, d = 4, v_d = 3",
                  "below no vestibule for small w, improving for w ≥ 6, peak at w = 8, then falling",
                  lambda p: _needs_two_vd3(p, 4.0), lambda c: _check_two_door_vd3(c, 4.0)),
        Statement("2doors-vd3-d5", "paper §3.2, Fig. 6a", "2-doors, d = 5, v_d = 3",
                  "as d = 4: below no vestibule for small w, improving for w ≥ 6, peak at w = 8, then falling",
                  lambda p: _needs_two_vd3(p, 5.0), lambda c: _check_two_door_vd3(c, 5.0)),
        Statement("2doors-d4-peak", "paper §3.2, Fig. 6b", "2-doors, d = 4, v_d = 6: the curve",
                  "peak at w = 8, slowly falling after it; substantially above no vestibule for w > 6",
                  lambda p: _missing(_v6(p), _dd(p, 4.0), _w2(p, 8.0), ("2-doors w > 8", any(w > 8 for w in p.w_two))),
                  _check_two_door_d4_peak),
        Statement("2doors-d5", "paper §3.2, Fig. 6b", "2-doors, d = 5, v_d = 6",
                  "peak around w = 8, much higher than no vestibule; converges to no vestibule as w grows",
                  lambda p: _missing(_v6(p), _dd(p, 5.0), _w2(p, 8.0),
                                     ("2-doors w ≥ 10", any(w >= 10 for w in p.w_two))), _check_two_door_d5),
        Statement("2doors-d3-plateau", "paper §3.2, Fig. 6", "2-doors, d = 3, v_d = 6",
                  "J increases with w to a plateau above no vestibule",
                  lambda p: _missing(_v6(p), _dd(p, 3.0), ("≥ 3 2-doors widths", len(p.w_two) >= 3)),
                  _check_two_door_d3),
        Statement("1door-beats-2doors", "paper §3.2", "one door of w vs two doors of w/2, v_d = 6",
                  "1-door peak around w = 6, 2-doors around w = 8: a single door of w gives more flow than "
                  "two of w/2",
                  lambda p: _missing(_v6(p), _dd(p, 4.0), _w1(p, 6.0), _w2(p, 8.0),
                                     ("a common width w ≤ 6", any(w <= 6 and _has(p.w_two, w) for w in p.w_one))),
                  _check_one_vs_two),
    )


#: Every statement the report checks, in report order (the checks look the layout names up when
#: they run: the engine package compiles on import).
STATEMENTS: tuple[Statement, ...] = _statements()
#: The ids of the SPEC §6 table's rows, in its order.
SPEC_IDS: tuple[str, ...] = tuple(s.id for s in STATEMENTS if s.source == "SPEC §6")


def analyse(plan: Plan, points: list[dict], rows: list[dict]) -> dict:
    """Everything the report needs: one row per :data:`STATEMENTS` entry (``id``, ``source``,
    ``quantity``, ``paper``, ``ours``, ``agrees``: ``"yes"``, ``"no"``, ``"n/a"`` (runs missing
    from the store, or not decidable) or :data:`NOT_MEASURED`), the grid-search optima and the
    no-vestibule log–log fit: ``{"rows": [...], "optima": [...], "fit": (m, b, se) | None}``."""
    c = _Ctx(plan, points, rows)
    c.optima = _optima(c)
    out_rows = []
    for st in STATEMENTS:
        lacks = st.needs(plan)
        if lacks:
            ours, agrees = f"— (the plan lacks {', '.join(lacks)})", NOT_MEASURED
        else:
            ours, ok = st.check(c)
            agrees = "n/a" if ok is None else ("yes" if ok else "no")
        out_rows.append({"id": st.id, "source": st.source, "quantity": st.quantity.format(n_large=plan.n_large),
                         "paper": st.paper, "ours": ours, "agrees": agrees})
    fit = _power_fit(c) if _has(plan.none_vd, PAPER_VD) else None
    return {"rows": out_rows, "optima": c.optima, "fit": fit}
