"""The paper's figures (SPEC §6) from aggregated sweep points, as PNG files with 95 % error bars.

Every function takes the output of :func:`evacgym.runs.stats.aggregate` (``points``; per-run
``rows`` where a figure shows single runs), draws what is there (a missing ``d`` or ``w`` just leaves
a curve out and says so in the title) and writes one PNG. matplotlib is imported inside the
functions (the ``plot`` extra) with the ``Agg`` backend.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

__all__ = ["select", "flow_vs_w", "flow_vs_w_figure", "PAPER_PEAK_GID", "OUR_PEAK_GID", "BARE_ROOM_GID",
           "fundamental_diagram", "blocking_vs_w", "overlap_vs_w", "flow_vs_door_width",
           "flow_vs_w_large", "loglog_fit", "FIGURE_FILES"]

#: File names written by :func:`evacgym.studies.reproduce.study.make_figures` (v_d values inserted).
FIGURE_FILES = (
    "flow_vs_w_one-door_vd3.png", "flow_vs_w_one-door_vd6.png", "flow_vs_w_two-door_vd3.png",
    "flow_vs_w_two-door_vd6.png", "fundamental_one-door.png", "fundamental_two-door.png", "blocking_one-door.png",
    "blocking_two-door.png", "overlap_vs_w.png", "flow_vs_door_width_none.png", "flow_vs_w_N600.png",
)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _eq(a: Any, b: Any) -> bool:
    if a is None or b is None:
        return a is b
    if isinstance(a, float) or isinstance(b, float):
        return abs(float(a) - float(b)) <= 1e-9 * max(1.0, abs(float(b)))
    return a == b


def select(points: Iterable[Mapping[str, Any]], **kw: Any) -> list[Mapping[str, Any]]:
    """The points whose fields equal ``kw`` (floats compared with a tolerance)."""
    return [p for p in points if all(_eq(p.get(k), v) for k, v in kw.items())]


def _err(p: Mapping[str, Any], name: str) -> float:
    v = p.get(f"{name}_ci")
    return 0.0 if v is None else float(v)


def _baseline(ax: Any, base: Mapping[str, Any] | None, name: str = "J", label: str = "no vestibule",
              gid: str | None = None) -> None:
    if base is None or base.get(name) is None:
        return
    m, e = base[name], _err(base, name)
    ax.axhline(m, ls="--", color="k", lw=1.2, label=label, gid=gid)
    if e:
        ax.axhspan(m - e, m + e, color="k", alpha=0.08, lw=0, gid=gid)


def _curves(ax: Any, points: Sequence[Mapping[str, Any]], name: str, *, by: str = "d", x: str = "w",
            fmt: str = "o-", label: str = "d = {v:g}") -> int:
    vals = sorted({p[by] for p in points if p.get(by) is not None})
    n = 0
    for v in vals:
        ps = sorted((p for p in points if _eq(p[by], v) and p.get(name) is not None), key=lambda p: p[x])
        if not ps:
            continue
        ax.errorbar([p[x] for p in ps], [p[name] for p in ps], yerr=[_err(p, name) for p in ps], fmt=fmt,
                    capsize=3, ms=4, label=label.format(v=v))
        n += 1
    return n


def _seeds_note(points: Sequence[Mapping[str, Any]]) -> str:
    ns = sorted({p["n_runs"] for p in points})
    if not ns:
        return "no data"
    return f"{ns[0]}" + (f"–{ns[-1]}" if ns[-1] != ns[0] else "") + " seeds/point, 95 % CI"


def _legend(ax: Any, **kw: Any) -> None:
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**kw)


def _save(fig: Any, path: Path) -> Path:
    from ..._fileio import atomic_savefig

    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)  # whole figures only, with the umask's mode
    return path


def _layouts() -> tuple[str, str, str]:
    """The registry names of the bare room, the 1-door and the 2-doors vestibule."""
    from ...sfm.paper_families import BARE_ROOM, ONE_DOOR, TWO_DOOR

    return BARE_ROOM.name, ONE_DOOR.name, TWO_DOOR.name


def _bare_room_base(points: Sequence[Mapping[str, Any]], v_d: float, n_agents: int) -> Mapping[str, Any] | None:
    """The no-vestibule point with the paper's reference exit (w = 4) at ``v_d`` and ``n_agents``."""
    return next(iter(select(points, layout=_layouts()[0], w=4.0, v_d=v_d, n_agents=n_agents)), None)


