"""The comparison with the paper (SPEC §6): aggregated sweep points in, report rows out.

:func:`analyse` is pure (no files, no prints): it finds the grid-search optimum of every layout,
v_d and crowd size, then checks each line of the SPEC §6 table in its own function
(``_check_*``, each returning one row ``{"quantity", "paper", "ours", "agrees"}``). The markdown
around the rows is :mod:`evacgym.studies.reproduce.report`'s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

from .config import Plan

__all__ = ["PAPER", "TOL", "analyse", "paper_optimum"]

#: Paper values (SPEC §6) used by the report: the no-vestibule flow J [p/s] at v_d = 6 m/s, the best
#: flow with each vestibule [p/s] (at the family's ``paper_optimum`` (d, w)), the inner-vestibule
#: density at the optimum [p/m²] and the exponent m of J ∝ w^m.
PAPER = {"J_none": 6.5, "J_one": 11.0, "J_two": 11.0, "rho_opt": 2.5, "m": 2.1}
#: Relative tolerance for numbers read off the paper's plots.
TOL = 0.10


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


def _row(q: str, paper: str, ours: str, ok: bool | None) -> dict:
    return {"quantity": q, "paper": paper, "ours": ours, "agrees": "n/a" if ok is None else ("yes" if ok else "no")}


def _close(x: float | None, ci: float | None, target: float) -> bool:
    return x is not None and abs(x - target) <= (ci or 0.0) + TOL * abs(target)


@dataclass
class _Ctx:
    """What every check reads: the plan, the points and runs, the optima, the no-vestibule baseline."""

    plan: Plan
    points: list[dict]
    rows: list[dict]
    optima: list[dict] = field(default_factory=list)

    @property
    def vd(self) -> float:
        return self.plan.main_vd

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
        return next(iter(self.select(layout=none, w=4.0, v_d=v, n_agents=nn)), None)

    def base_j(self) -> tuple[float | None, float | None]:
        b = self.base()
        return (b["J"], b["J_ci"]) if b else (None, None)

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


def _check_flow_none(c: _Ctx) -> dict:
    b = c.base()
    jn, jn_ci = c.base_j()
    return _row(f"flow, no vestibule, v_d = {c.vd:g}", "J ≈ 6.5 p/s", _fmt(jn, jn_ci) + " p/s" if b else "n/a",
                _close(jn, jn_ci, PAPER["J_none"]) if b else None)


def _check_optimum(c: _Ctx, layout: str) -> dict:
    _, one, _ = layouts()
    jn, _ = c.base_j()
    pd_, pw, pj = paper_optimum(layout)
    opt = c.optimum(layout)
    best = opt["best"] if opt else None
    label = "1-door" if layout == one else "2-doors"
    quantity = f"best {label} vestibule, v_d = {c.vd:g}"
    paper = f"d = {pd_:g}, w = {pw:g}, J ≈ {pj:g} p/s" + (" (>4 p/s, ~70 % over none)" if layout == one else "")
    if best is None:
        return _row(quantity, paper, "n/a (no eligible point)", None)
    gain = f"; {best['J'] - jn:+.2f} p/s ({100 * (best['J'] / jn - 1):+.0f} %) over none" if jn else ""
    in_cont = any(_eq2(x, (pd_, pw)) for x in opt["contenders"])
    txt = (f"d = {best['d']:g}, w = {best['w']:g}, J = {_fmt(best['J'], best['J_ci'])} p/s{gain}; "
           f"paper's (d, w) {'within' if in_cont else 'outside'} our optimum's CI "
           f"({len(opt['contenders'])} point(s) tie)")
    return _row(quantity, paper, txt, in_cont and _close(best["J"], best["J_ci"], pj))


def _check_one_door_extremes(c: _Ctx) -> dict:
    _, one, _ = layouts()
    b = c.base()
    jn, jn_ci = c.base_j()
    quantity, paper = "1-door, small w ≤ 4 and large w > 10", "J ≈ or below the no-vestibule value"
    ps = c.select(layout=one, v_d=c.vd, n_agents=c.n)
    small = [p for p in ps if p["w"] <= 4 and p.get("J") is not None]
    big = [p for p in ps if p["w"] > 10 and p.get("J") is not None]
    if not (b and (small or big)):
        return _row(quantity, paper, "n/a", None)

    def ok(p):
        return p["J"] <= jn + max(TOL * jn, (p["J_ci"] or 0) + (jn_ci or 0))

    parts = []
    for name, grp in (("w ≤ 4", small), ("w > 10", big)):
        if grp:
            top = max(grp, key=lambda p: p["J"])
            parts.append(f"{name}: max J = {_fmt(top['J'], top['J_ci'])} (d = {top['d']:g}, w = {top['w']:g})")
        else:
            parts.append(f"{name}: not in grid")
    return _row(quantity, paper, "; ".join(parts) + f"; none {_fmt(jn, jn_ci)}", all(ok(p) for p in small + big))


def _check_two_door_d2(c: _Ctx) -> dict:
    _, _, two = layouts()
    b = c.base()
    jn, jn_ci = c.base_j()
    quantity, paper = "2-doors, d = 2", "worse than no vestibule for all w; ρ < 1"
    ps2 = [p for p in c.select(layout=two, d=2.0, v_d=c.vd, n_agents=c.n) if p.get("J") is not None]
    if not (ps2 and b):
        return _row(quantity, paper, "n/a", None)
    top = max(ps2, key=lambda p: p["J"])
    rho_max = max((p["rho"] for p in ps2 if p.get("rho") is not None), default=None)
    return _row(quantity, paper, f"max J = {_fmt(top['J'], top['J_ci'])} at w = {top['w']:g} (none {_fmt(jn, jn_ci)}); "
                f"max ρ = {_fmt(rho_max)} p/m²",
                all(p["J"] < jn for p in ps2) and rho_max is not None and rho_max < 1)


def _check_density(c: _Ctx) -> dict:
    """Density at the 1-door optimum and the fundamental diagram of its d (runs binned by ρ)."""
    _, one, two = layouts()
    quantity = "inner-vestibule density at the optimum"
    paper = "ρ ≈ 2.5 p/m²; low (≈1) and high (≈4) both give less flow"
    opt1, opt2 = c.optimum(one), c.optimum(two)
    if not (opt1 and opt1["best"] and opt1["best"].get("rho") is not None):
        return _row(quantity, paper, "n/a", None)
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
    return _row(quantity, paper,
                f"1-door optimum ρ = {_fmt(o['rho'], o['rho_ci'])} p/m²{t2}; runs of 1-door d = {d_fd:g} by ρ: "
                f"{fd or 'none'}" + ("" if shape is not None else " (not all three ρ ranges reached)"),
                ok and (shape is not False))


def _check_blocking(c: _Ctx) -> dict:
    _, one, _ = layouts()
    quantity = "1-door blocking, d = 4"
    paper = "vestibule-door BC high for w ≤ 6; exit-door BC < 0.2 there and jumps at w = 7"
    pb = sorted((p for p in c.select(layout=one, d=4.0, v_d=c.vd, n_agents=c.n) if p.get("p_exit") is not None),
                key=lambda p: p["w"])
    le6 = [p for p in pb if p["w"] <= 6]
    gt6 = [p for p in pb if p["w"] > 6]
    if not (le6 and gt6):
        return _row(quantity, paper, "n/a (needs d = 4 and w on both sides of 6)", None)
    pv_min = min(p["p_vestibule"] for p in le6)
    pe_max = max(p["p_exit"] for p in le6)
    jump = gt6[0]["p_exit"] - le6[-1]["p_exit"]
    return _row(quantity, paper,
                f"w ≤ 6: P_vestibule ≥ {pv_min:.2f}, P_exit ≤ {pe_max:.2f}; P_exit {le6[-1]['p_exit']:.2f} (w = "
                f"{le6[-1]['w']:g}) → {gt6[0]['p_exit']:.2f} (w = {gt6[0]['w']:g})",
                pv_min >= 0.5 and pe_max < 0.2 and jump >= 0.2)


def _check_overlap(c: _Ctx) -> dict:
    _, one, two = layouts()
    b = c.base()
    quantity = "overlap"
    paper = "every vestibule below no vestibule; 2-doors below 1-door; 2-doors falls with w, 1-door flat"
    o1 = [p for p in c.select(layout=one, v_d=c.vd, n_agents=c.n) if p.get("overlap") is not None]
    o2 = [p for p in c.select(layout=two, v_d=c.vd, n_agents=c.n) if p.get("overlap") is not None]
    if not (b and b.get("overlap") is not None and o1 and o2):
        return _row(quantity, paper, "n/a", None)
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
    return _row(quantity, paper,
                f"{below}/{len(o1 + o2)} vestibule points below none ({b['overlap']:.4f} m); 2-doors below 1-door at "
                f"{two_lt}/{len(common)} common (d, w); relative change over the w range: 2-doors "
                f"{_pct(s2)}, 1-door {_pct(s1)}", bool(ok))


def _check_power_law(c: _Ctx) -> tuple[dict, tuple | None]:
    """J ∝ w^m without vestibule (w < 7): the row and the fit ``(m, b, se)``."""
    from .figures import loglog_fit

    none, _, _ = layouts()
    quantity, paper = f"no vestibule, flow vs door width, v_d = {c.vd:g}, w < 7", "J ∝ w^m, m ≈ 2.1"
    q = sorted((p for p in c.select(layout=none, v_d=c.vd, n_agents=c.n) if p["w"] < 7 and p.get("J")),
               key=lambda p: p["w"])
    fit = loglog_fit([p["w"] for p in q], [p["J"] for p in q])
    if not fit:
        return _row(quantity, paper, "n/a (need ≥ 2 widths)", None), fit
    m, _, se = fit
    return _row(quantity, paper,
                f"m = {_fmt(m, se)} (fit of {len(q)} widths " + ", ".join(format(p["w"], "g") for p in q) + ")",
                abs(m - PAPER["m"]) <= max(2 * (se or 0), TOL * PAPER["m"])), fit


def _check_large(c: _Ctx) -> dict:
    _, one, two = layouts()
    nl = c.plan.n_large
    quantity, paper = f"N = {nl}", "vestibules still raise J; 2-doors above 1-door"
    o1l, o2l = c.optimum(one, nl), c.optimum(two, nl)
    bl = c.base(c.vd, nl)
    if not (c.plan.seeds_large and o1l and o2l and o1l["best"] and o2l["best"] and bl and bl.get("J")):
        return _row(quantity, paper, "n/a", None)
    j1, j2 = o1l["best"], o2l["best"]
    return _row(quantity, paper,
                f"best 1-door {_fmt(j1['J'], j1['J_ci'])} (d = {j1['d']:g}, w = {j1['w']:g}), best 2-doors "
                f"{_fmt(j2['J'], j2['J_ci'])} (d = {j2['d']:g}, w = {j2['w']:g}), none {_fmt(bl['J'], bl['J_ci'])}",
                j1["J"] > bl["J"] and j2["J"] > bl["J"] and j2["J"] > j1["J"])


def analyse(plan: Plan, points: list[dict], rows: list[dict]) -> dict:
    """Everything the report needs: SPEC §6 rows (quantity, paper, ours, agrees), grid-search optima
    and the no-vestibule log–log fit: ``{"rows": [...], "optima": [...], "fit": (m, b, se) | None}``."""
    _, one, two = layouts()
    c = _Ctx(plan, points, rows)
    c.optima = _optima(c)
    power_row, fit = _check_power_law(c)
    out_rows = [_check_flow_none(c), _check_optimum(c, one), _check_optimum(c, two), _check_one_door_extremes(c),
                _check_two_door_d2(c), _check_density(c), _check_blocking(c), _check_overlap(c), power_row,
                _check_large(c)]
    return {"rows": out_rows, "optima": c.optima, "fit": fit}
