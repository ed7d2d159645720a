"""Ensemble statistics of sweep rows: means over seeds with standard errors and 95 % t intervals.

Only finished runs enter the flow statistics (an unfinished run has no ``J``; its count is
reported as ``n_unfinished``); densities, overlaps and blocking probabilities use every ``ok`` run.
"""

from __future__ import annotations

from typing import Any, Iterable, Mapping, Sequence

from ._ci import mean_ci, t975

__all__ = ["t975", "mean_ci", "aggregate", "POINT_KEYS", "format_table", "iqm", "stratified_bootstrap_ci"]

#: Columns that identify a grid point (rows that differ only in seed are averaged).
POINT_KEYS = ("layout", "d", "w", "design", "v_d", "n_agents", "dt", "time_limit", "options", "engine_version")

_MEASURES = {
    "J": "flow", "rho": "mean_inner_density", "overlap": "mean_overlap", "p_exit": "p_block_exit",
    "p_vestibule": "p_block_vestibule_door", "p_inside": "p_block_inside_vestibule", "t_e": "t_e",
}


def aggregate(rows: Iterable[Mapping[str, Any]], by: Sequence[str] = POINT_KEYS) -> list[dict]:
    """One dict per distinct ``by`` tuple: the keys, ``n_runs``, ``n_unfinished``, ``n_error``,
    ``seeds``, and for each measure ``X`` in J, rho, overlap, p_exit, p_vestibule, p_inside, t_e the
    fields ``X`` (mean), ``X_sd``, ``X_sem``, ``X_ci``, ``X_n``; ``J_values`` holds the per-run flows."""
    groups: dict[tuple, list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault(tuple(r.get(k) for k in by), []).append(r)
    out = []
    for key, rs in groups.items():
        ok = [r for r in rs if r.get("status") == "ok"]
        fin = [r for r in ok if r.get("finished")]
        rec: dict[str, Any] = dict(zip(by, key))
        rec.update(n_runs=len(rs), n_unfinished=len(ok) - len(fin), n_error=len(rs) - len(ok),
                   seeds=sorted(int(r["seed"]) for r in rs))
        for name, col in _MEASURES.items():
            src = fin if name in ("J", "t_e") else ok
            s = mean_ci(r.get(col) for r in src)
            rec[name] = s["mean"]
            rec[f"{name}_sd"] = s["sd"]
            rec[f"{name}_sem"] = s["sem"]
            rec[f"{name}_ci"] = s["ci"]
            rec[f"{name}_n"] = s["n"]
        kinds = sorted({k for r in ok if r.get("p_block") for k in _pblock(r)})
        rec["p_block"] = {k: mean_ci(_pblock(r).get(k) for r in ok)["mean"] for k in kinds}  # per site kind
        rec["J_values"] = [float(r["flow"]) for r in fin]
        rec["rho_values"] = [r.get("mean_inner_density") for r in fin]
        out.append(rec)
    out.sort(key=lambda r: tuple((0, "") if r.get(k) is None else (1, r.get(k)) for k in by))
    return out


def _pblock(row: Mapping[str, Any]) -> dict:
    pb = row.get("p_block")
    if isinstance(pb, str):
        import json

        pb = json.loads(pb)
    return dict(pb or {})


def _design_text(design: Any) -> str:
    """A family's parameters beyond d and w, e.g. ``offset=0 radius=0.3``."""
    import json

    d = json.loads(design) if isinstance(design, str) else dict(design)
    return " ".join(f"{k}={_f(v, 'g')}" for k, v in sorted(d.items()))


def _f(v: Any, fmt: str = ".3g") -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return format(v, fmt)
    return str(v)


def format_table(points: Sequence[Mapping[str, Any]], limit: int = 60) -> str:
    """A plain-text table of aggregated points (flow ± 95 % CI, density, overlap, blocking)."""
    head = f"{'layout':<9} {'d':>4} {'w':>5} {'v_d':>4} {'N':>5} {'dt':>7} {'runs':>4}  {'J [p/s]':>15} " \
           f"{'rho':>6} {'overlap':>8} {'P_exit':>6} {'P_vest':>6} {'P_in':>6}"
    lines = [head, "-" * len(head)]
    for p in points[:limit]:
        j = "-" if p["J"] is None else f"{p['J']:.2f}" + ("" if p["J_ci"] is None else f" ± {p['J_ci']:.2f}")
        lines.append(
            f"{p['layout']:<9} {_f(p['d'], 'g'):>4} {_f(p['w'], 'g'):>5} {_f(p['v_d'], 'g'):>4} {p['n_agents']:>5} "
            f"{_f(p['dt'], 'g'):>7} {p['n_runs']:>4}  {j:>15} {_f(p['rho'], '.2f'):>6} {_f(p['overlap'], '.4f'):>8} "
            f"{_f(p['p_exit'], '.2f'):>6} {_f(p['p_vestibule'], '.2f'):>6} {_f(p['p_inside'], '.2f'):>6}"
            + (f"  {_design_text(p.get('design'))}" if p.get("design") else "")
            + (f"  ({p['n_unfinished']} unfinished)" if p["n_unfinished"] else "")
            + (f"  ({p['n_error']} errors)" if p["n_error"] else ""))
    if len(points) > limit:
        lines.append(f"... {len(points) - limit} more points (export the store for all)")
    return "\n".join(lines)


# ------------------------------------------------------------------ rliable's aggregate statistics
def iqm(values: Iterable[float]) -> float:
    """Interquartile mean: the mean of the middle 50 % of ``values``, ``int(0.25 n)`` values cut from
    each end of the sorted values, as ``scipy.stats.trim_mean(x, 0.25)`` (which
    ``rliable.metrics.aggregate_iqm`` uses) computes it over all runs."""
    import numpy as np

    a = np.sort(np.asarray([float(v) for v in values], dtype=float))
    if a.size == 0 or not np.all(np.isfinite(a)):
        raise ValueError(f"iqm needs a non-empty list of finite values, got {a.tolist()!r}")
    cut = int(0.25 * a.size)
    return float(a[cut:a.size - cut].mean())


def stratified_bootstrap_ci(strata: Sequence[Sequence[float]], statistic=iqm, *, reps: int = 2000,
                            level: float = 0.95, seed: int = 0) -> tuple[float, float, float]:
    """``(point, low, high)``: ``statistic`` of all values pooled, with a percentile interval from the
    stratified bootstrap of ``rliable`` (Agarwal et al. 2021): each replicate resamples the runs
    within every stratum (task) with replacement, keeping the strata sizes, and pools them.

    ``rliable`` itself (1.2.0) is not a dependency: it pins ``arch < 8``, whose 7.x releases fail to
    import under pandas 3 (``deprecate_kwarg() missing 1 required positional argument``); this is
    its ``StratifiedBootstrap`` with the percentile interval, in numpy.
    """
    import numpy as np

    if isinstance(reps, bool) or not isinstance(reps, int) or reps < 100:
        raise ValueError(f"reps must be an integer >= 100, got {reps!r}")
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    groups = [np.asarray([float(v) for v in g], dtype=float) for g in strata]
    if not groups or any(g.size == 0 for g in groups):
        raise ValueError("strata must be a non-empty list of non-empty lists")
    point = statistic(np.concatenate(groups))
    rng = np.random.default_rng(seed)
    samples = np.empty(reps)
    for i in range(reps):
        samples[i] = statistic(np.concatenate([g[rng.integers(0, g.size, g.size)] for g in groups]))
    lo, hi = np.quantile(samples, [(1 - level) / 2, (1 + level) / 2])
    return float(point), float(lo), float(hi)