#: ``gid`` of the artists :func:`flow_vs_w_figure` adds (tests and readers find them by it).
PAPER_PEAK_GID, OUR_PEAK_GID, BARE_ROOM_GID = "paper-peak", "our-peak", "bare-room"


def _paper_peak_lines(ax: Any, peaks: Sequence[tuple[float, ...]]) -> None:
    """A vertical dotted line at each of the paper's optimum widths, labelled with its d values, and
    an ``x`` at the paper's J where it gives one (peaks ``(d, w)`` or ``(d, w, J)``)."""
    by_w: dict[float, list[float]] = {}
    for pk in peaks:
        by_w.setdefault(float(pk[1]), []).append(float(pk[0]))
    for w, ds in sorted(by_w.items()):
        ax.axvline(w, ls=":", color="C3", lw=1.6, gid=PAPER_PEAK_GID,
                   label=f"paper's peak: w = {w:g} (d = {', '.join(format(d, 'g') for d in sorted(ds))})")
    for pk in peaks:
        if len(pk) > 2 and pk[2] is not None:
            ax.plot([pk[1]], [pk[2]], "x", color="C3", ms=10, mew=2, gid=PAPER_PEAK_GID,
                    label=f"paper's J ≈ {pk[2]:g} p/s (d = {pk[0]:g}, w = {pk[1]:g})")


def _our_peak(ax: Any, ps: Sequence[Mapping[str, Any]]) -> Mapping[str, Any] | None:
    """A star at the curve point of highest mean J (the grid-search optimum of the figure), with its
    95 % interval; returns that point."""
    from ...runs.grid_search import best_point

    best, _ = best_point(ps)
    if best is None:
        return None
    eb = ax.errorbar([best["w"]], [best["J"]], yerr=[_err(best, "J")], fmt="*", ms=14, color="C3", mec="k",
                     capsize=5, zorder=5,
                     label=f"our peak: d = {best['d']:g}, w = {best['w']:g}, J = {best['J']:.2f}"
                           + (f" ± {_err(best, 'J'):.2f}" if _err(best, "J") else ""))
    eb.lines[0].set_gid(OUR_PEAK_GID)
    return best


def flow_vs_w_figure(points: Sequence[Mapping[str, Any]], layout: str, v_d: float, n_agents: int,
                     paper_peaks: Sequence[tuple[float, ...]] = ()) -> Any:
    """The matplotlib figure of :func:`flow_vs_w` (not saved): J vs w per d with 95 % error bars,
    the bare room's J as a dashed line in its 95 % band, the paper's peaks ``(d, w)`` or ``(d, w, J)``
    [agent diameters, p/s] as vertical dotted lines and ``x`` markers (``gid`` :data:`PAPER_PEAK_GID`)
    and our peak as a star with its interval (``gid`` :data:`OUR_PEAK_GID`)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.6, 4.3))
    ps = select(points, layout=layout, v_d=v_d, n_agents=n_agents)
    base = _bare_room_base(points, v_d, n_agents)
    _curves(ax, ps, "J")
    _baseline(ax, base, label="bare room (no vestibule), 95 % band", gid=BARE_ROOM_GID)
    _paper_peak_lines(ax, paper_peaks)
    _our_peak(ax, ps)
    ax.set_xlabel("w [agent diameters]" + (" (total)" if layout == _layouts()[2] else ""))
    ax.set_ylabel("J [p/s]")
    note = "" if paper_peaks else "; the paper marks no peak here"
    ax.set_title(f"{layout} vestibule, v_d = {v_d:g} m/s, N = {n_agents}\n{_seeds_note(ps)}{note}", fontsize=9)
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + 0.5 * (hi - lo))  # room for the legend above the curves
    _legend(ax, fontsize=6.5, loc="upper center", ncol=2)
    ax.grid(alpha=0.3)
    return fig


def flow_vs_w(points: Sequence[Mapping[str, Any]], layout: str, v_d: float, n_agents: int, path: Path,
              paper_peaks: Sequence[tuple[float, ...]] = ()) -> Path:
    """J vs w, one curve per d, the bare room's flow as a band, the paper's and our peak marked
    (paper Figs. 3 and 6; :func:`flow_vs_w_figure`), written to ``path``."""
    return _save(flow_vs_w_figure(points, layout, v_d, n_agents, paper_peaks), path)


def fundamental_diagram(points: Sequence[Mapping[str, Any]], rows: Sequence[Mapping[str, Any]], layout: str,
                        ds: Sequence[float], v_d: float, n_agents: int, path: Path) -> Path:
    """J vs inner-vestibule density ρ: one marker per run (by w) and the per-w mean with error bars
    (paper Figs. 4a and 7), one panel per d."""
    plt = _plt()
    ds = list(ds) or [None]
    ncol = min(2, len(ds))
    nrow = math.ceil(len(ds) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(5.2 * ncol, 4 * nrow), squeeze=False)
    base = _bare_room_base(points, v_d, n_agents)
    for ax, d in zip(axes.flat, ds):
        rs = [r for r in rows if r["layout"] == layout and _eq(r["d"], d) and _eq(r["v_d"], v_d)
              and r["n_agents"] == n_agents and r.get("flow") is not None and r.get("mean_inner_density") is not None]
        ws = sorted({r["w"] for r in rs})
        cmap = plt.get_cmap("viridis")
        for i, w in enumerate(ws):
            sub = [r for r in rs if _eq(r["w"], w)]
            ax.scatter([r["mean_inner_density"] for r in sub], [r["flow"] for r in sub], s=14, alpha=0.6,
                       color=cmap(i / max(1, len(ws) - 1)), label=f"w = {w:g}")
        ps = sorted(select(points, layout=layout, d=d, v_d=v_d, n_agents=n_agents), key=lambda p: p["w"])
        ps = [p for p in ps if p.get("rho") is not None and p.get("J") is not None]
        if ps:
            ax.errorbar([p["rho"] for p in ps], [p["J"] for p in ps], xerr=[_err(p, "rho") for p in ps],
                        yerr=[_err(p, "J") for p in ps], fmt="-", color="C3", lw=1.5, capsize=2, label="mean per w")
        _baseline(ax, base)
        ax.set_xlabel("inner-vestibule density ρ [p/m²]")
        ax.set_ylabel("J [p/s]")
        ax.set_title(f"{layout}, d = {d:g}, v_d = {v_d:g} m/s, N = {n_agents}" if d is not None else "no data",
                     fontsize=9)
        ax.grid(alpha=0.3)
        _legend(ax, fontsize=7, ncol=2)
    for ax in list(axes.flat)[len(ds):]:
        ax.axis("off")
    return _save(fig, path)


_BC = (("p_exit", "exit door"), ("p_vestibule", "vestibule door"), ("p_inside", "inside vestibule"))


def blocking_vs_w(points: Sequence[Mapping[str, Any]], layout: str, ds: Sequence[float], v_d: float, n_agents: int,
                  path: Path) -> Path:
    """Blocking-cluster probability vs w per kind (paper Figs. 4b and 8), one panel per d."""
    plt = _plt()
    ds = list(ds) or [None]
    fig, axes = plt.subplots(1, len(ds), figsize=(5.2 * len(ds), 4), squeeze=False)
    for ax, d in zip(axes.flat, ds):
        ps = sorted(select(points, layout=layout, d=d, v_d=v_d, n_agents=n_agents), key=lambda p: p["w"])
        for name, label in _BC:
            q = [p for p in ps if p.get(name) is not None]
            if q:
                ax.errorbar([p["w"] for p in q], [p[name] for p in q], yerr=[_err(p, name) for p in q], fmt="o-",
                            capsize=3, ms=4, label=label)
        ax.set_ylim(-0.05, 1.05)
        ax.set_xlabel("w [agent diameters]")
        ax.set_ylabel("P(blocking cluster)")
        ax.set_title(f"{layout}, d = {d:g}, v_d = {v_d:g} m/s, N = {n_agents}\n{_seeds_note(ps)}"
                     if d is not None else "no data", fontsize=9)
        ax.grid(alpha=0.3)
        _legend(ax, fontsize=8)
    return _save(fig, path)


def overlap_vs_w(points: Sequence[Mapping[str, Any]], v_d: float, n_agents: int, path: Path) -> Path:
    """Mean overlap vs w per d, 1-door and 2-doors, no-vestibule dashed (paper Fig. 10)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10.4, 4), sharey=True)
    base = _bare_room_base(points, v_d, n_agents)
    for ax, layout in zip(axes, _layouts()[1:]):
        ps = select(points, layout=layout, v_d=v_d, n_agents=n_agents)
        _curves(ax, ps, "overlap")
        _baseline(ax, base, "overlap")
        ax.set_xlabel("w [agent diameters]")
        ax.set_title(f"{layout}, v_d = {v_d:g} m/s, N = {n_agents}\n{_seeds_note(ps)}", fontsize=9)
        ax.grid(alpha=0.3)
        _legend(ax, fontsize=8)
    axes[0].set_ylabel("mean overlap [m]")
    return _save(fig, path)


def loglog_fit(ws: Sequence[float], js: Sequence[float]) -> tuple[float, float, float | None] | None:
    """Least-squares ``log J = m log w + b``: ``(m, b, standard error of m)`` (``None`` with < 2 points)."""
    pts = [(math.log(w), math.log(j)) for w, j in zip(ws, js) if w > 0 and j and j > 0]
    n = len(pts)
    if n < 2:
        return None
    mx = sum(p[0] for p in pts) / n
    my = sum(p[1] for p in pts) / n
    sxx = sum((p[0] - mx) ** 2 for p in pts)
    if sxx <= 0:
        return None
    m = sum((p[0] - mx) * (p[1] - my) for p in pts) / sxx
    b = my - m * mx
    se = None
    if n > 2:
        res = sum((p[1] - (m * p[0] + b)) ** 2 for p in pts)
        se = math.sqrt(res / (n - 2) / sxx)
    return m, b, se


def flow_vs_door_width(points: Sequence[Mapping[str, Any]], n_agents: int, fit_vd: float, w_max_fit: float,
                       path: Path) -> tuple[Path, tuple | None]:
    """No vestibule: J vs exit width per v_d (a), and at ``fit_vd`` for w < ``w_max_fit`` with the
    log–log fit (b, inset) (paper Fig. 11). Returns the path and the fit ``(m, b, se)``."""
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(10.4, 4))
    ps = select(points, layout=_layouts()[0], n_agents=n_agents)
    _curves(a, ps, "J", by="v_d", label="v_d = {v:g} m/s")
    a.set_xlabel("exit width w [agent diameters]")
    a.set_ylabel("J [p/s]")
    a.set_title(f"no vestibule, N = {n_agents}\n{_seeds_note(ps)}", fontsize=9)
    a.grid(alpha=0.3)
    _legend(a, fontsize=8)
    q = sorted((p for p in select(ps, v_d=fit_vd) if p["w"] < w_max_fit and p.get("J")), key=lambda p: p["w"])
    fit = loglog_fit([p["w"] for p in q], [p["J"] for p in q])
    if q:
        b.errorbar([p["w"] for p in q], [p["J"] for p in q], yerr=[_err(p, "J") for p in q], fmt="o-", capsize=3)
    b.set_xlabel("exit width w [agent diameters]")
    b.set_ylabel("J [p/s]")
    b.set_title(f"no vestibule, v_d = {fit_vd:g} m/s, w < {w_max_fit:g}", fontsize=9)
    b.grid(alpha=0.3)
    if q:
        ins = b.inset_axes([0.58, 0.12, 0.38, 0.36])
        ins.plot([math.log(p["w"]) for p in q], [math.log(p["J"]) for p in q], "o", ms=3)
        if fit is not None:
            m, c, se = fit
            xs = [math.log(q[0]["w"]), math.log(q[-1]["w"])]
            ins.plot(xs, [m * x + c for x in xs], "-", color="C3")
            ins.set_title(f"log J = m log w + b, m = {m:.2f}" + (f" ± {se:.2f}" if se else ""), fontsize=7)
        ins.tick_params(labelsize=6)
        ins.set_xlabel("log w", fontsize=6)
        ins.set_ylabel("log J", fontsize=6)
    return _save(fig, path), fit


def flow_vs_w_large(points: Sequence[Mapping[str, Any]], n_agents: int, v_d: float, path: Path) -> Path:
    """J vs w per d at a larger crowd (paper Fig. 12, N = 600), 1-door and 2-doors."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10.4, 4), sharey=True)
    base = _bare_room_base(points, v_d, n_agents)
    for ax, layout in zip(axes, _layouts()[1:]):
        ps = select(points, layout=layout, v_d=v_d, n_agents=n_agents)
        _curves(ax, ps, "J")
        _baseline(ax, base)
        ax.set_xlabel("w [agent diameters]")
        ax.set_title(f"{layout}, v_d = {v_d:g} m/s, N = {n_agents}\n{_seeds_note(ps)}", fontsize=9)
        ax.grid(alpha=0.3)
        _legend(ax, fontsize=8)
    axes[0].set_ylabel("J [p/s]")
    return _save(fig, path)
